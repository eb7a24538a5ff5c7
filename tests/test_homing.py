"""The final homing plan: parallel, relayed as well as carried, and valid."""

from __future__ import annotations

from itertools import pairwise

from planner.check import check_plan, holdings
from planner.homing import homecoming, homing_bound
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from planner.problem import MASTER


def _tree(arms: int, length: int) -> Network:
    """A star of ``arms`` tunnels of ``length`` locations each from the base ``0``; radio between neighbours."""
    locs = [Location(id="0")]
    edges = []
    for a in range(arms):
        prev = "0"
        for i in range(1, length + 1):
            v = f"{a}_{i}"
            locs.append(Location(id=v))
            edges.append((prev, v))
            prev = v
    return Network(
        locations=locs,
        mobility_edges=[MobilityEdge(u=u, v=v) for u, v in edges],
        communication_edges=[CommunicationEdge(u=u, v=v) for u, v in edges],
    )


def _moves(path: list[str]) -> int:
    return sum(1 for a, b in pairwise(path) if a != b)


def _fork(main: int, arm: int) -> Network:
    """A tunnel ``0 .. main`` that forks at its end into two arms ``a1 .. a<arm>`` and ``b1 .. b<arm>``."""
    edges = [(str(i), str(i + 1)) for i in range(main)]
    for side in "ab":
        prev = str(main)
        for i in range(1, arm + 1):
            edges.append((prev, f"{side}{i}"))
            prev = f"{side}{i}"
    ids = sorted({v for e in edges for v in e})
    return Network(
        locations=[Location(id=v) for v in ids],
        mobility_edges=[MobilityEdge(u=u, v=v) for u, v in edges],
        communication_edges=[CommunicationEdge(u=u, v=v) for u, v in edges],
    )


def test_robots_woken_on_the_way_wake_the_others_in_parallel() -> None:
    # one holder at the base; the robot it meets first goes down one arm while the holder takes the other
    net = _fork(6, 6)
    positions = {"base": "0", "h": "0", "r1": "5", "a3": "a3", "a6": "a6", "b3": "b3", "b6": "b6"}
    h = homecoming(net, positions, {"base"}, {"base"}, "0")
    assert check_plan(h.problem, h.plan).valid and h.stranded == []
    assert h.plan.horizon <= homing_bound(net, positions, "0") == 29
    assert all(p[-1] == "0" for p in h.plan.trajectories.values())
    # nobody drives the team home one by one: no robot goes down both arms
    assert not any({"a3", "b3"} <= set(p) for p in h.plan.trajectories.values())


def test_a_relay_chain_hands_the_plan_on_within_one_step() -> None:
    # robots stand at 1, 2, 3 of one tunnel: m crosses the whole chain at step 0, and all start home at once
    net = _tree(1, 3)
    h = homecoming(net, {"base": "0", "r1": "0_1", "r2": "0_2", "r3": "0_3"}, {"base"}, {"base"}, "0")
    H = holdings(h.problem, h.plan)
    assert all(MASTER in H[0][r] for r in ("r1", "r2", "r3"))
    assert h.plan.horizon == 3 and check_plan(h.problem, h.plan).valid


def test_the_only_holder_wakes_a_robot_and_both_go_on_waking() -> None:
    # one holder near the base, four robots deep in two arms: the first woken helps, the homing is not a tour
    net = _tree(2, 12)
    positions = {"base": "0", "h": "0_1", "a1": "0_6", "a2": "0_12", "b1": "1_6", "b2": "1_12"}
    h = homecoming(net, positions, {"base"}, {"base"}, "0")
    assert check_plan(h.problem, h.plan).valid and h.stranded == []
    senders = {c.sender for c in h.plan.communications if c.info == MASTER}
    assert len(senders - {"base"}) >= 2, "m is handed on by the robots it reached, not only by the first holder"
    # one robot fetching the four in turn would need 2 * 12 + 2 * 12 moves at least; woken robots share the work
    assert max(_moves(p) for p in h.plan.trajectories.values()) < 48


def test_homing_bound_is_twice_the_farthest_robot_plus_five() -> None:
    net = _tree(2, 7)
    assert homing_bound(net, {"base": "0", "r1": "0_7", "r2": "1_3"}, "0") == 19
    assert homing_bound(net, {"base": "0"}, "0") == 5


def test_a_mission_reports_when_its_last_robot_is_home() -> None:
    from sim.cave import generate_cave
    from sim.mission import Mission

    mission = Mission(generate_cave(12, seed=3), 2, seed=3, exploration_steps=4, time_limit=10)
    result = mission.run()
    assert result.complete and result.robots_home
    home = [(a, b) for _c, name, a, b in mission.trace.phases if name == "home"]
    assert len(home) == 1
    began, ended = home[0]
    last = max(next(t for t in range(len(p)) if set(p[t:]) == {mission.world.base}) for p in mission.trace.positions.values())
    assert result.home_step == last and began <= last <= ended
    assert result.steps <= result.home_step
