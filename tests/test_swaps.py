"""In-field swaps: explorers that hear each other share the open locations, carry each other's data, and the
world's rounds give every robot process what the simulator's lockstep field gives it."""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any

from executive.robot.exploration import Explorer
from executive.robot.policy import COURIER_GROUP, courier_after
from executive.robot.swaps import Swap, news
from hand_made import TREE
from hand_made import entrance as _entrance
from hand_made import world as _world
from planner.cycle_plan import Assignment
from sim.cave import generate_cave
from sim.field import explore_together
from sim.positions import PositionHistory
from sim.rounds import SwapRounds
from sim.sensing import WorldSensing
from sim.world import World


def _walks(world: World, robots: int, steps: int = 30) -> dict[str, Any]:
    team = [Assignment(robot=f"r{i + 1}", frontier="1", index=i, start=0, steps=steps) for i in range(robots)]
    walks = explore_together(WorldSensing(world), world.network, team, _entrance(world), ["1"],
                             {a.robot: robots for a in team})
    return {w.robot: w for w in walks}


def _sensed_by(walks: dict[str, Any]) -> Counter[str]:
    """How many robots stood at and sensed each location (not what they heard)."""
    count: Counter[str] = Counter()
    for w in walks.values():
        count.update(set(w.path[: w.end + 1]))
    return count


def test_robots_that_hear_each_other_head_for_different_branches() -> None:
    walks = _walks(_world(TREE), 3)
    firsts = {w.path[3] for w in walks.values()}  # 1 -> 2 -> x1 -> x2 (each branch's fork)
    assert firsts == {"a2", "b2", "c2"}
    for w in walks.values():
        assert w.path[0] == w.path[w.end] == "1", "each walk ends back at its frontier"


def test_what_a_robot_heard_comes_home_with_it() -> None:
    walks = _walks(_world(TREE), 3)
    everything = {v for e in TREE for v in e}
    for w in walks.values():
        assert {x for x in w.fragment.explored} | {"0"} >= everything - {"0"}, w.robot
        assert not w.fragment.frontiers
    assert any(_sensed_by(walks)[x] == 1 for x in ("a3", "b3", "c3")), "each leaf needs one robot only"


def test_robots_in_earshot_share_out_and_a_claim_out_of_earshot_keeps_a_robot_out() -> None:
    world = _world(TREE)
    me = Explorer("r2", "1", 0, 30, _entrance(world), ["1"], swaps=True)
    sensing = WorldSensing(world)
    me.see(sensing.sense("1"))
    assert me.step() == "2"
    me.see(sensing.sense("2"))
    me.hear([Swap("r1", "2", me.swap().known, {"r1": (1, "c1", 9)})])
    # r1 is in earshot: its claim gives way to the share-out both compute, the closest pairs in robot order
    assert me.step() == "b1"
    # out of earshot: r9 claimed b1 and c1 (two robots), due at step 9; r2 keeps out of both
    you = Explorer("r2", "1", 0, 30, _entrance(world), ["1"], swaps=True)
    you.see(sensing.sense("1"))
    you.step()
    you.see(sensing.sense("2"))
    you.hear([Swap("r8", "1", you.swap().known, {"r8": (1, "b1", 9), "r9": (1, "c1", 9)})])
    you.hear([])  # r8 is out of earshot now; its claims stand
    assert you.step() == "a1"


def test_a_robot_alone_takes_the_branch_its_index_picks_so_one_that_comes_after_it_takes_another() -> None:
    world = _world(TREE)
    sensing = WorldSensing(world)

    def alone(index: int, moves: int) -> list[str]:
        """The first ``moves`` locations of a walk that never hears anybody."""
        me = Explorer("r1", "1", index, 30, _entrance(world), ["1"], swaps=True)
        for _ in range(moves):
            me.see(sensing.sense(me.position))
            me.hear([])
            me.step()
        return me.path

    # at 2 the nearest open locations are a1, b1, c1; at x2 they are x3, x4: index i takes the (i mod c)-th, so
    # a second explorer of frontier 1 that comes this way out of earshot of the first starts in another branch
    assert [alone(i, 4)[2:] for i in range(4)] == [["a1", "a2", "a3"], ["b1", "b2", "b4"],
                                                    ["c1", "c2", "c3"], ["a1", "a2", "a4"]]


def test_a_walk_that_hears_the_news_of_each_round_walks_as_one_that_heard_the_round() -> None:
    world = generate_cave(60, seed=2)
    known = _entrance(world)
    sensing = WorldSensing(world)
    team = {r: Explorer(r, "1", i, 200, known, ["1"], swaps=True) for i, r in enumerate(("r1", "r2", "r3"))}
    twin = Explorer("r1", "1", 0, 200, known, ["1"], swaps=True)  # r1 again, fed each round's news only
    heard_any = False
    while not any(w.done or w.settled for w in team.values()):
        for w in (*team.values(), twin):
            if w.needs_sighting:
                w.see(sensing.sense(w.position))
        told = {r: w.swap() for r, w in team.items()}
        assert twin.swap() == told["r1"]
        for r, w in team.items():  # everyone hears everyone, wherever they are
            w.hear(told[q] for q in team if q != r)
        compact = news([told["r2"], told["r3"]], twin.swap().known)
        heard_any |= bool(compact[0].known.locations)
        twin.hear(compact)
        assert twin.swap() == team["r1"].swap()
        for w in team.values():
            w.step()
        twin.step()
        assert twin.path == team["r1"].path
    assert heard_any and len(twin.path) > 10


def test_a_swap_reads_back_from_json() -> None:
    world = _world(TREE)
    me = Explorer("r1", "1", 0, 30, _entrance(world), ["1"], swaps=True)
    me.see(WorldSensing(world).sense("1"))
    me.step()
    sw = me.swap()
    back = Swap.from_json(sw.to_json())
    assert back == sw


def test_without_swaps_the_field_is_plain_algorithm_1() -> None:
    world = _world(TREE)
    team = [Assignment(robot=f"r{i + 1}", frontier="1", index=i, start=0, steps=14) for i in range(3)]
    plain = explore_together(WorldSensing(world), world.network, team, _entrance(world), ["1"], {}, swaps=False)
    assert [w.path for w in plain] != [w.path for w in _walks(world, 3, 14).values()]


def _covered(walks: list[Any], ids: list[str]) -> int:
    """The step by which the walks that have ended carry every location but the base home: when the data is in."""
    return max(min(w.end for w in walks if x in w.fragment.explored) for x in ids if x != "0")


def test_swaps_bring_a_generated_cave_home_sooner_than_walking_alone() -> None:
    together, alone = [], []
    for seed in range(1, 11):
        world = generate_cave(60, seed=seed)
        net = world.network
        known = _entrance(world)
        team = [Assignment(robot=f"r{i + 1}", frontier="1", index=i, start=0, steps=200) for i in range(4)]
        args = (WorldSensing(world), net, team, known, ["1"], {a.robot: 4 for a in team})
        walks = explore_together(*args, courier_after=courier_after("cavex", 10))  # as the default policy runs them
        carried = set().union(*(w.fragment.explored for w in walks))
        assert carried | {"0"} == set(net.ids), f"cave60 seed {seed}: the team carries home the whole cave"
        together.append(_covered(walks, net.ids))
        alone.append(_covered(explore_together(*args, swaps=False), net.ids))
    assert sum(together) < sum(alone), (together, alone)
    assert sum(t < a for t, a in zip(together, alone, strict=True)) >= 7, (together, alone)


# ------------------------------------------------------------------ the world's rounds
def _rounds(positions: dict[str, list[tuple[int, str]]], edges: list[tuple[str, str]],
            timeout: float = 30.0) -> SwapRounds:
    lock = threading.RLock()
    history = PositionHistory(lock)
    for robot, track in positions.items():
        for step, loc in track:
            history.record(robot, step, loc)
    return SwapRounds(history, _world(edges).network, lock, timeout=timeout)


LINE = [("0", "1"), ("1", "2"), ("2", "3"), ("3", "4"), ("4", "5")]


def test_a_round_waits_for_every_peer_then_gives_the_swaps_in_reach() -> None:
    rounds = _rounds({"r1": [(0, "1")], "r2": [(0, "2")], "r3": [(0, "5")]}, LINE)
    got: dict[str, list[dict[str, Any]]] = {}
    peers = {"r1": 0, "r2": 0, "r3": 0}
    rounds.post("r1", 0, peers, {"robot": "r1"}, lambda h: got.setdefault("r1", h))
    rounds.post("r2", 0, peers, {"robot": "r2"}, lambda h: got.setdefault("r2", h))
    assert got == {}, "r3 has not posted for step 0"
    rounds.post("r3", 0, peers, {"robot": "r3"}, lambda h: got.setdefault("r3", h))
    assert got == {"r1": [{"robot": "r2"}], "r2": [{"robot": "r1"}], "r3": []}


def test_relayed_swaps_reach_along_a_chain_of_explorers() -> None:
    rounds = _rounds({"r1": [(0, "1")], "r2": [(0, "2")], "r3": [(0, "3")]}, LINE)
    got: dict[str, list[dict[str, Any]]] = {}
    peers = {"r1": 0, "r2": 0, "r3": 0}
    for r in ("r1", "r2", "r3"):
        rounds.post(r, 0, peers, {"robot": r}, lambda h, r=r: got.setdefault(r, h))
    assert got["r1"] == [{"robot": "r2"}, {"robot": "r3"}]


def test_a_round_does_not_wait_for_a_peer_inside_a_move_a_later_walk_or_one_that_left() -> None:
    rounds = _rounds({"r1": [(0, "1"), (3, "1")], "r2": [(0, "2"), (1, "in-passage"), (4, "3")],
                      "r3": [(0, "4")], "r4": [(0, "5")]}, LINE)
    got: list[list[dict[str, Any]]] = []
    rounds.leave("r4", 2)
    rounds.post("r1", 3, {"r2": 0, "r3": 7, "r4": 0}, {"robot": "r1"}, got.append)
    assert got == [[]], "r2 is inside a move across step 3, r3 begins at 7, r4 left at 2"


def test_a_silent_peer_is_given_up_after_the_timeout_and_taken_back_when_it_posts() -> None:
    rounds = _rounds({"r1": [(0, "1")], "r2": [(0, "2")]}, LINE, timeout=0.0)
    got: list[list[dict[str, Any]]] = []
    rounds.post("r1", 0, {"r2": 0}, {"robot": "r1"}, got.append)
    rounds.check()
    assert got == [[]] and rounds.left["r2"] == 0
    rounds.post("r2", 1, {"r1": 0}, {"robot": "r2"}, got.append)
    assert "r2" not in rounds.left


def test_a_round_goes_on_without_a_peer_whose_process_is_down_or_cut_off_by_an_outage() -> None:
    rounds = _rounds({"r1": [(0, "1")], "r2": [(0, "2")], "r3": [(0, "2")]}, LINE)
    rounds.out = lambda sender, receiver, step: sender == "r3"  # r3 is silent: nobody hears it
    got: dict[str, list[dict[str, Any]]] = {}
    peers = {"r1": 0, "r2": 0, "r3": 0}
    rounds.post("r1", 0, peers, {"robot": "r1"}, lambda h: got.setdefault("r1", h))
    rounds.post("r3", 0, peers, {"robot": "r3"}, lambda h: got.setdefault("r3", h))
    assert got == {}, "r2 is up and has not posted"
    rounds.down("r2")
    assert got == {"r1": [], "r3": [{"robot": "r1"}]}


def test_a_leave_of_an_earlier_walk_does_not_release_a_later_round() -> None:
    rounds = _rounds({"r1": [(0, "1"), (20, "1")], "r2": [(0, "2"), (20, "2")]}, LINE)
    rounds.leave("r2", 9)  # r2's walk of cycle 1 ended at step 9
    got: list[list[dict[str, Any]]] = []
    rounds.post("r1", 20, {"r2": 20}, {"robot": "r1"}, got.append)  # both walk again from step 20
    assert got == [], "r1 waits for r2's swap of step 20"
    rounds.post("r2", 20, {"r1": 20}, {"robot": "r2"}, got.append)
    assert sorted(map(len, got)) == [1, 1]


def test_a_robot_left_with_nothing_open_follows_its_teammates_until_it_turns_courier() -> None:
    world = _world(TREE)
    team = [Assignment(robot=f"r{i + 1}", frontier="1", index=i, start=0, steps=30) for i in range(4)]

    def walks(courier_after: int | None) -> dict[str, Any]:
        out = explore_together(WorldSensing(world), world.network, team, _entrance(world), ["1"],
                               {a.robot: 4 for a in team}, courier_after=courier_after)
        return {w.robot: w for w in out}

    # at 2 (step 1) the four hear each other and share out the three branches; r4 is left with none
    for after in (None, 2):
        w = walks(after)
        assert [w[r].path[2] for r in ("r1", "r2", "r3")] == ["a1", "b1", "c1"]
        assert w["r4"].path[2] == "a1", f"courier_after={after}: it follows the nearest claim, where new ones open"
    turned = walks(1)
    assert turned["r4"].path[2] == "1", "past courier_after it heads back to its frontier, and home, with what it knows"
    assert all(x.path[x.end] == "1" for x in turned.values()), "every walk still ends at its frontier"


def _behind_r1_at_2(robot: str, group: int) -> Explorer:
    """``robot`` of a group of ``group`` (courier_after 1) follows r1 from 1 to 2, the one open location r1 took."""
    world = _world(TREE)
    sensing = WorldSensing(world)
    me = Explorer(robot, "1", 0, 30, _entrance(world), ["1"], group=group, swaps=True, courier_after=1)
    me.see(sensing.sense("1"))
    me.hear([Swap("r1", "1", me.swap().known, {})])
    assert me.step() == "2", "left with nothing, it follows r1 to its claim"
    me.see(sensing.sense("2"))
    return me


def test_past_its_deadline_a_follower_of_a_larger_group_leaves_what_it_finds_behind_a_teammate() -> None:
    def decision_at_2(group: int, heard_at_2: bool) -> str:
        me = _behind_r1_at_2("r2", group)
        me.hear([Swap("r1", "2", me.swap().known, {})] if heard_at_2 else [])
        return me.step()

    # a group of COURIER_GROUP keeps the deadline of 1 (a smaller one's follow longer: the next test)
    assert decision_at_2(COURIER_GROUP, heard_at_2=False) == "1", "a branch it finds behind r1 is likely r1's work: it goes home"
    assert decision_at_2(2, heard_at_2=False) == "a1", "in a pair, r1 has the rest of the cave to do: it helps"
    heard = decision_at_2(COURIER_GROUP, heard_at_2=True)
    assert heard in {"a1", "b1", "c1"}, "hearing r1, it knows what r1 did: it takes a share"


def test_a_follower_of_a_smaller_group_helps_for_longer() -> None:
    def left_without_a_branch(group: int) -> str:
        """At 2 (step 1) r9 hears r1, r2 and r3 take the three branches."""
        me = _behind_r1_at_2("r9", group)
        me.hear([Swap(r, "2", me.swap().known, {}) for r in ("r1", "r2", "r3")])
        return me.step()

    assert left_without_a_branch(COURIER_GROUP) == "1", "a group of COURIER_GROUP: past the deadline of 1, it goes home"
    assert left_without_a_branch(2) == "a1", "a pair's deadline is 1 * COURIER_GROUP // 2 = 2: it follows r1 into a"


def test_a_claim_the_share_out_gave_a_teammate_keeps_the_others_out_after_it_left_earshot() -> None:
    world = _world(TREE)
    team = [Assignment(robot=f"r{i + 1}", frontier="1", index=i, start=0, steps=30) for i in range(4)]
    out = {w.robot: w for w in explore_together(WorldSensing(world), world.network, team, _entrance(world), ["1"],
                                                {a.robot: 4 for a in team})}
    # at 2 the four share out a1, b1, c1 and r4 follows r1 into a1; r2 and r3 are out of earshot from then on,
    # never heard claiming b1 and c1, yet r1 and r4 know the split gave those to them
    assert [out[r].path[2] for r in ("r1", "r2", "r3", "r4")] == ["a1", "b1", "c1", "a1"]
    assert out["r4"].path[3] == "a2", "it goes on with r1 into branch a, not back to a branch another was given"
    for branch, owners in (("a", {"r1", "r4"}), ("b", {"r2"}), ("c", {"r3"})):
        inside = {r for r, w in out.items() for x in w.path[: w.end + 1] if x[0] == branch and x != f"{branch}1"}
        assert inside == owners, f"branch {branch} beyond its first location: explored by {sorted(inside)}"
