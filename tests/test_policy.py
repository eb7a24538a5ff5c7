"""The planned policies: the exploration budget per cycle and the frontiers' price (executive.robot.policy)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cavex.errors import InvalidInput
from executive.comm.store import MapFragment
from executive.robot.base_station import BaseStation
from executive.robot.policy import (
    COURIER_GROUP,
    COURIER_STEPS,
    DEPTH_SHARE,
    DEPTH_STEPS,
    FRONTIER_MARGIN,
    FRONTIER_REWARD,
    courier_after,
    courier_after_in_group,
    exploration_budget,
    frontier_decay,
    frontier_reward,
)
from planner.cycle import plan_cycle
from planner.cycle_plan import MissionState, StateFrontier, StateRobot
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from sim.experiments.sweep import planned_policy
from sim.mission import Mission
from sim.world import World


def _line(n: int, cost: float = 1.0) -> Network:
    return Network(
        locations=[Location(id=str(i), xy=(50.0 * i, 0.0)) for i in range(n)],
        mobility_edges=[MobilityEdge(u=str(i), v=str(i + 1), cost=cost) for i in range(n - 1)],
        communication_edges=[CommunicationEdge(u=str(i), v=str(i + 1)) for i in range(n - 1)],
    )


def test_the_paper_keeps_its_budget_and_cavex_grows_it_with_the_frontiers_depth() -> None:
    net = _line(40)
    assert exploration_budget("paper", 10, net, "0", ["30"]) == 10
    assert exploration_budget("cavex", 10, net, "0", ["1"]) == int(DEPTH_SHARE * 1) + DEPTH_STEPS * 10
    assert exploration_budget("cavex", 10, net, "0", ["5", "36"]) == int(DEPTH_SHARE * 36) + DEPTH_STEPS * 10
    assert exploration_budget("cavex", 10, net, "0", ["36"]) > exploration_budget("cavex", 10, net, "0", ["12"])
    assert exploration_budget("cavex", 0, net, "0", ["30"]) == 0  # no exploration stays none
    assert exploration_budget("cavex", 10, net, "0", []) == DEPTH_STEPS * 10


def test_every_frontier_is_worth_more_than_the_trip_from_the_base() -> None:
    net = _line(200)
    assert frontier_reward(net, "0", ["10", "50"]) == FRONTIER_REWARD
    assert frontier_reward(net, "0", ["150", "20"]) == 150 + FRONTIER_MARGIN


def _far_state(reward: float | None) -> MissionState:
    """One robot at the base of a corridor of 13 moves costing 10 each; the only frontier is its far end."""
    net = _line(14, cost=10.0)
    frontier = StateFrontier(location="13") if reward is None else StateFrontier(location="13", reward=reward)
    return MissionState(
        name="far", network=net, base_robot="base",
        robots=[StateRobot(id="base", at="0", static=True, explorer=False), StateRobot(id="r1", at="0")],
        frontiers=[frontier], exploration_steps=4, max_horizon=13,
    )


def test_a_frontier_farther_than_the_default_reward_still_gets_an_explorer() -> None:
    # The root of cave3000's stall: at reward 100 a frontier that costs 130 to reach does not pay, so no plan explores it.
    assert plan_cycle(_far_state(None), time_limit=20, clusters="off").exploration == []
    priced = frontier_reward(_line(14, cost=10.0), "0", ["13"])
    assert priced == 130 + FRONTIER_MARGIN
    for clusters in ("off", 2):
        cyc = plan_cycle(_far_state(priced), time_limit=20, clusters=clusters)  # type: ignore[arg-type]
        assert [(a.robot, a.frontier) for a in cyc.exploration] == [("r1", "13")], clusters


def test_the_base_station_prices_frontiers_and_sets_the_budget_by_its_policy() -> None:
    net = _line(12)
    seen = MapFragment(robot="base", locations=list(net.locations), mobility_edges=list(net.mobility_edges),
                       communication_edges=list(net.communication_edges), explored=[str(i) for i in range(11)],
                       frontiers=["11"])
    for policy, budget, courier in (("paper", 6, None), ("cavex", int(DEPTH_SHARE * 11) + DEPTH_STEPS * 6, COURIER_STEPS * 6)):
        station = BaseStation("base", ["r1"], "0", exploration_steps=6, policy=policy)  # type: ignore[arg-type]
        station.sense(seen)
        state = station.state()
        assert state.exploration_steps == budget
        assert state.courier_after == courier
        cyc = station.next_cycle()
        assert cyc.homeward == (policy == "cavex") and cyc.exploration
        assert cyc.courier_after == courier, "the cycle plan carries it to every explorer"
        assert [(f.reward, f.decay) for f in state.frontiers] == [(FRONTIER_REWARD, frontier_decay(policy))]  # type: ignore[arg-type]
    assert frontier_decay("paper") == 0.4 < frontier_decay("cavex")


def test_only_cavex_explorers_turn_courier() -> None:
    assert courier_after("cavex", 10) == COURIER_STEPS * 10
    assert courier_after("paper", 10) is None, "the paper's explorers do not swap, so they have no teammates to follow"
    assert courier_after("cavex", 0) is None


def test_a_smaller_group_follows_longer_before_its_robots_turn_courier() -> None:
    after = courier_after("cavex", 10)
    assert after is not None
    assert courier_after_in_group(after, COURIER_GROUP) == after
    assert courier_after_in_group(after, 3 * COURIER_GROUP) == after, "a larger group keeps the cycle's deadline"
    for group in range(1, COURIER_GROUP):
        assert courier_after_in_group(after, group) == after * COURIER_GROUP // group > after, "fewer robots, more work each"
    assert courier_after_in_group(after, 0) == after, "without a group"
    assert courier_after_in_group(None, 2) is None, "without couriers (the paper's cycle)"


def test_an_unknown_policy_is_named() -> None:
    world = World(format="cavex-world/1", name="line", network=_line(3), base="0")
    with pytest.raises(InvalidInput, match="policy"):
        Mission(world, 1, policy="fast")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="--policy"):
        planned_policy("fast")


def test_cavex_ends_its_last_cycle_with_the_team_home_sooner_than_the_paper() -> None:
    from sim.cave import generate_cave

    world = generate_cave(100, seed=1)
    paper = Mission(world, 10, seed=1, policy="paper").run()
    cavex = Mission(world, 10, seed=1).run()
    assert paper.complete and cavex.complete and cavex.robots_home
    assert cavex.home_step - cavex.steps < paper.home_step - paper.steps
    assert cavex.home_step < paper.home_step and cavex.steps <= paper.steps


def test_a_scenario_names_its_policy_and_a_bad_one_is_named(tmp_path: Path) -> None:
    import json

    from executive.robot.scenario import load_mission

    good = tmp_path / "good.json"
    good.write_text(json.dumps({"format": "cavex-scenario/1", "robots": 2, "policy": "paper"}))
    assert load_mission(good)[0].policy == "paper"
    good.write_text(json.dumps({"format": "cavex-scenario/1", "robots": 2}))
    assert load_mission(good)[0].policy == "cavex"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "cavex-scenario/1", "robots": 2, "policy": "fast"}))
    with pytest.raises(InvalidInput, match="policy"):
        load_mission(bad)
