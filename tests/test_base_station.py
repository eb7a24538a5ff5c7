"""The base station's decisions, shared by the simulator and the robot runtime."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from executive.comm.store import MapFragment, union_fragments
from executive.robot.base_station import STALL_CYCLES, BaseStation
from executive.robot.exploration import explore
from planner.check import check_plan
from planner.cycle import plan_cycle
from planner.cycle_plan import CyclePlan
from planner.homing import homecoming
from planner.network import CommunicationEdge, Location, MobilityEdge, Network
from planner.schedule import CycleSchedule
from sim.cave import generate_cave
from sim.mission import MissionResult
from sim.sensing import WorldSensing

CAVEX = Path(sys.executable).with_name("cavex")


def _line(n: int, radio: int = 1) -> Network:
    return Network(
        locations=[Location(id=str(i), xy=(50.0 * i, 0.0)) for i in range(n)],
        mobility_edges=[MobilityEdge(u=str(i), v=str(i + 1)) for i in range(n - 1)],
        communication_edges=[CommunicationEdge(u=str(i), v=str(i + 1)) for i in range(n - radio)],
    )


def test_union_keeps_listed_locations_and_everything_explored() -> None:
    a = MapFragment(robot="r1", locations=[Location(id="1")], mobility_edges=[MobilityEdge(u="1", v="2")],
                    frontiers=["2"], explored=["1"])
    b = MapFragment(robot="r1", locations=[Location(id="1", xy=(1.0, 2.0)), Location(id="2")],
                    mobility_edges=[MobilityEdge(u="1", v="2")], explored=["2"])
    u = union_fragments("r1", [a, b])
    assert [loc.id for loc in u.locations] == ["1", "2"] and u.locations[0].xy == (1.0, 2.0)
    assert len(u.mobility_edges) == 1 and u.explored == ["1", "2"] and u.frontiers == ["2"]
    assert union_fragments("r2", []).locations == []


def test_news_is_what_the_base_does_not_know() -> None:
    world = generate_cave(12, seed=3)
    station = BaseStation("base", ["r1"], world.base)
    sensing = WorldSensing(world)
    station.sense(explore(sensing, "base", world.base, 0, 0).fragment)
    net, frontiers = station.known()
    assert frontiers and world.base in net.ids
    assert not station.news(station.fragments[0])
    walk = explore(sensing, "r1", frontiers[0], 0, 4, known=net, frontiers=frontiers)
    assert station.news(walk.fragment)


def _first_cycle() -> tuple[BaseStation, WorldSensing, CyclePlan]:
    """The base station of (r1, r2) on cave12 (seed 3) with budget 4, its first cycle planned."""
    world = generate_cave(12, seed=3)
    station = BaseStation("base", ["r1", "r2"], world.base, exploration_steps=4, time_limit=10)
    sensing = WorldSensing(world)
    station.sense(explore(sensing, "base", world.base, 0, 0).fragment)
    return station, sensing, station.next_cycle()


def test_cycles_follow_without_gaps_and_deliveries_date_from_the_plan() -> None:
    station, sensing, cyc = _first_cycle()
    assert not station.over and station.cycles == [cyc] and cyc.exploration
    problem = cyc.pre.problem
    found = {
        a.robot: explore(sensing, a.robot, a.frontier, a.index, a.steps, known=problem.network,
                         frontiers=[f.location for f in problem.frontiers]).fragment
        for a in cyc.exploration
    }
    got = station.absorb(cyc, found)
    length = cyc.timing.post_end
    assert station.clock == length
    assert got and all(cyc.timing.post_start <= d.step <= length for d in got)
    assert station.steps == max(d.step for d in got)
    assert station.absorb(cyc, found) == []  # nothing new the second time


def test_the_first_copy_of_news_to_come_home_is_the_delivery() -> None:
    """Under swaps robots carry each other's data: the label that came first delivers it, not the first by name."""
    station, sensing, cyc = _first_cycle()
    assert sorted(a.robot for a in cyc.exploration) == ["r1", "r2"]
    problem = cyc.pre.problem
    a = cyc.exploration[0]
    walk = explore(sensing, "r1", a.frontier, 0, 6, known=problem.network, frontiers=[f.location for f in problem.frontiers])
    same = {r: walk.fragment.model_copy(update={"robot": r}) for r in ("r1", "r2")}  # r2 heard all r1 saw
    walks = {"r1": 9, "r2": 1}  # r2 was back first
    arrival = CycleSchedule(cyc, walks=walks).arrivals("base")
    assert arrival["r2"] < arrival["r1"]
    got = station.absorb(cyc, same, walks=walks)
    assert [d.label for d in got] == ["r2"] and station.steps == got[0].step == arrival["r2"]


def test_learning_nothing_for_a_while_sends_everyone_home() -> None:
    world = generate_cave(12, seed=3)
    idle = lambda state, **kw: plan_cycle(state.model_copy(update={"frontiers": []}), **kw)  # noqa: E731
    station = BaseStation("base", ["r1"], world.base, planner=idle)
    station.sense(explore(WorldSensing(world), "base", world.base, 0, 0).fragment)
    while not station.over:
        station.absorb(station.next_cycle(), {})
    assert "no progress" in station.reason and len(station.cycles) <= STALL_CYCLES
    assert station.homing is not None and station.homing.notes[0].startswith("homing: no progress")


def test_a_last_plan_made_again_takes_the_next_cycle_number() -> None:
    """Found by the chaos test's seed 59: the last plan, given up after a loss, was planned again under its number;
    the robots that finished or gave up the first one wait for the next cycle's plan, and one whose own drive home
    had moved its step past the new plan's start took it for a finished cycle's re-send: it waited for ever."""
    world = generate_cave(12, seed=3)
    station = BaseStation("base", ["r1", "r2"], world.base, max_cycles=1)
    station.sense(explore(WorldSensing(world), "base", world.base, 0, 0).fragment)
    station.absorb(station.next_cycle(), {})
    first = station.next_cycle()  # max_cycles reached: the last plan, every robot home
    assert station.over and first.cycle == len(station.cycles) + 1 == 2
    station.finish(["r1"])  # r1 checked in; r2 gave the last plan up: planned home again
    again = station.next_cycle()
    assert again.cycle == first.cycle + 1 and station.homing is again
    assert again.pre.plan is not None and sorted(again.pre.plan.trajectories) == ["base", "r2"]


def test_a_robot_that_gets_the_plan_fetches_one_out_of_reach() -> None:
    # only the base holds m; r1 in range gets it and must fetch r2 at the far end
    h = homecoming(_line(5), {"base": "0", "r1": "1", "r2": "4"}, {"base"}, {"base"}, "0")
    assert check_plan(h.problem, h.plan).valid and h.stranded == []
    assert "3" in h.plan.trajectories["r1"] and h.plan.trajectories["r2"][-1] == "0"


def test_cavex_sim_runs_a_scenario_file(tmp_path: Path) -> None:
    f = tmp_path / "s.json"
    f.write_text(json.dumps({"format": "cavex-scenario/1", "world": "cave12", "seed": 3, "robots": 2,
                             "exploration_steps": 4, "planner": {"time_limit": 10}, "limits": {"max_cycles": 9}}))
    out = tmp_path / "r.json"
    r = subprocess.run([str(CAVEX), "sim", "--scenario", str(f), "--json", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    result = MissionResult.model_validate_json(out.read_text())
    assert result.complete and result.robots_home and result.robots == 2 and result.locations_total == 12
    bad = subprocess.run([str(CAVEX), "sim", "--world", "cave12"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--scenario" in bad.stderr and "Traceback" not in bad.stderr
