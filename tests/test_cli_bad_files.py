"""Every command that reads a file, given a malformed one: exit status 2, the file and the field named, no traceback."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from cavex.cli import app
from seed_documents import FAULTS, PLAN, PROBLEM, SCENARIO, STATE, WORLD

CAVEX = Path(sys.executable).with_name("cavex")
ENDPOINT = "tcp/127.0.0.1:9"  # never reached: the files are read before anything connects


def broken(doc: dict[str, Any], change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    change(out)
    return out


def write(folder: Path, name: str, content: Any) -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_text(json.dumps(content))
    return path


def invoke(args: list[str]) -> tuple[int, str]:
    result = CliRunner().invoke(app, args)
    return result.exit_code, result.output


# command -> how to call it with the file under test, given the folder of the good files
COMMANDS: dict[str, Callable[[Path, Path], list[str]]] = {
    "check problem": lambda bad, d: ["check", str(bad), str(d / "plan.json")],
    "check plan": lambda bad, d: ["check", str(d / "problem.json"), str(bad)],
    "plan": lambda bad, d: ["plan", str(bad)],
    "plan-cycle": lambda bad, d: ["plan-cycle", str(bad), "-o", str(d / "out.json")],
    "run": lambda bad, d: ["run", str(bad), "--log-dir", str(d / "logs")],
    "world": lambda bad, d: ["world", str(bad), "--mission", "m", "--connect", ENDPOINT],
    "world --faults": lambda bad, d: [
        "world",
        str(d / "world.json"),
        "--mission",
        "m",
        "--connect",
        ENDPOINT,
        "--faults",
        str(bad),
    ],
}
GOOD = {"check problem": PROBLEM, "check plan": PLAN, "plan": PROBLEM, "plan-cycle": STATE, "run": SCENARIO, "world": WORLD,
        "world --faults": FAULTS}

# command -> (a broken document, the field path the message must name, what it must say)
FIELD_ERRORS: dict[str, tuple[dict[str, Any], str, str]] = {
    "check problem": (broken(PROBLEM, lambda d: d["robots"][1].update(start="9")), "robots[1].start", "unknown location '9'"),
    "check plan": (broken(PLAN, lambda d: d["trajectories"]["r1"].pop()), "trajectories.r1", "has 2 positions"),
    "plan": (broken(PROBLEM, lambda d: d.update(horizon=-3)), "horizon", "horizon"),
    "plan-cycle": (broken(STATE, lambda d: d["robots"][0].update(at="nowhere")), "robots[0].at", "unknown location 'nowhere'"),
    "run": (broken(SCENARIO, lambda d: d["planner"].update(time_limit="soon")), "planner.time_limit", "valid number"),
    "world": (broken(WORLD, lambda d: d.update(base="7")), "base", "unknown location '7'"),
    "world --faults": (broken(FAULTS, lambda d: d["default"].update(loss=2)), "default.loss", "less than or equal to 1"),
}


@pytest.fixture
def good(tmp_path: Path) -> Path:
    for name, doc in (("problem", PROBLEM), ("plan", PLAN), ("world", WORLD)):
        write(tmp_path, f"{name}.json", doc)
    return tmp_path


def assert_clean_exit_2(code: int, output: str, path: Path, *fragments: str) -> None:
    assert code == 2, output
    assert str(path) in output, output
    for fragment in fragments:
        assert fragment in output, (fragment, output)
    assert "Traceback" not in output and "error:" in output


@pytest.mark.parametrize("command", sorted(FIELD_ERRORS))
def test_a_bad_field_is_named_with_its_file(command: str, good: Path) -> None:
    doc, field, message = FIELD_ERRORS[command]
    bad = write(good, "bad.json", doc)
    code, output = invoke(COMMANDS[command](bad, good))
    assert_clean_exit_2(code, output, bad, f"{field}: ", message)


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize(
    "damage, says",
    [
        (lambda doc: b"\xff\xfe not text", "not UTF-8"),
        (lambda doc: json.dumps(doc)[:-7], "not JSON"),
        (lambda doc: json.dumps(doc)[:-1] + ', "seed": NaN}', "NaN is not a JSON number"),
        (lambda doc: "[" * 100_000 + "]" * 100_000, "nested too deeply"),
        (lambda doc: json.dumps({**doc, "extra_key": 1}), "extra_key: unknown key"),
        (lambda doc: json.dumps({k: v for k, v in doc.items() if k != "format"} | {"format": "cavex-other/9"}), "format: "),
    ],
    ids=["not-utf8", "truncated", "nan", "deep", "unknown-key", "wrong-format"],
)
def test_malformed_files_exit_2(command: str, damage: Callable[[dict[str, Any]], Any], says: str, good: Path) -> None:
    bad = write(good, "bad.json", damage(GOOD[command]))
    code, output = invoke(COMMANDS[command](bad, good))
    assert_clean_exit_2(code, output, bad, says)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_missing_file_exits_2(command: str, good: Path) -> None:
    missing = good / "missing.json"
    code, output = invoke(COMMANDS[command](missing, good))
    assert_clean_exit_2(code, output, missing, "file not found")


def test_run_names_a_malformed_world_file_of_the_scenario(good: Path) -> None:
    world = write(good, "cave.json", broken(WORLD, lambda d: d["network"]["mobility_edges"][0].update(cost=-1)))
    scenario = write(good, "s.json", {**SCENARIO, "world": "cave.json"})
    code, output = invoke(["run", str(scenario), "--log-dir", str(good / "logs")])
    assert_clean_exit_2(code, output, world, "network.mobility_edges[0].cost: ")


def test_diagram_on_a_malformed_bpmn_file(good: Path) -> None:
    for content, says in ((b"<definitions", "not well-formed XML"), (b"\x00\x01", "not well-formed XML"),
                          (b"<x/>", "not a BPMN diagram")):
        bad = write(good, "bad.bpmn", content)
        code, output = invoke(["diagram", str(bad), "--no-plugins"])
        assert_clean_exit_2(code, output, bad, says)


def test_the_real_command_prints_no_traceback(good: Path) -> None:
    bad = write(good, "bad.json", broken(PROBLEM, lambda d: d["network"].update(locations="none")))
    r = subprocess.run([str(CAVEX), "check", str(bad), str(good / "plan.json")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert str(bad) in r.stderr and "network.locations: " in r.stderr
    assert "Traceback" not in r.stdout + r.stderr
