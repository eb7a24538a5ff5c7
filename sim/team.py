"""A whole team in one process: the base station and robots, each on its own thread.

For unit tests and quick demos only: robots talk over the in-memory transport
and move in a :class:`~sim.body.SimulatedBody` world (the ground truth); its
explorers swap in rounds (:mod:`sim.rounds`) on the bodies' step history, as
the world process holds them for ``cavex run``.  Real missions
run one OS process per robot (``cavex run``).
"""

from __future__ import annotations

import io
import threading
from dataclasses import dataclass, field
from typing import Any

from cavex.errors import ExecutiveError
from executive.comm.transport import Faults, InMemoryNetwork, InMemoryTransport
from executive.robot.host import RobotHost
from executive.robot.runtime import RobotConfig, RobotRuntime
from planner.network import Network
from sim.body import SimulatedBody
from sim.positions import PositionHistory
from sim.rounds import SwapRounds

__all__ = ["Team", "run_team"]


@dataclass
class Team:
    """The robots of an in-process mission, after it ran."""

    hosts: dict[str, RobotHost]
    positions: dict[str, str]
    network: InMemoryNetwork
    logs: dict[str, io.StringIO] = field(default_factory=dict)
    errors: dict[str, BaseException] = field(default_factory=dict)

    @property
    def base(self) -> RobotRuntime:
        return next(h.runtime for h in self.hosts.values() if h.runtime.is_base)


class _FieldTransport(InMemoryTransport):
    """An in-memory transport whose explorers swap in the team's rounds (:mod:`sim.rounds`), as over Zenoh."""

    holds_rounds = True

    def __init__(self, network: InMemoryNetwork, robot: str, mission: str | None, rounds: SwapRounds) -> None:
        super().__init__(network, robot, mission)
        self.rounds = rounds

    def swap_round(self, step: int, peers: dict[str, int], swap: dict[str, Any]) -> list[dict[str, Any]]:
        done = threading.Event()
        heard: list[list[dict[str, Any]]] = []

        def answer(got: list[dict[str, Any]]) -> None:
            heard.append(got)
            done.set()

        self.rounds.post(self.robot, step, peers, swap, answer)
        while not done.wait(1.0):
            if self.closed:
                raise ExecutiveError(f"robot {self.robot!r}: the team stopped during the swaps of step {step}")
            self.rounds.check()
        return heard[0]

    def leave_rounds(self, step: int) -> None:
        self.rounds.leave(self.robot, step)


def run_team(
    world: Network,
    base_location: str,
    robots: int,
    *,
    mission: str = "team",
    step_seconds: float = 0.02,
    faults: Faults | None = None,
    seed: int = 0,
    timeout: float = 120.0,
    **config: object,
) -> Team:
    """Run a mission with ``robots`` robots and a base station until it ends or ``timeout`` passes."""
    net = InMemoryNetwork(faults=faults, seed=seed)
    positions: dict[str, str] = {}
    lock = threading.Lock()
    history = PositionHistory(threading.RLock())
    rounds = SwapRounds(history, world, history.lock)
    ids = ["base"] + [f"r{i}" for i in range(1, robots + 1)]
    hosts: dict[str, RobotHost] = {}
    logs: dict[str, io.StringIO] = {}
    for rid in ids:
        body = SimulatedBody(world, rid, base_location, step_seconds=step_seconds, positions=positions, lock=lock,
                             history=history)
        cfg = RobotConfig(robot=rid, base_robot="base", mission=mission, step_seconds=step_seconds, **config)  # type: ignore[arg-type]
        logs[rid] = io.StringIO()
        rt = RobotRuntime(cfg, net.attach(rid, mission, lambda n, r, m: _FieldTransport(n, r, m, rounds)), body,
                          log_file=logs[rid])
        if rid == "base":
            rt.planning.initial_knowledge(ids)
        hosts[rid] = RobotHost(rt)
    net.start()
    team = Team(hosts, positions, net, logs)

    def run(rid: str) -> None:
        try:
            if not hosts[rid].run(timeout):
                raise ExecutiveError(f"robot {rid!r} did not finish within {timeout} s")
        except BaseException as exc:  # collected for the caller
            team.errors[rid] = exc
            for h in hosts.values():
                h.stop.set()

    threads = [threading.Thread(target=run, args=(rid,), name=f"robot-{rid}", daemon=True) for rid in ids]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout + 5)
    net.close()
    return team
