"""Simulated missions: the cave gets explored, the data reaches the base, robots come home; the sweep."""

from __future__ import annotations

import csv
import json
from itertools import pairwise
from pathlib import Path

import pytest
from PIL import Image
from pydantic import ValidationError
from typer.testing import CliRunner

from cavex.cli import app
from cavex.cli.schemas import schema_for
from cavex.errors import InvalidInput
from executive.robot.base_station import planning_map
from planner.check import check_plan, holdings
from planner.cycle import plan_cycle
from planner.homing import homecoming
from planner.network import Location, MobilityEdge, Network
from planner.problem import MASTER
from sim.cave import generate_cave
from sim.experiments.executors import parse_counts
from sim.mission import BASE_ROBOT, Mission, MissionResult
from sim.scenario import seeded, split_radio, world_for


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Mission:
    log = tmp_path_factory.mktemp("mission") / "events.jsonl"
    m = Mission(generate_cave(20, seed=1), 3, seed=1, time_limit=10, record=log)
    m.result = m.run()  # type: ignore[attr-defined]
    return m


def test_mission_on_a_small_cave_completes(mission: Mission) -> None:
    r: MissionResult = mission.result  # type: ignore[attr-defined]
    assert r.complete and r.robots_home
    assert r.locations_total == r.locations_known_at_base == 20
    assert r.robots == 3 and set(r.transitions) == {"r1", "r2", "r3"}
    assert r.cycles == len(r.plans) >= 1 and r.lost_data == []
    assert all(mission.pos[rid] == "0" for rid in ("r1", "r2", "r3"))


def test_every_location_reaches_the_base(mission: Mission) -> None:
    net, frontiers = mission.station.known()
    assert set(net.ids) == set(mission.world.network.ids) and frontiers == []
    world_edges = {tuple(sorted(e)) for e in mission.world.network.mobility.edges}
    assert {tuple(sorted(e)) for e in net.mobility.edges} == world_edges


def test_transitions_are_the_moves_of_the_executed_trace(mission: Mission) -> None:
    r: MissionResult = mission.result  # type: ignore[attr-defined]
    mob = mission.world.network.mobility
    for rid, path in mission.trace.positions.items():
        moves = [(a, b) for a, b in pairwise(path) if a != b]
        assert all(mob.has_edge(a, b) for a, b in moves), rid  # only along tunnels
        if rid != BASE_ROBOT:
            assert r.transitions[rid] == len(moves)
    assert set(mission.trace.positions[BASE_ROBOT]) == {"0"}


def test_steps_end_at_the_last_delivery_and_cycles_add_up(mission: Mission) -> None:
    r: MissionResult = mission.result  # type: ignore[attr-defined]
    lines = [json.loads(x) for x in Path(r.events).read_text().splitlines()]  # type: ignore[arg-type]
    assert lines[0]["event"] == "start" and lines[-1]["event"] == "end"
    deliveries = [e["t"] for e in lines if e["event"] == "deliver"]
    assert r.steps == max(deliveries)
    cycles = mission.trace.cycles
    assert [c.start for c in cycles] == [sum(c.length for c in cycles[:i]) for i in range(len(cycles))]
    assert r.steps <= cycles[-1].start + cycles[-1].length <= mission.trace.length
    for summary, c in zip(r.plans, cycles):
        assert summary.ext_com == c.ext_com and summary.int_com == c.int_com


def test_planning_is_on_the_mission_clock(mission: Mission) -> None:
    """data_seconds: the moves to the data step at the world's pace plus the plans of the cycles up to its delivery."""
    r: MissionResult = mission.result  # type: ignore[attr-defined]
    pace = mission.world.step_seconds
    last = max(mission.station.deliveries, key=lambda d: d.step)
    before = sum(p.planning_seconds for p in r.plans if p.cycle <= last.cycle)
    assert r.data_seconds == pytest.approx(r.steps * pace + before, abs=2e-3)
    assert r.mission_seconds == pytest.approx(r.home_step * pace + r.planning_seconds_total, abs=2e-3)
    assert r.data_seconds > r.steps * pace and r.mission_seconds >= r.data_seconds


def test_result_round_trips_and_rejects_unknown_keys(mission: Mission) -> None:
    r: MissionResult = mission.result  # type: ignore[attr-defined]
    data = json.loads(r.model_dump_json())
    assert data["format"] == "cavex-mission/1"
    assert MissionResult.model_validate(data) == r
    with pytest.raises(ValidationError):
        MissionResult.model_validate({**data, "surprise": 1})
    assert "locations_known_at_base" in schema_for("mission")["properties"]


def _idle_planner(state, **options):
    """A real cycle planner that ignores the frontiers: nobody is sent anywhere."""
    return plan_cycle(state.model_copy(update={"frontiers": []}), **options)


def test_a_cycle_without_progress_stops_the_mission() -> None:
    m = Mission(generate_cave(20, seed=1), 2, seed=1, planner=_idle_planner)
    r = m.run()
    assert not r.complete and r.cycles == 1
    assert "no progress" in m.reason and "learned nothing" in m.reason
    assert r.robots_home and r.locations_known_at_base < r.locations_total


def test_max_cycles_stops_early_and_robots_still_come_home() -> None:
    m = Mission(generate_cave(100, seed=2), 2, seed=2, max_cycles=1, exploration_steps=1)  # two robots: more than a cycle
    r = m.run()
    assert not r.complete and r.cycles == 1 and "max_cycles" in m.reason
    assert r.robots_home and r.lost_data == []


def _line(n: int) -> Network:
    return Network(
        locations=[Location(id=str(i), xy=(50.0 * i, 0.0)) for i in range(n)],
        mobility_edges=[MobilityEdge(u=str(i), v=str(i + 1)) for i in range(n - 1)],
        communication_edges=[],
    )


def test_homecoming_fetches_robots_without_the_plan() -> None:
    # r1 waits deep at 5 without m; r2 holds m at 3 and must go and get it first
    h = homecoming(_line(6), {"base": "0", "r1": "5", "r2": "3"}, {"base", "r2"}, {"base"}, "0")
    assert check_plan(h.problem, h.plan).valid and h.stranded == []
    traj = h.plan.trajectories
    assert traj["r1"][-1] == traj["r2"][-1] == "0"
    H = holdings(h.problem, h.plan)
    first = next(t for t in range(h.plan.horizon) if traj["r1"][t] != traj["r1"][t + 1])
    assert MASTER in H[first]["r1"] and MASTER not in H[0]["r1"]
    assert "4" in traj["r2"]  # the detour, to where r1 hears it


def test_homecoming_without_a_mobile_master_leaves_robots_waiting() -> None:
    h = homecoming(_line(4), {"base": "0", "r1": "3"}, {"base"}, {"base"}, "0")
    assert h.stranded == ["r1"] and set(h.plan.trajectories["r1"]) == {"3"}
    assert check_plan(h.problem, h.plan).valid


def test_planning_map_cuts_dead_ends_but_keeps_every_path() -> None:
    net = Network(
        locations=[Location(id=v) for v in "0123456"],
        mobility_edges=[MobilityEdge(u=a, v=b) for a, b in ("01", "12", "23", "14", "45", "46")],
    )
    cut = planning_map(net, {"0", "3", "5"})
    assert set(cut.ids) == {"0", "1", "2", "3", "4", "5"}
    assert planning_map(net, set(net.ids)) is net


def test_world_names_and_counts() -> None:
    assert parse_counts("1-3,5, 7-8") == [1, 2, 3, 5, 7, 8]
    with pytest.raises(InvalidInput, match="not a number"):
        parse_counts("1-x")
    with pytest.raises(InvalidInput, match="1 <= a <= b"):
        parse_counts("5-2")
    assert len(world_for("cave15", 3).network.ids) == 15
    with pytest.raises(InvalidInput, match="neither a world file"):
        world_for("grotto", 1)


def test_a_radio_suffix_is_split_off_once_for_the_seed_and_the_world(tmp_path: Path, monkeypatch) -> None:
    assert split_radio("cave15:tunnel") == ("cave15", "tunnel")
    assert split_radio("cave15:range:tunnel") == ("cave15", "tunnel")  # the last one counts
    assert split_radio("cave15") == ("cave15", None)
    assert seeded("cave15:tunnel") and seeded("cave15") and not seeded("grotto:range")
    assert world_for("cave15:tunnel", 3).radio.model == "tunnel"
    tunnel, plain = world_for("cave15:tunnel", 3).network, world_for("cave15", 3).network
    assert tunnel.mobility_edges == plain.mobility_edges and tunnel.communication_edges != plain.communication_edges
    with pytest.raises(InvalidInput, match="'grotto' is neither a world file"):
        world_for("grotto:range", 1)
    monkeypatch.chdir(tmp_path)
    from planner.files import write_json

    write_json(tmp_path / "odd:tunnel", generate_cave(10, seed=7, name="odd"))
    assert split_radio("odd:tunnel") == ("odd:tunnel", None) and not seeded("odd:tunnel")  # a file is a file
    assert world_for("odd:tunnel", 1).name == "odd"


def test_sim_command_writes_result(tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    run = CliRunner().invoke(app, ["sim", "--world", "cave12", "--robots", "2", "--seed", "4", "--json", str(out)])
    assert run.exit_code == 0, run.output
    data = json.loads(out.read_text())
    assert data["events"] is None  # spec section 6: a path or null
    r = MissionResult.model_validate(data)
    assert r.complete and r.world == "cave12" and r.seed == 4 and r.robots == 2


def test_sim_command_reads_world_files(tmp_path: Path) -> None:
    from planner.files import write_json

    world = tmp_path / "world.json"
    write_json(world, generate_cave(10, seed=7, name="grotto"))
    assert world_for(str(world), 99).name == "grotto"
    out = tmp_path / "result.json"
    run = CliRunner().invoke(app, ["sim", "--world", str(world), "--robots", "1", "--json", str(out)])
    assert run.exit_code == 0, run.output
    assert MissionResult.model_validate_json(out.read_text()).world == "grotto"
    assert "grotto: 1 robot(s), complete" in run.output


@pytest.mark.slow
def test_sim_command_animates_the_mission(tmp_path: Path) -> None:
    gif = tmp_path / "mission.gif"
    run = CliRunner().invoke(app, ["sim", "--world", "cave12", "--robots", "2", "--gif", str(gif)])
    assert run.exit_code == 0, run.output
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 5


@pytest.mark.slow
def test_sweep_writes_results_and_both_figures(tmp_path: Path) -> None:
    run = CliRunner().invoke(app, ["sweep", "--world", "cave12", "--robots", "1-3", "--out", str(tmp_path)])
    assert run.exit_code == 0, run.output
    with (tmp_path / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["robots"]) for r in rows] == [1, 2, 3]
    assert all(r["complete"] == "True" for r in rows)
    assert [len(r["transitions"].split()) for r in rows] == [1, 2, 3]
    for name in ("fig7.png", "fig8.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.size[0] > 300
    assert len(list((tmp_path / "missions").glob("*.json"))) == 3
