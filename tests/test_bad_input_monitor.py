"""Bad input on the monitor (issue 22, rows 1-9): a log folder is trusted in nothing, every endpoint answers 4xx, never 500.

Each test builds a log folder as ``cavex run`` writes it (tests/data/monitor-battery,
a real mission's logs) and spoils one thing in it, then reads it as the monitor
does and asks the server what a page would.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

with warnings.catch_warnings():  # newer Starlette asks for httpx2 over httpx; either drives the TestClient
    warnings.simplefilter("ignore", DeprecationWarning)
    from starlette.testclient import TestClient

from cavex.cli import app
from cavex.errors import InvalidInput
from monitor.command import replay
from monitor.guard import SECURITY_HEADERS, HostCheck
from monitor.lines import BadLine, parse_line
from monitor.logs import read_folder
from monitor.server import create_app, json_text
from monitor.timeline import Timeline
from monitor.view import state_view
from zenoh_helpers import hub  # noqa: F401 - a fixture

DATA = Path(__file__).parent / "data" / "monitor-battery"
EVENTS = sum(1 for log in DATA.glob("*.jsonl") for line in log.read_text(encoding="utf-8").splitlines() if line.strip())
"""Lines in the logs of tests/data/monitor-battery (all of them good), counted from the recording itself."""


def strict(text: str | bytes) -> Any:
    """JSON as a browser reads it: ``NaN`` and ``Infinity`` are errors."""

    def refuse(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    out = tmp_path / "logs"
    shutil.copytree(DATA, out)
    return out


def add_lines(folder: Path, name: str, *lines: bytes) -> None:
    with open(folder / name, "ab") as f:
        for line in lines:
            f.write(line + b"\n")


def tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (``None`` for a folder or link): to see that nothing changed."""
    return {str(p.relative_to(folder)): None if p.is_dir() or p.is_symlink() else p.read_bytes()
            for p in sorted(folder.rglob("*"))}


def client(folder: Path) -> TestClient:
    return TestClient(create_app(replay(folder)))


def manifest(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "manifest.json").read_text())


def set_manifest(folder: Path, data: dict[str, Any]) -> None:
    (folder / "manifest.json").write_text(json.dumps(data))


# ------------------------------------------------------------------ rows 1, 2, 7: lines
def test_row1_an_infinite_time_is_left_out_and_every_answer_is_json(folder: Path) -> None:
    add_lines(folder, "r1.jsonl", b'{"time": Infinity, "kind": "task", "robot": "r1"}',
              b'{"time": 1798078950.0, "kind": "planned", "robot": "base", "cycle": NaN}')
    m, events = read_folder(folder)
    assert len(events) == EVENTS and m.skipped == 2
    assert any("r1.jsonl: 2 line(s) left out" in n and "Infinity is not JSON" in n and "NaN is not JSON" in n
               for n in m.notes)
    with client(folder) as c:
        for url in ("/api/mission", "/api/state", "/api/state?t=3", "/api/health"):
            r = c.get(url)
            assert r.status_code == 200, url
            strict(r.text)
        assert strict(c.get("/api/mission").text)["skipped"] == 2
    assert strict(json_text({"a": float("inf"), "b": [float("nan"), 1.5]})) == {"a": None, "b": [None, 1.5]}


def test_row1_the_stream_sends_strict_json(folder: Path) -> None:
    import httpx

    from monitor.server import ServerThread

    add_lines(folder, "r1.jsonl", b'{"time": Infinity, "kind": "task", "robot": "r1"}')
    with ServerThread(create_app(replay(folder))) as srv, httpx.stream("GET", srv.url + "/api/stream", timeout=10) as r:
        line = next(x for x in r.iter_lines() if x.startswith("data: "))
    state = strict(line[len("data: "):])
    assert state["events"] == EVENTS and state["skipped"] == 1


def test_the_live_feed_counts_the_lines_it_leaves_out(hub: str) -> None:  # noqa: F811
    import zenoh

    from executive.comm.keys import MissionKeys
    from monitor.live import LiveFeed
    from monitor.logs import MissionModel
    from zenoh_helpers import client as zenoh_client
    from zenoh_helpers import new_mission, wait_until

    mission = new_mission()
    tl = Timeline(MissionModel(name="m", team=["base", "r1"]), [])
    keys = MissionKeys(mission)
    with zenoh_client(hub) as robot_side, LiveFeed(tl, mission, [hub]) as feed:
        time.sleep(0.3)  # the subscription reaches the router
        for payload in (b'{"time": Infinity, "kind": "task"}', b"[" * 100_000, b"\xff\xfe",
                        b'{"time": 1798078950.0, "kind": "move_finished", "at": "4"}'):
            # BLOCK: the default (DROP) may drop the small lines queued behind the 100 kB one under load,
            # as the robots' own event lines may be; this test is about what the feed counts, not the queue
            robot_side.put(keys.events("r1"), payload, congestion_control=zenoh.CongestionControl.BLOCK)
        # patience under load (CI13 at load 3-7 had two of the four after 5 s): the test is about what is counted
        assert wait_until(lambda: len(tl) == 1 and feed.skipped.total == 3, 30), feed.skipped.counts
    assert tl.model.skipped == 3 and strict(json_text(state_view(tl, None)))["skipped"] == 3
    assert any("live r1: 3 line(s) left out" in n for n in feed.skipped.notes())


def test_row2_deep_nesting_is_left_out(folder: Path) -> None:
    add_lines(folder, "r2.jsonl", b"[" * 100_000, b'{"time": 1798078950.0, "kind": "x", "deep": ' + b"[" * 40 + b"]" * 40 + b"}")
    m, events = read_folder(folder)
    assert len(events) == EVENTS and m.skipped == 2
    assert any("nested deeper than 32" in n for n in m.notes)
    with pytest.raises(BadLine, match="nested"):
        parse_line(b'{"a":' * 5000)


def test_row7_absurd_missing_and_torn_times_are_counted(folder: Path) -> None:
    add_lines(folder, "r1.jsonl",
              b'{"time": 1e308, "kind": "task", "robot": "r1"}',
              b'{"time": "soon", "kind": "task"}',
              b'{"time": null, "kind": "task"}',
              b'{"time": 1798078950.0, "kind": 5}',
              b'{"time": 1798078950.0, "kind": "move_started", "to": {"x": 1}}',
              b'{"time": 2798078950.0, "kind": "task"}',
              b'\xff\xfe\x00binary',
              b'{"time": 1798078950.0, "kind": "ta')
    add_lines(folder, "r2.jsonl", b'{"time": 1999078950.0, "kind": "task"}')  # a valid year, years from the rest
    m, events = read_folder(folder)
    assert len(events) == EVENTS and m.skipped == 9
    note = next(n for n in m.notes if n.startswith("r1.jsonl"))
    for reason in ("8 line(s) left out", "time is not between the years 2000 and 2100", "time is not epoch seconds",
                   "no time", "no kind", "to of a move_started event is not an id", "not UTF-8", "not JSON"):
        assert reason in note, reason
    assert any(n.startswith("r2.jsonl: 1 line(s)") and "more than a week" in n for n in m.notes)
    assert Timeline(m, events).duration < 3600


def test_the_command_reports_the_lines_left_out_at_start_up(folder: Path) -> None:
    import subprocess
    import sys

    add_lines(folder, "r1.jsonl", b'{"time": Infinity}', b"[" * 100_000)
    from executive.comm.zenoh_config import free_port

    proc = subprocess.Popen([sys.executable, "-m", "cavex", "monitor", str(folder), "--port", str(free_port())],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        said = [proc.stdout.readline().decode() for _ in range(3)]  # type: ignore[union-attr]
    finally:
        proc.terminate()
        proc.wait(10)
    assert said[0].startswith(f"replaying {EVENTS} events")
    assert said[1].startswith("note: r1.jsonl: 2 line(s) left out") and "nested deeper" in said[1]
    assert said[2].startswith("monitor: http://127.0.0.1:")


# ------------------------------------------------------------------ rows 3, 4, 9: the folder's files
def test_row3_a_diagram_that_is_a_directory_is_a_note(folder: Path) -> None:
    (folder / "diagram.bpmn").unlink()
    (folder / "diagram.bpmn").mkdir()
    m, _ = read_folder(folder)
    assert any("diagram.bpmn cannot be read" in n and "is a directory" in n for n in m.notes)
    with client(folder) as c:
        assert c.get("/api/diagram.bpmn").status_code == 200  # the shipped diagram instead
        assert c.get("/api/diagram.svg").status_code == 200


@pytest.mark.parametrize("text, says", [
    (b"this is not XML", "not XML"),
    (b'<definitions xmlns="http://www.omg.org/spec/BPMN/20100524/MODEL"><process id="p"/></definitions>',
     "no bpmndi:BPMNPlane"),
    (b'<?xml version="1.0"?><!DOCTYPE d [<!ENTITY a "aaaaaaaaaa">' + b"".join(
        b'<!ENTITY %s "%s">' % (f"a{i + 1}".encode() if i else b"a1", (b"&a%d;" % i if i else b"&a;") * 10)
        for i in range(8)) + b']><d>&a8;</d>', "not XML"),
], ids=["not-xml", "no-di", "xml-bomb"])
def test_row4_a_diagram_that_matches_its_hash_but_cannot_be_drawn_is_422(folder: Path, text: bytes, says: str) -> None:
    (folder / "diagram.bpmn").write_bytes(text)
    data = manifest(folder)
    data["diagram"]["sha256"] = hashlib.sha256(text).hexdigest()
    set_manifest(folder, data)
    m, _ = read_folder(folder)
    assert any("diagram.bpmn cannot be drawn" in n for n in m.notes)
    with client(folder) as c:
        r = c.get("/api/diagram.svg")
        assert r.status_code == 422 and says in r.json()["error"] and "robot.bpmn cannot be drawn" in r.json()["error"]
        assert c.get("/api/diagram.svg", params={"robot": "r1"}).status_code == 200  # r1's own diagram is fine


@pytest.mark.parametrize("field, name", [
    ("diagram", "UP/etc/passwd"), ("diagram", "/etc/passwd"), ("world", "../outside.json"),
    ("r1", "diagrams/../../outside.bpmn"), ("link", "diagram-link.bpmn"),
])
def test_row9_a_manifest_naming_a_file_outside_the_folder_is_refused(folder: Path, field: str, name: str) -> None:
    import os

    outside = folder.parent / "outside.bpmn"
    outside.write_bytes(b"secret")
    name = name.replace("UP", os.path.relpath("/", folder))  # as many ../ as lead to /
    data = manifest(folder)
    if field == "world":
        data["world"] = name
    elif field == "r1":
        data["diagrams"]["r1"]["file"] = name
    else:
        if field == "link":
            (folder / name).symlink_to(outside)
        data["diagram"]["file"] = name
        data["diagram"]["sha256"] = hashlib.sha256(Path(folder / name).read_bytes()).hexdigest()
    set_manifest(folder, data)
    before = tree(folder.parent)
    with pytest.raises(InvalidInput, match="points outside the folder") as err:
        read_folder(folder)
    assert "manifest.json" in err.value.source
    result = CliRunner().invoke(app, ["monitor", str(folder), "--port", "0"])
    assert result.exit_code == 2 and "points outside the folder" in result.output and "Traceback" not in result.output
    assert tree(folder.parent) == before


def test_a_log_that_links_outside_the_folder_is_not_read(folder: Path) -> None:
    outside = folder.parent / "elsewhere.jsonl"
    outside.write_text('{"time": 1798078950.0, "kind": "task", "robot": "r9"}\n')
    (folder / "r9.jsonl").symlink_to(outside)
    m, events = read_folder(folder)
    assert len(events) == EVENTS and "r9" not in {e.get("robot") for e in events}
    assert any("r9.jsonl" in n and "a link that leads outside the folder" in n for n in m.notes)


# ------------------------------------------------------------------ rows 5, 6: the command's options
@pytest.mark.parametrize("port", ["-1", "70000"])
def test_row5_a_port_out_of_range_is_named(folder: Path, port: str) -> None:
    before = tree(folder)
    result = CliRunner().invoke(app, ["monitor", str(folder), "--port", port])
    assert result.exit_code == 2 and "--port: must be 0..65535" in result.output and "Traceback" not in result.output
    assert tree(folder) == before


def test_a_host_that_is_no_address_is_named(folder: Path) -> None:
    result = CliRunner().invoke(app, ["monitor", str(folder), "--host", "nosuch.invalid"])
    assert result.exit_code == 2 and "--host: 'nosuch.invalid' is not an address of this machine" in result.output


def test_row6_a_missing_diagram_is_named_before_connecting(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["monitor", "--mission", "m-1", "--connect", "tcp/127.0.0.1:1",
                                      "--diagram", str(tmp_path / "missing.bpmn")])
    assert result.exit_code == 2 and "--diagram:" in result.output and "file not found" in result.output
    assert "Traceback" not in result.output and "Zenoh" not in result.output and tree(tmp_path) == {}


def test_replay_refuses_the_options_of_a_live_mission(folder: Path, tmp_path: Path) -> None:
    world = tmp_path / "w.json"
    world.write_text("{}")
    result = CliRunner().invoke(app, ["monitor", str(folder), "--world", str(world)])
    assert result.exit_code == 2 and "--world: does not apply: it is for a live mission" in result.output


# ------------------------------------------------------------------ row 8 and the other endpoints
def test_row8_unknown_robots_kinds_and_diagrams_are_4xx(folder: Path) -> None:
    with client(folder) as c:
        for url, status, says in [
            ("/api/state?robot=nobody", 404, "robot='nobody' is not in the team (base, r1, r2)"),
            ("/api/state?kind=gossip", 400, "kind='gossip' is not one of plan, info"),
            ("/api/stream?robot=nobody", 404, "robot='nobody'"),
            ("/api/state?t=1e999", 400, "t must be seconds"),
            ("/api/state?limit=many", 400, "limit"),
            ("/api/diagram.bpmn?robot=nobody", 404, "robot='nobody'"),
            ("/api/diagram.svg?diagram=nope.bpmn", 404, "diagram='nope.bpmn'"),
            ("/api/diagram.bpmn?robot=r1&diagram=robot.bpmn", 400, "not both"),
        ]:
            r = c.get(url)
            assert r.status_code == status and says in strict(r.text)["error"], url
        assert c.get("/api/state?robot=r1&kind=plan").status_code == 200


# ------------------------------------------------------------------ the Host header and the security headers
def test_the_host_header_must_name_the_served_address(folder: Path) -> None:
    hosts = HostCheck.serving("127.0.0.1", 8470)
    with TestClient(create_app(replay(folder), hosts=hosts), base_url="http://127.0.0.1:8470") as c:
        for host in ("127.0.0.1:8470", "localhost:8470", "[::1]:8470", "10.1.2.3:8470"):
            assert c.get("/api/health", headers={"host": host}).status_code == 200, host
        for host, says in [("evil.example:8470", "is not this monitor's address"), ("127.0.0.1:9999", "names port 9999"),
                           ("localhost", "names no port"), ("[::1", "not host[:port]")]:
            r = c.get("/api/state", headers={"host": host})
            assert r.status_code == 421 and says in r.json()["error"], host
            assert r.headers["x-frame-options"] == "DENY"
    assert hosts.problem(None) == "the request has no Host header"


def test_every_answer_carries_the_security_headers(folder: Path) -> None:
    with client(folder) as c:
        for url in ("/", "/api/mission", "/api/state?robot=nobody", "/static/monitor.js", "/api/diagram.svg"):
            r = c.get(url)
            for name, value in SECURITY_HEADERS.items():
                assert r.headers[name] == value, (url, name)
        assert "frame-ancestors 'none'" in SECURITY_HEADERS["content-security-policy"]


# ------------------------------------------------------------------ random lines and manifests
_REAL = [line for name in ("base.jsonl", "r1.jsonl", "radio.jsonl")
         for line in (DATA / name).read_bytes().splitlines()[::97]]
"""A sample of real lines of every kind, to mutate."""

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


@st.composite
def _mutated(draw: st.DrawFn, seed: dict[str, Any]) -> Any:
    doc = dict(seed)
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from([*sorted(doc), "time", "kind", "robot", "at", "cycle", "locations", "edges", "label"]))
        doc[key] = draw(_JSON | st.sampled_from([1e308, -1.0, "2027-01-15T08:00:00", "", "*", "r²", "\ud800"]))
    return doc


@st.composite
def _line(draw: st.DrawFn) -> bytes:
    real = draw(st.sampled_from(_REAL))
    kind = draw(st.integers(0, 4))
    if kind == 0:
        return draw(st.binary(max_size=120)).replace(b"\n", b" ")
    if kind == 1:
        return json.dumps(draw(_JSON)).encode()
    if kind == 2:
        cut = draw(st.integers(0, len(real)))
        return real[:cut]
    if kind == 3:
        return real
    doc = draw(_mutated(json.loads(real)))
    try:
        return json.dumps(doc).encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate: write it escaped, as a careless writer would
        return json.dumps(doc, ensure_ascii=True).encode()


@st.composite
def _manifest(draw: st.DrawFn) -> bytes | None:
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return None
    if kind == 1:
        return json.dumps(draw(_JSON)).encode()
    data = json.loads((DATA / "manifest.json").read_text())
    for _ in range(draw(st.integers(1, 3))):
        field = draw(st.sampled_from(["team", "base", "world", "scenario", "diagram", "diagrams", "name", "mission"]))
        data[field] = draw(_JSON | st.sampled_from(["../x", "/etc/passwd", "diagram.bpmn", "r1.jsonl", "", "\x00"]))
    return json.dumps(data).encode()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(lines=st.lists(_line(), max_size=12), manifest_text=_manifest(), radio=st.lists(_line(), max_size=4))
def test_random_lines_and_manifests_never_raise_out_of_the_reader(lines: list[bytes], manifest_text: bytes | None,
                                                                  radio: list[bytes]) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "logs"
        shutil.copytree(DATA, folder)
        add_lines(folder, "r1.jsonl", *lines)
        add_lines(folder, "radio.jsonl", *radio)
        if manifest_text is None:
            (folder / "manifest.json").unlink()
        else:
            (folder / "manifest.json").write_bytes(manifest_text)
        try:
            m, events = read_folder(folder)
        except InvalidInput as exc:  # a malformed manifest: the command says so, with exit status 2
            assert "manifest.json" in exc.source or exc.source == str(folder)
            return
        assert m.skipped + len(events) >= EVENTS - 1  # every line is kept or counted (the torn one may merge)
        with TestClient(create_app(Timeline(m, events))) as c:
            for url in ("/api/mission", "/api/state", "/api/state?t=1", "/api/state?robot=r1", "/api/diagram.svg"):
                r = c.get(url)
                assert r.status_code < 500, (url, r.text)
                if r.headers["content-type"].startswith("application/json"):
                    strict(r.text)


def test_the_page_shows_the_notes_and_an_undrawable_diagram_as_text(folder: Path) -> None:
    """In Chromium, under the security headers: the notes in the header, the 422's reason where the diagram goes."""
    from monitor.browser import Browser
    from monitor.server import ServerThread
    from monitor_page import chromium_or_skip

    chromium = chromium_or_skip()
    add_lines(folder, "r1.jsonl", b'{"time": Infinity, "kind": "task"}', b"<script>alert(1)</script>")
    (folder / "diagram.bpmn").write_bytes(b"<definitions/>")
    data = manifest(folder)
    data["diagram"]["sha256"] = hashlib.sha256(b"<definitions/>").hexdigest()
    set_manifest(folder, data)
    with ServerThread(create_app(replay(folder))) as srv, Browser(1200, 800, chromium) as b:
        b.open(f"{srv.url}/?renderer=svg&t=1")
        b.wait_for("document.body.dataset.ready === 'true'", 60, "the monitor page ready")
        notes = b.evaluate("[...document.querySelectorAll('#notes li')].map(li => li.textContent)")
        shown = b.evaluate("document.getElementById('diagram').textContent")
        assert b.evaluate("document.getElementById('notes').hidden") is False
        assert b.console_errors() == []
    assert any("r1.jsonl: 2 line(s) left out" in n and "Infinity is not JSON" in n for n in notes), notes
    assert any("cannot be drawn" in n for n in notes) and "robot.bpmn cannot be drawn" in shown
