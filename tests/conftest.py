"""Shared fixtures: where the spec's examples live (``../shared`` beside the repository)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
EXAMPLES = SHARED / "spec" / "examples"


@pytest.fixture
def examples() -> Path:
    """The folder of the spec's example problems and plans."""
    if not EXAMPLES.is_dir():
        pytest.skip(f"spec examples not found at {EXAMPLES}")
    return EXAMPLES
