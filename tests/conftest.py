"""Shared fixtures: the spec's example problems and plans, kept in ``tests/data/spec``."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.datafiles import SPEC_EXAMPLES


@pytest.fixture
def examples() -> Path:
    """The folder of the spec's example problems and plans."""
    return SPEC_EXAMPLES
