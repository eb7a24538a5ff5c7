"""A robot's presence (inbox and liveliness token) before its transport exists, and the world as the router."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cavex.errors import InvalidInput, TransportError
from executive.comm.keys import MissionKeys
from executive.comm.messages import MessageFactory, encode
from executive.comm.presence import Presence
from executive.comm.zenoh_config import free_port, local_endpoint
from executive.comm.zenoh_transport import ZenohTransport
from sim.hub import connect_when_up
from sim.world_service import wait_for_world
from tests.zenoh_helpers import WORLD, client, hub, new_mission, wait_until  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent


def test_what_reaches_a_presence_before_its_transport_is_received_first(hub: str) -> None:  # noqa: F811
    mission = new_mission()
    keys = MissionKeys(mission)
    early = [encode(MessageFactory(mission, "a").info("b", "a", i, step=0)) for i in range(3)]
    with client(hub) as sa, client(hub) as sb:
        presence = Presence(sb, mission, "b")
        with ZenohTransport("a", mission, sa) as a:
            assert a.wait_for_peers(["b"], timeout=2.0)  # b is seen before its transport exists
            assert a.presence.appeared("b") <= time.monotonic() and a.presence.appeared("zz") is None
            for data in early:
                sa.put(keys.rx("b"), data)
            assert wait_until(lambda: presence.inbox.qsize() == 3)
            b = ZenohTransport("b", mission, sb, presence=presence)
            try:
                assert [b.recv(timeout=1.0).payload for _ in range(3)] == [0, 1, 2]
                assert b.peers() == {"a"}
            finally:
                b.close()
            assert presence.closed
            assert wait_until(lambda: a.peers() == set(), timeout=2.0)  # closing the transport withdrew the token


def test_a_presence_of_another_robot_or_session_is_refused(hub: str) -> None:  # noqa: F811
    mission = new_mission()
    with client(hub) as s1, client(hub) as s2:
        presence = Presence(s1, mission, "a")
        try:
            with pytest.raises(TransportError, match="presence of 'a'"):
                ZenohTransport("b", mission, s1, presence=presence)
            with pytest.raises(TransportError, match="another session"):
                ZenohTransport("a", mission, s2, presence=presence)
        finally:
            presence.close()


def test_a_bad_robot_id_names_the_field(hub: str) -> None:  # noqa: F811
    with client(hub) as s, pytest.raises(InvalidInput, match="robot_id"):
        Presence(s, new_mission(), "no/slash")


def test_presence_loads_neither_pydantic_nor_the_message_models() -> None:
    probe = "import sys, executive.comm.presence, executive.robot.process\nprint(sorted(sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True)
    loaded = set(eval(out.stdout))  # a list of module names
    assert not {"pydantic", "executive.comm.messages", "SpiffWorkflow"} & loaded


BEFORE_THE_TOKEN = {
    "cavex", "cavex.checks", "cavex.cli", "cavex.cli.robot", "cavex.errors", "cavex.ids", "cavex.lazy", "cavex.textfile",
    "executive", "executive.comm", "executive.comm.keys", "executive.comm.presence", "executive.comm.zenoh_config",
    "executive.robot", "executive.robot.process",
}
"""cavex's modules a ``cavex robot`` process has loaded when it declares its presence (each costs all robots' discovery)."""


def test_a_robot_process_declares_its_token_with_only_what_the_token_needs(hub: str) -> None:  # noqa: F811
    probe = (
        "import json, sys\n"
        "import executive.comm.presence as presence\n"
        "def announced(*args, **kwargs):\n"
        "    print(json.dumps(sorted(sys.modules)), flush=True)\n"
        "    raise SystemExit(0)\n"
        "presence.Presence = announced\n"
        "from cavex.cli.robot import run_fast\n"
        "run_fast(['/x/cavex', 'robot', '--id', 'r1', '--scenario', 'pyproject.toml', '--mission', 'm1',"
        f" '--connect', {hub!r}])\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True, timeout=60)
    loaded = set(json.loads(out.stdout.splitlines()[-1]))
    ours = {m for m in loaded if m.split(".")[0] in {"cavex", "executive", "planner", "sim", "monitor", "rosbody"}}
    assert ours == BEFORE_THE_TOKEN, (sorted(ours - BEFORE_THE_TOKEN), sorted(BEFORE_THE_TOKEN - ours))
    heavy = {"pydantic", "SpiffWorkflow", "hashlib", "socket"}  # the models, the engine, the checkpoint's, free_port's
    assert not heavy & loaded, sorted(heavy & loaded)


def test_the_world_is_the_router_robots_connect_to(tmp_path: Path) -> None:
    world_file = tmp_path / "world.json"
    world_file.write_text(json.dumps(WORLD))
    endpoint = local_endpoint(free_port())
    mission = new_mission()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cavex", "world", str(world_file), "--mission", mission, "--listen", endpoint,
         "--time-scale", "0", "--robot", "a", "--robot", "b"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )
    try:
        session = connect_when_up(endpoint, "test session", 30.0, alive=lambda: proc.poll() is None)
        try:
            assert wait_for_world(session, mission, timeout=10.0)["base"] == "A"
            with ZenohTransport("a", mission, session) as a, ZenohTransport("b", mission, endpoint) as b:
                factory = MessageFactory(mission, "a")
                msg = None
                for _ in range(20):  # until the radio's subscription and b's have met on the router
                    a.send(factory.info("b", "a", "hello", step=0))  # both at the base: in range
                    msg = b.recv(timeout=0.25)
                    if msg is not None:
                        break
                assert msg is not None and msg.payload == "hello"
        finally:
            session.close()
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
    assert f"listening on {endpoint}" in out.decode()


def test_connecting_to_a_router_that_never_comes_says_where() -> None:
    endpoint = local_endpoint(free_port())
    start = time.monotonic()
    with pytest.raises(TransportError, match=f"no router answered at {endpoint} within 0.3 s"):
        connect_when_up(endpoint, "test session", 0.3)
    with pytest.raises(TransportError, match=r"its router.s process ended"):
        connect_when_up(endpoint, "test session", 10.0, alive=lambda: False)
    assert time.monotonic() - start < 5.0


def test_a_world_without_listen_or_connect_is_a_usage_error(tmp_path: Path) -> None:
    world_file = tmp_path / "world.json"
    world_file.write_text(json.dumps(WORLD))
    r = subprocess.run([sys.executable, "-m", "cavex", "world", str(world_file), "--mission", "m1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--listen" in r.stderr and "--connect" in r.stderr
