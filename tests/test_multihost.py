"""Across machines: the world (with the radio), the base station and each robot on its own host.

The hosts are Linux network namespaces this test makes itself: a LAN switch (a
bridge) in the hub's namespace and one veth pair per host, with private
addresses (10.213.0.0/24) that exist only inside those namespaces. Every
process is started with the command a user types on a real machine
(``cavex hub --listen``, ``cavex world --connect``, ``cavex robot --connect``
or ``--zenoh-config``), inside its host with ``ip netns exec``. Needs root;
skipped otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import pytest

from planner.files import write_json
from sim.launcher import mission_result
from sim.mission import MissionResult
from sim.scenario import Scenario, load_scenario, resolve_world

pytestmark = pytest.mark.slow

CAVEX = Path(sys.executable).with_name("cavex")
SUBNET = "10.213.0"
"""The test LAN: the hub is .1, the other hosts .2 upwards (inside the test's namespaces only)."""
PORT = 7447
HUB = f"tcp/{SUBNET}.1:{PORT}"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``ip ARGS``; raise with its stderr when it fails and ``check``."""
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)} failed: {r.stderr.strip()}")
    return r


def _netns_unavailable() -> str | None:
    """Why this test cannot make network namespaces here, or None when it can."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces (ip netns add) and veth pairs"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"cxprobe{os.getpid()}"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"ip netns add does not work here: {r.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return None


@dataclass
class Host:
    """One machine of the test LAN: a namespace, its network device and address."""

    name: str
    ns: str
    addr: str
    dev: str
    """the host's end of its veth pair (its network card)"""
    port: str
    """the other end, plugged into the switch"""


@dataclass
class Lan:
    """A switched private LAN of namespaces: the hub host holds the switch, each other host one cable."""

    tag: str
    names: Sequence[str]
    hub: Host = field(init=False)
    hosts: dict[str, Host] = field(init=False)

    def __post_init__(self) -> None:
        self.hub = Host("hub", f"{self.tag}-hub", f"{SUBNET}.1", f"{self.tag}br", "")
        self.hosts = {
            n: Host(n, f"{self.tag}-{n}", f"{SUBNET}.{i}", f"{self.tag}h{i}", f"{self.tag}p{i}")
            for i, n in enumerate(self.names, start=2)
        }

    def namespaces(self) -> list[str]:
        return [self.hub.ns, *(h.ns for h in self.hosts.values())]

    def create(self) -> None:
        """Make the namespaces, the switch and one veth pair per host; nothing is added to the root namespace."""
        hub = self.hub
        _ip("netns", "add", hub.ns)
        _ip("-n", hub.ns, "link", "set", "lo", "up")
        _ip("-n", hub.ns, "link", "add", hub.dev, "type", "bridge")
        _ip("-n", hub.ns, "addr", "add", f"{hub.addr}/24", "dev", hub.dev)
        _ip("-n", hub.ns, "link", "set", hub.dev, "up")
        for h in self.hosts.values():
            _ip("netns", "add", h.ns)
            _ip("-n", h.ns, "link", "set", "lo", "up")
            _ip("-n", hub.ns, "link", "add", h.port, "type", "veth", "peer", "name", h.dev, "netns", h.ns)
            _ip("-n", hub.ns, "link", "set", h.port, "master", hub.dev)
            _ip("-n", hub.ns, "link", "set", h.port, "up")
            _ip("-n", h.ns, "addr", "add", f"{h.addr}/24", "dev", h.dev)
            _ip("-n", h.ns, "link", "set", h.dev, "up")

    def delete(self) -> None:
        """Remove every namespace of this LAN (their veth pairs go with them); ignores what is already gone."""
        for ns in self.namespaces():
            _ip("netns", "del", ns, check=False)

    def link(self, name: str, up: bool) -> None:
        """Plug (``up``) or unplug host ``name``'s cable: its network device goes up or down."""
        h = self.hosts[name]
        _ip("-n", h.ns, "link", "set", h.dev, "up" if up else "down")

    def reaches_hub(self, name: str) -> bool:
        """Whether host ``name`` can open a TCP connection to the hub's port right now."""
        probe = f"import socket; socket.create_connection(({self.hub.addr!r}, {PORT}), timeout=1).close()"
        r = subprocess.run(["ip", "netns", "exec", self.hosts[name].ns, sys.executable, "-c", probe],
                           capture_output=True, timeout=20)
        return r.returncode == 0


@pytest.fixture
def lan() -> Iterator[Lan]:
    """A hub host plus world, base and two robot hosts; always taken down afterwards."""
    why = _netns_unavailable()
    if why is not None:
        pytest.skip(why)
    net = Lan(f"cx{os.getpid()}", ["world", "base", "r1", "r2"])
    try:
        net.create()
        yield net
    finally:
        net.delete()


@dataclass
class Running:
    """The processes of one mission across the LAN and where their output goes."""

    lan: Lan
    logs: Path
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    outputs: dict[str, IO[bytes]] = field(default_factory=dict)

    def start(self, name: str, host: str, *args: str) -> subprocess.Popen[bytes]:
        """Start ``cavex ARGS`` on ``host`` (its namespace), output to ``<logs>/<name>.out``."""
        ns = self.lan.hub.ns if host == "hub" else self.lan.hosts[host].ns
        out = open(self.logs / f"{name}.out", "wb")  # noqa: SIM115 - closed in close()
        self.outputs[name] = out
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        p = subprocess.Popen(["ip", "netns", "exec", ns, str(CAVEX), *args], stdout=out, stderr=subprocess.STDOUT, env=env)
        self.procs[name] = p
        return p

    def output(self, name: str) -> str:
        path = self.logs / f"{name}.out"
        return path.read_text(errors="replace") if path.exists() else ""

    def wait_for(self, name: str, ok: Callable[[str], bool], timeout: float) -> None:
        """Wait until ``name``'s output satisfies ``ok``; fail with the output if it exits or times out."""
        deadline = time.monotonic() + timeout
        while not ok(self.output(name)):
            if self.procs[name].poll() is not None:
                pytest.fail(f"{name} exited with {self.procs[name].returncode}:\n{self.output(name)}")
            if time.monotonic() > deadline:
                pytest.fail(f"{name} not ready within {timeout:g} s:\n{self.output(name)}")
            time.sleep(0.05)

    def stop(self) -> None:
        """SIGTERM every process still running, SIGKILL what does not exit within 5 s."""
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
        deadline = time.monotonic() + 5.0
        for p in self.procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in self.outputs.values():
            f.close()


def _events(path: Path, kind: str) -> list[dict[str, Any]]:
    """The events of one kind in a robot's event log (lines still being written are skipped)."""
    out = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                e = json.loads(line)
            except json.JSONDecodeError:
                continue
            if e.get("kind") == kind:
                out.append(e)
    return out


def _radio(logs: Path) -> list[dict[str, Any]]:
    """The radio's decisions so far (the world writes one line per copy of a message)."""
    path = logs / "radio.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break  # the last line may be half written
    return out


def _files(tmp: Path, robots: int, lease_ms: int) -> tuple[Scenario, Path, Path, Path]:
    """Scenario, world, mission key and the hosts' Zenoh config, as a user would copy them to every host."""
    world = resolve_world(Scenario(world="cave20", seed=3))
    world_file = tmp / "cave20.json"
    write_json(world_file, world)
    scenario_file = tmp / "mission.json"
    scenario_file.write_text(json.dumps({
        "format": "cavex-scenario/1", "name": "across", "world": world_file.name, "seed": 3, "robots": robots,
        "time_scale": 0.02, "planner": {"time_limit": 30}, "limits": {"max_wall_seconds": 120},
    }))
    scenario, _ = load_scenario(scenario_file)
    key_file = tmp / "mission.key"
    key_file.write_text(os.urandom(32).hex())
    key_file.chmod(0o600)
    zenoh_file = tmp / "lan.json5"
    zenoh_file.write_text(
        "{ connect: { retry: { period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2 } },\n"
        "  scouting: { multicast: { enabled: false } },\n"
        f"  transport: {{ link: {{ tx: {{ lease: {lease_ms} }} }} }} }}\n"
    )
    return scenario, scenario_file, key_file, zenoh_file


def _summaries(logs: Path, team: Sequence[str]) -> dict[str, dict[str, Any]]:
    return {r: json.loads((logs / f"{r}.summary.json").read_text()) for r in team if (logs / f"{r}.summary.json").exists()}


@dataclass
class Cut:
    """What happened while one host's cable was out."""

    host: str
    seconds: float
    reached_hub_during: bool
    reached_hub_after: bool
    unplugged: list[dict[str, Any]]
    """the radio's decisions logged while the cable was out"""
    after: int
    """how many radio decisions had been logged when the cable went back in"""


def _fly(
    lan: Lan, tmp: Path, cut: str | None = None, seconds: float = 4.0, configured: Sequence[str] = (), lease_ms: int = 10_000
) -> tuple[MissionResult, Cut | None, dict[str, str]]:
    """Run the mission across the LAN; optionally unplug host ``cut`` for ``seconds`` once every robot has moved.

    Hosts in ``configured`` (``hub``, ``world``, robot ids) start from the shared
    Zenoh config file (link lease ``lease_ms``), the others from flags only.
    Returns the mission result, the cut, and the namespace each process ran in.
    """
    scenario, scenario_file, key_file, zenoh_file = _files(tmp, len(lan.names) - 2, lease_ms)
    logs = tmp / "logs"
    logs.mkdir()
    mission = f"across-{os.getpid()}"
    team = scenario.team()
    run = Running(lan, logs)
    outage: Cut | None = None

    def zenoh(host: str) -> list[str]:
        return ["--zenoh-config", str(zenoh_file)] if host in configured else []

    began = time.monotonic()
    try:
        run.start("hub", "hub", "hub", "--listen", HUB, *zenoh("hub"))
        run.wait_for("hub", lambda out: HUB in out, 20)
        run.start("world", "world", "world", str(tmp / "cave20.json"), "--mission", mission, "--connect", HUB,
                  "--time-scale", str(scenario.time_scale), "--log-dir", str(logs),
                  *[x for r in team for x in ("--robot", r)], *zenoh("world"))
        run.wait_for("world", lambda out: f"for mission {mission}" in out, 30)
        for rid in team:
            run.start(rid, rid, "robot", "--id", rid, "--scenario", str(scenario_file), "--mission", mission,
                      "--connect", HUB, "--key-file", str(key_file), "--log-dir", str(logs), *zenoh(rid))
        where = {name: _ip("netns", "identify", str(p.pid), check=False).stdout.strip() for name, p in run.procs.items()}
        deadline = time.monotonic() + 100
        if cut is not None:
            # mid-mission: every robot holds the first plan and has driven (so every session is open)
            while not all(_events(logs / f"{r}.jsonl", "move_finished") for r in team[1:]):
                assert time.monotonic() < deadline, "the robots did not move"
                assert all(run.procs[r].poll() is None for r in team), "a robot ended before the cut"
                time.sleep(0.05)
            lan.link(cut, up=False)
            time.sleep(0.3)  # what was already on the wire gets through
            before = len(_radio(logs))
            time.sleep(seconds / 2 - 0.3)
            during = lan.reaches_hub(cut)
            time.sleep(seconds / 2)
            radio = _radio(logs)
            lan.link(cut, up=True)
            outage = Cut(cut, seconds, during, lan.reaches_hub(cut), radio[before:], len(radio))
        while any(run.procs[r].poll() is None for r in team):
            if any(run.procs[r].poll() not in (None, 0) for r in team):
                break  # as in `cavex run`: one robot down ends the mission
            if time.monotonic() > deadline:
                running = [r for r in team if run.procs[r].poll() is None]
                pytest.fail(f"{', '.join(running)} still running after 100 s:\n{run.output(running[0])[-2000:]}")
            time.sleep(0.1)
    finally:
        run.stop()
    world = resolve_world(scenario, tmp)
    summaries = _summaries(logs, team)
    failed = {r: s.get("error") for r, s in summaries.items() if not s.get("completed")}
    assert not failed and len(summaries) == len(team), (
        f"robots failed: {failed}, exit codes {({r: run.procs[r].returncode for r in team})}\n"
        + "\n".join(f"{r}: {run.output(r)[-600:]}" for r in team)
    )
    result = mission_result(scenario, world.name or "cave20", len(world.network.locations), world.base, summaries,
                            time.monotonic() - began, str(logs / "base.jsonl"))
    return result, outage, where


def _assert_complete(result: MissionResult, logs: Path) -> None:
    """The whole cave reached the base, every robot came home, every message was signed and accepted."""
    assert result.complete and result.robots_home, result.model_dump_json(indent=1)
    assert result.locations_known_at_base == result.locations_total == 20
    for rid in ("base", "r1", "r2"):
        auth = json.loads((logs / f"{rid}.summary.json").read_text())["auth"]
        assert auth is not None and sum(auth.values()) == 0, f"{rid} rejected messages: {auth}"


def test_hub_listens_on_the_endpoints_it_is_given(tmp_path: Path) -> None:
    """``cavex hub --listen`` (repeatable, beside ``--port``) prints and serves each endpoint; bad ones are refused."""
    from executive.comm.zenoh_config import free_port, local_endpoint, open_session, zenoh_config

    bad = subprocess.run([str(CAVEX), "hub", "--listen", "10.0.0.1:7447"], capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "listen" in bad.stderr and "'10.0.0.1:7447' is not <protocol>/<address>:<port>" in bad.stderr
    one, two = local_endpoint(free_port()), free_port()
    hub = subprocess.Popen([str(CAVEX), "hub", "--listen", one, "--port", str(two)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        assert hub.stdout is not None
        printed = [hub.stdout.readline().strip(), hub.stdout.readline().strip()]
        assert printed == [one, local_endpoint(two)]
        for endpoint in printed:
            session = open_session(zenoh_config("client", connect=[endpoint]), "probe")
            try:
                assert session.info.routers_zid(), f"no router at {endpoint}"
            finally:
                session.close()
        hub.terminate()
        _, err = hub.communicate(timeout=10)
        assert hub.returncode == 0 and f"hub {one}, {local_endpoint(two)} stopped" in err
    finally:
        if hub.poll() is None:
            hub.kill()
            hub.wait()


@pytest.mark.parametrize("host", ["r1", "world"])
def test_mission_across_hosts_survives_one_host_unplugged_for_seconds(lan: Lan, tmp_path: Path, host: str) -> None:
    """World and radio, base station and each robot on its own host; one host's cable is out for 4 s mid-mission.

    Every host starts from flags only (cavex's 2 s lease, shorter than the cut): the
    unplugged host's session drops and comes back, and its requests to the world
    are asked again until answered.
    """
    result, cut, where = _fly(lan, tmp_path, cut=host)
    assert where == {"hub": lan.hub.ns, **{h: lan.hosts[h].ns for h in ("world", "base", "r1", "r2")}}
    assert cut is not None
    assert not cut.reached_hub_during and cut.reached_hub_after, "the cable was out, then back"
    _assert_complete(result, tmp_path / "logs")
    radio = _radio(tmp_path / "logs")
    assert {d["sender"] for d in radio} == {"base", "r1", "r2"}, "every robot's host talked through the radio"
    if host == "world":  # the radio medium itself was cut off: nothing reached it
        assert cut.unplugged == []
    else:  # nothing from the unplugged robot reached the radio; its traffic came back afterwards
        assert cut.unplugged and all(d["sender"] != host for d in cut.unplugged)
        assert any(d["sender"] == host for d in radio[cut.after:])
        # every message that waits for an acknowledgement (a plan, information) sent to it while the cable was out
        # came again afterwards, under its number; position reports and acks are not sent again (the next report
        # supersedes them), and whether any such message falls into the cut depends on the mission's timing
        # (exploring homeward, a robot's walk swaps through the world's rounds, not the radio)
        missed = {(d["sender"], d["receiver"], d["kind"], d["seq"]) for d in cut.unplugged
                  if d["receiver"] == host and d["kind"] not in ("position", "ack", "heartbeat")}
        again = {(d["sender"], d["receiver"], d["kind"], d["seq"]) for d in radio[cut.after:]}
        assert missed <= again, f"sent again after the cut: {sorted(again & missed)} of {sorted(missed)}"
