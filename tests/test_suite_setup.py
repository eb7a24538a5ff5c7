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


def test_a_new_bytecode_cache_gets_the_installed_bytecode_and_python_uses_it(tmp_path: Path) -> None:
    import subprocess
    import sys

    lib = tmp_path / "lib"
    (lib / "pkg").mkdir(parents=True)
    (lib / "pkg" / "__init__.py").write_text("")
    (lib / "pkg" / "mod.py").write_text("VALUE = 'from the source'\n")
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(lib)], check=True,
                   env={k: v for k, v in os.environ.items() if k not in ("PYTHONPYCACHEPREFIX", "PYTHONDONTWRITEBYTECODE")})
    installed = lib / "pkg" / "__pycache__" / f"mod.{sys.implementation.cache_tag}.pyc"
    assert installed.exists()
    cache = tmp_path / "cache"
    conftest._installed_bytecode_into(cache, {str(lib)})
    linked = cache / (lib / "pkg").relative_to("/") / installed.name
    assert linked.read_bytes() == installed.read_bytes() and (cache / conftest.SEEDED).exists()
    # the interpreter finds it where PYTHONPYCACHEPREFIX says: it loads the linked file, compiles nothing
    probe = ("import sys, importlib.util; sys.path.insert(0, sys.argv[1]); import pkg.mod; "
             "print(pkg.mod.VALUE, importlib.util.cache_from_source(pkg.mod.__file__))")
    env = {**os.environ, "PYTHONPYCACHEPREFIX": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    before = linked.stat().st_mtime_ns
    out = subprocess.run([sys.executable, "-c", probe, str(lib)], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["from", "the", "source", str(linked)]
    assert linked.stat().st_mtime_ns == before  # not compiled again (that would write a new file)
    # once marked, a cache is left as it is
    linked.unlink()
    conftest._installed_bytecode_into(cache, {str(lib)})
    assert not linked.exists()
