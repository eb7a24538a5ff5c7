"""A robot's exploration walk and its Exploration Timer, on the real diagram with a real host.

Under the paper's cycle the timer lasts the budget's nominal time, and a robot
restarted after its walk ended, but before its timer did, takes the walk up
again. A homeward walk (the default policy) is not held by the timer at all:
the robot goes on as soon as its walk is done.

Found by bench/chaos.py (seed 20): r1 was killed 1.7 s into cycle 2, after
its walk beyond the frontier had ended and while its workflow waited for the
Exploration Timer. Restarted, it took the walk up only if an exploration task
was pending; none was (the timer was), so the walk was left behind, and
"Transit to Return Node" then waited for it for ever. Here r1 runs the real
diagram on an in-memory radio with a checkpoint; it is stopped at that moment,
and a new runtime and host (the restarted process) resume from the checkpoint.
"""

from __future__ import annotations

import time
from pathlib import Path

from executive.comm.messages import MessageFactory
from executive.comm.transport import InMemoryNetwork
from executive.robot.checkpoint import CheckpointFile
from executive.robot.host import RobotHost
from executive.robot.policy import Policy
from executive.robot.runtime import RobotConfig, RobotRuntime
from sim.body import SimulatedBody
from sim.cave import generate_cave

TEAM = ("base", "r1")
WORLD = generate_cave(12, seed=3)


def _steps(host: RobotHost, until, seconds: float = 20.0) -> None:
    deadline = time.monotonic() + seconds
    while not until():
        assert time.monotonic() < deadline, f"stuck: {[t.info for t in host.engine.pending()]}"
        host.step()
        time.sleep(0.002)


def _explorer(tmp_path: Path, net: InMemoryNetwork, policy: Policy) -> tuple[RobotHost, RobotConfig, dict[str, str]]:
    """r1 on :data:`WORLD` with a checkpoint, holding the real planner's first plan under ``policy``, in which it explores."""
    base = RobotRuntime(RobotConfig(robot="base", mission="m1", team=TEAM, policy=policy), net.attach("base", "m1"),
                        SimulatedBody(WORLD.network, "base", WORLD.base))
    base.planning.initial_knowledge(list(TEAM))
    base.new_cycle(1, 0)
    payload = base.planning.plan()
    positions: dict[str, str] = {}
    cfg = RobotConfig(robot="r1", mission="m1", team=TEAM, step_seconds=0.05, policy=policy)  # a timer of budget x 50 ms
    rt = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(WORLD.network, "r1", WORLD.base, positions=positions))
    host = RobotHost(rt, checkpoint=CheckpointFile(tmp_path, "r1", "m1"))
    host.start()
    _steps(host, lambda: any(t.info.get("kind") == "plan" for t in host.engine.pending()))
    rt.on_message(MessageFactory("m1", "base").plan("r1", payload, step=0))
    assert rt.schedule is not None and rt.schedule.cycle.explorer("r1") is not None
    return host, cfg, positions


def test_a_homeward_walk_that_is_done_is_not_held_for_its_timer(tmp_path: Path) -> None:
    net = InMemoryNetwork()
    try:
        host, _cfg, _ = _explorer(tmp_path, net, "cavex")
        rt = host.runtime
        assert rt.schedule is not None and rt.schedule.homeward
        walk = rt.schedule.cycle.explorer("r1")
        assert walk is not None
        began = time.monotonic()
        _steps(host, lambda: len(rt.collected) == 1)  # the walk's data stored: Transit to Return Node is done
        took = time.monotonic() - began
        assert rt.collected[0].locations, "what the walk found is stored under its label"
        timer = walk.steps * rt.config.step_seconds
        assert took < timer / 3, f"the walk's data was stored {took:.2f} s in; the budget's timer would last {timer:.2f} s"
    finally:
        net.close()


def test_a_robot_restarted_between_the_end_of_its_walk_and_its_timer_returns_to_its_frontier(tmp_path: Path) -> None:
    net = InMemoryNetwork()
    try:
        host, cfg, positions = _explorer(tmp_path, net, "paper")  # the paper's cycle: the timer lasts the budget
        rt = host.runtime
        body = rt.body

        def walked() -> bool:  # the walk is over, the workflow waits for the Exploration Timer
            kinds = {t.info.get("kind") for t in host.engine.pending()}
            return rt.driver.explorer is not None and rt.driver.explorer.done and not kinds & {"explore", "return"}

        _steps(host, walked)
        frontier, collected = rt.driver.explorer.frontier, len(rt.collected)
        assert collected == 0 and body.position() == frontier
        # killed here; the restarted process builds its runtime afresh and resumes from the checkpoint
        rt.transport.close()
        again = RobotRuntime(cfg, net.attach("r1", "m1"), SimulatedBody(WORLD.network, "r1", frontier, positions=positions))
        host2 = RobotHost(again, checkpoint=CheckpointFile(tmp_path, "r1", "m1"))
        _steps(host2, lambda: len(again.collected) == 1)
        assert again.collected[0].locations, "what the walk found is stored under its label"
        assert again.body.position() == frontier, "the replayed walk drove nothing"
        assert again.k > again.schedule.cycle.explorer("r1").start, "and the plan goes on"
    finally:
        net.close()
