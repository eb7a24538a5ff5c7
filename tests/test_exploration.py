"""Algorithm 1: robots split at forks by index, come back in time, and record what they saw."""

from __future__ import annotations

from itertools import pairwise

import pytest

from cavex.errors import ExecutiveError, InvalidInput
from executive.robot.exploration import Explorer, explore, location_order
from hand_made import TREE
from hand_made import entrance as _entrance
from hand_made import world as _world
from sim.cave import generate_cave
from sim.sensing import WorldSensing
from sim.world import World


def _run(world: World, index: int, steps: int, robot: str = "r1"):
    return explore(WorldSensing(world), robot, "1", index, steps, known=_entrance(world), frontiers=["1"])


@pytest.mark.parametrize("index", range(8))
def test_robots_split_at_forks_by_index(index: int) -> None:
    world = _world(TREE)
    walk = _run(world, index, 8)
    branch = "abc"[index % 3]
    leaf = f"{branch}{3 + (index // 3) % 2}"
    assert walk.path[:6] == ["1", "2", f"{branch}1", f"{branch}2", leaf, f"{branch}2"]
    first, second = walk.forks
    assert (first.location, first.choices, first.index, first.taken) == ("2", ("a1", "b1", "c1"), index, f"{branch}1")
    assert (second.location, second.choices, second.index) == (f"{branch}2", (f"{branch}3", f"{branch}4"), index // 3)


def test_robots_with_different_indices_cover_different_leaves() -> None:
    world = _world(TREE)
    leaves = {_run(world, i, 8).path[4] for i in range(6)}
    assert leaves == {f"{x}{k}" for x in "abc" for k in (3, 4)}


@pytest.mark.parametrize("steps", range(0, 15))
def test_back_at_the_frontier_when_the_budget_ends(steps: int) -> None:
    world = _world(TREE)
    mob = world.network.mobility
    for index in range(4):
        walk = _run(world, index, steps)
        assert len(walk.path) == steps + 1
        assert walk.path[0] == walk.path[-1] == "1"
        for a, b in pairwise(walk.path):
            assert a == b or mob.has_edge(a, b), (a, b)


def test_the_budget_turns_the_robot_back_before_it_is_too_far() -> None:
    # at 2 with 2 steps left, a1 (two moves from 1) is out of reach: back to 1, then wait
    walk = _run(_world(TREE), 0, 3)
    assert walk.path == ["1", "2", "1", "1"]
    assert walk.moves == 2


def test_dead_end_backtracks_and_takes_the_next_choice() -> None:
    # at 2: a1 is a dead end, b1 leads on
    world = _world([("0", "1"), ("1", "2"), ("2", "a1"), ("2", "b1"), ("b1", "b2"), ("b2", "b3")])
    walk = _run(world, 0, 10)
    assert walk.path[:7] == ["1", "2", "a1", "2", "b1", "b2", "b3"]
    assert walk.path[-1] == "1"
    # the second visit to 2 had only one choice left: no fork decision recorded for it
    assert [(f.location, f.choices) for f in walk.forks] == [("2", ("a1", "b1"))]


def test_the_index_is_spent_only_at_real_forks() -> None:
    # a single tunnel then a fork: index 1 still picks the second branch there
    world = _world([("0", "1"), ("1", "2"), ("2", "3"), ("3", "x"), ("3", "y")])
    assert _run(world, 1, 8).path[:5] == ["1", "2", "3", "y", "3"]


def test_loop_transit_gets_home_in_time() -> None:
    # a ring 1-2-3-4-5-6-1: going round is a loop, the way back must be the short one
    ring = [("0", "1"), ("1", "2"), ("2", "3"), ("3", "4"), ("4", "5"), ("5", "6"), ("6", "1")]
    world = _world(ring)
    mob = world.network.mobility
    for steps in range(0, 12):
        for index in range(3):
            walk = _run(world, index, steps)
            assert walk.path[-1] == "1" and len(walk.path) == steps + 1
            assert all(a == b or mob.has_edge(a, b) for a, b in pairwise(walk.path))
    # 6 steps: 5 - 6 is unknown until someone stands at 5 or 6, so 5 is out of reach from 4
    assert _run(world, 0, 6).path == ["1", "2", "3", "4", "3", "2", "1"]
    # 8 steps: at 5 the robot sees the ring close, goes on to 6, and takes the short way home
    assert _run(world, 0, 8).path == ["1", "2", "3", "4", "5", "6", "1", "1", "1"]


def test_one_way_tunnels_are_not_taken_without_a_way_back() -> None:
    world = _world([("0", "1"), ("1", "2"), ("2", "3")], oneway={("2", "3")})
    walk = _run(world, 0, 6)
    assert "3" not in walk.path and walk.path[-1] == "1"
    assert "3" in walk.fragment.frontiers  # seen, not explored


def test_fragment_records_what_the_robot_saw() -> None:
    world = _world(TREE, comm=[*TREE, ("1", "a1")])
    walk = _run(world, 4, 8, robot="r7")
    frag = walk.fragment
    assert frag.robot == "r7"
    visited = set(walk.path)
    assert set(frag.explored) == visited
    net = world.network
    seen = visited | {w for v in visited for w in set(net.mobility.successors(v)) | set(net.mobility.predecessors(v))}
    assert {loc.id for loc in frag.locations} == seen
    xy = {loc.id: loc.xy for loc in net.locations}
    assert all(loc.xy == xy[loc.id] for loc in frag.locations)
    assert {tuple(sorted((e.u, e.v))) for e in frag.mobility_edges} == {
        tuple(sorted(e)) for e in TREE if set(e) & visited
    }
    assert ("1", "a1") in {(e.u, e.v) for e in frag.communication_edges}
    # frontiers: seen, not explored by the robot, not explored on the carried map (0 is)
    assert set(frag.frontiers) == seen - visited - {"0"}


def test_walks_are_deterministic() -> None:
    world = generate_cave(40, seed=3)
    sensing = WorldSensing(world)
    a = explore(sensing, "r1", world.base, 2, 14)
    b = explore(sensing, "r1", world.base, 2, 14)
    assert a.path == b.path and a.fragment == b.fragment
    assert a.path[-1] == world.base


def test_generated_caves_every_index_and_budget_returns() -> None:
    world = generate_cave(60, seed=5)
    sensing = WorldSensing(world)
    mob = world.network.mobility
    for index in range(5):
        for steps in (1, 4, 9, 16):
            walk = explore(sensing, "r1", world.base, index, steps)
            assert walk.path[-1] == world.base
            assert all(a == b or mob.has_edge(a, b) for a, b in pairwise(walk.path))


def test_bad_arguments_name_the_field() -> None:
    world = _world(TREE)
    with pytest.raises(InvalidInput) as err:
        explore(WorldSensing(world), "r1", "zz", -1, -2, known=_entrance(world), frontiers=["1"])
    assert {e.path for e in err.value.errors} == {"index", "steps", "frontier"}
    with pytest.raises(InvalidInput, match="unknown location 'nowhere'"):
        WorldSensing(world).sense("nowhere")


def test_world_sensing_sees_neighbours_and_incident_edges() -> None:
    world = _world(TREE)
    seen = WorldSensing(world).sense("2")
    assert seen.location.id == "2"
    assert [n.id for n in seen.neighbours] == ["1", "a1", "b1", "c1"]
    assert {(e.u, e.v) for e in seen.mobility_edges} == {("1", "2"), ("2", "a1"), ("2", "b1"), ("2", "c1")}


def test_location_order_compares_numbers_by_value() -> None:
    assert sorted(["10", "9", "a2", "a10", "b"], key=location_order) == ["9", "10", "a2", "a10", "b"]


def test_explorer_step_by_step_matches_explore() -> None:
    world = _world(TREE)
    sensing = WorldSensing(world)
    walker = Explorer("r1", "1", 5, 8, known=_entrance(world), frontiers=["1"])
    sensed = []
    while True:
        if walker.needs_sighting:
            sensed.append(walker.position)
            walker.see(sensing.sense(walker.position))
        if walker.done:
            break
        walker.step()
    assert walker.result().path == _run(world, 5, 8).path
    # it senses once per new location, never where it has already looked
    assert sensed == list(dict.fromkeys(walker.path))


def test_explorer_refuses_to_move_blind_or_beyond_its_budget() -> None:
    world = _world(TREE)
    sensing = WorldSensing(world)
    walker = Explorer("r1", "1", 0, 1, known=_entrance(world), frontiers=["1"])
    with pytest.raises(ExecutiveError, match="must sense"):
        walker.step()
    with pytest.raises(ExecutiveError, match="sighting of '2'"):
        walker.see(sensing.sense("2"))
    walker.see(sensing.sense("1"))
    assert walker.step() == "1"  # one step cannot go anywhere and come back
    with pytest.raises(ExecutiveError, match="budget"):
        walker.step()


def _sensed(walk) -> set[str]:
    return set(walk.fragment.explored)


@pytest.mark.parametrize("group", [2, 3, 4, 6])
def test_a_group_splits_every_fork_for_good_and_covers_the_tree_once(group: int) -> None:
    """Siblings sent to one frontier never explore one branch twice, and together they explore all of it."""
    world = _world(TREE)
    walks = [explore(WorldSensing(world), f"r{i}", "1", i, 40, known=_entrance(world), frontiers=["1"], group=group)
             for i in range(group)]
    leaves = {f"{x}{k}" for x in "abc" for k in (3, 4)}
    beyond = [_sensed(w) & (leaves | {f"{x}{k}" for x in "abc" for k in (1, 2)}) for w in walks]
    assert set().union(*beyond) == {v for v in world.network.ids if v not in ("0", "1", "2")}
    sensed_leaves = [b & leaves for b in beyond]
    assert sum(len(s) for s in sensed_leaves) == len(leaves), "no leaf is explored by two siblings"
    alone = explore(WorldSensing(world), "r0", "1", 0, 40, known=_entrance(world), frontiers=["1"])
    assert max(w.end for w in walks) < alone.end, "the group is done sooner than one robot alone"
    assert all(w.path[w.end] == "1" and set(w.path[w.end:]) == {"1"} for w in walks)


def test_without_a_group_a_robot_done_with_its_branch_explores_the_others_too() -> None:
    world = _world(TREE)
    walk = _run(world, 1, 40)
    assert {"a3", "b3", "c3"} <= _sensed(walk)


def test_the_end_of_a_walk_is_its_first_wait_and_settled_says_so() -> None:
    world = _world(TREE)
    walk = _run(world, 0, 40)
    assert walk.path[walk.end] == "1" and walk.path[walk.end - 1] != "1" and set(walk.path[walk.end:]) == {"1"}
    walker = Explorer("r1", "1", 0, 40, known=_entrance(world), frontiers=["1"])
    sensing = WorldSensing(world)
    while not walker.settled:
        if walker.needs_sighting:
            walker.see(sensing.sense(walker.position))
        walker.step()
    assert walker.t == walk.end + 1 and walker.path == walk.path[: walk.end + 2]
    dead_end = _world([("0", "1")])
    assert _run(dead_end, 0, 5).end == 0


def test_an_index_outside_its_group_is_refused() -> None:
    world = _world(TREE)
    with pytest.raises(InvalidInput) as err:
        explore(WorldSensing(world), "r1", "1", 3, 8, known=_entrance(world), frontiers=["1"], group=3)
    assert [e.path for e in err.value.errors] == ["index"]
    with pytest.raises(InvalidInput) as err:
        explore(WorldSensing(world), "r1", "1", 0, 8, known=_entrance(world), frontiers=["1"], group=-1)
    assert "group" in {e.path for e in err.value.errors}


def test_a_long_passage_is_no_wait_the_walk_ends_back_at_its_frontier() -> None:
    """Inside a passage of 3 steps the path repeats where the robot left; only the wait at the frontier ends the walk."""
    world = _world([("0", "1"), ("1", "2"), ("2", "3")])
    edges = [e.model_copy(update={"steps": 3}) if (e.u, e.v) == ("1", "2") else e for e in world.network.mobility_edges]
    world = world.model_copy(update={"network": world.network.model_copy(update={"mobility_edges": edges})})
    walk = _run(world, 0, 20)
    assert walk.path[:4] == ["1", "1", "1", "2"], "three steps into the passage"
    assert walk.end == 8 and walk.path[7] == "2" and set(walk.path[8:]) == {"1"}  # 3 + 1 + 1 + 3 steps
