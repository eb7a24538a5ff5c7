"""The suite's own set-up (tests/conftest.py): where the temporary folders of a run go."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import conftest


def _config(basetemp: str | None = None) -> pytest.Config:
    return SimpleNamespace(getoption=lambda name, default=None: basetemp if name == "basetemp" else default)  # type: ignore[return-value]


def test_this_run_s_temporary_folders_are_where_the_set_up_put_them(tmp_path: Path) -> None:
    root = os.environ.get("PYTEST_DEBUG_TEMPROOT")
    if root is None:
        pytest.skip("this run's temporary folders are pytest's default (the user chose, or /dev/shm is unusable here)")
    assert tmp_path.resolve().is_relative_to(Path(root).resolve())


@pytest.mark.parametrize("chosen", ["basetemp", "PYTEST_DEBUG_TEMPROOT", "TMPDIR"])
def test_a_place_the_user_chose_is_kept(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, chosen: str) -> None:
    for name in ("PYTEST_DEBUG_TEMPROOT", "TMPDIR"):
        monkeypatch.delenv(name, raising=False)
    if chosen != "basetemp":
        monkeypatch.setenv(chosen, str(tmp_path))
    conftest._temporary_folders_in_memory(_config(str(tmp_path) if chosen == "basetemp" else None))
    assert os.environ.get("PYTEST_DEBUG_TEMPROOT") == (str(tmp_path) if chosen == "PYTEST_DEBUG_TEMPROOT" else None)


def test_without_a_choice_the_folders_go_to_memory_if_it_has_room(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("PYTEST_DEBUG_TEMPROOT", "TMPDIR"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(conftest, "MEMORY_TEMP_ROOT", tmp_path)
    monkeypatch.setattr(conftest, "MEMORY_TEMP_FREE", 1)
    conftest._temporary_folders_in_memory(_config())
    assert os.environ.get("PYTEST_DEBUG_TEMPROOT") == str(tmp_path)
    monkeypatch.delenv("PYTEST_DEBUG_TEMPROOT")
    monkeypatch.setattr(conftest, "MEMORY_TEMP_FREE", 2**62)  # more than any disk has
    conftest._temporary_folders_in_memory(_config())
    assert "PYTEST_DEBUG_TEMPROOT" not in os.environ
    monkeypatch.setattr(conftest, "MEMORY_TEMP_ROOT", tmp_path / "missing")
    conftest._temporary_folders_in_memory(_config())
    assert "PYTEST_DEBUG_TEMPROOT" not in os.environ
