"""Generated caves (sim.cave), the world model (sim.world) and ``cavex cave``."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import networkx as nx
import pytest
from typer.testing import CliRunner

from cavex.cli import app
from cavex.errors import InvalidInput
from planner.validation import parse_model
from sim import World, generate_cave, load_world, tunnel_frontiers
from sim.cave import cave_depth

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def xy(world: World) -> dict[str, tuple[float, float]]:
    return {loc.id: loc.xy for loc in world.network.locations}  # type: ignore[misc]


def pairs(edges) -> set[frozenset[str]]:
    return {frozenset((e.u, e.v)) for e in edges}


def tunnel(world: World) -> nx.Graph:
    return nx.Graph(world.network.mobility.to_undirected())


# ------------------------------------------------------------------ shape
@pytest.mark.parametrize("n", [1, 2, 7, 30, 60, 100, 250])
def test_exact_size_ids_and_a_connected_tree(n: int) -> None:
    world = generate_cave(n, seed=3)
    assert world.network.ids == [str(i) for i in range(n)]
    assert world.base == "0"
    g = tunnel(world)
    assert nx.is_connected(g)
    assert g.number_of_edges() == n - 1  # tunnels, no loops


@pytest.mark.parametrize("seed", [0, 1, 2, 7])
def test_neighbours_are_spacing_apart_and_locations_never_overlap(seed: int) -> None:
    world = generate_cave(100, seed=seed, spacing=50.0)
    pos = xy(world)
    for e in world.network.mobility_edges:
        assert math.dist(pos[e.u], pos[e.v]) == pytest.approx(50.0, abs=0.05)
    closest = min(math.dist(pos[a], pos[b]) for a, b in itertools.combinations(pos, 2))
    assert closest >= 0.7 * 50.0


def test_spacing_scales_the_cave() -> None:
    world = generate_cave(30, seed=4, spacing=10.0)
    pos = xy(world)
    assert {round(math.dist(pos[e.u], pos[e.v]), 1) for e in world.network.mobility_edges} == {10.0}


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_100_locations_at_50_m_reach_about_1_km(seed: int) -> None:
    world = generate_cave(100, seed=seed)
    assert 900.0 <= cave_depth(world) <= 1100.0
    pos = xy(world)
    assert max(math.dist(pos["0"], p) for p in pos.values()) >= 800.0  # straight-line, tunnels bend a little


def test_branches_fork_and_fork_again() -> None:
    world = generate_cave(100, seed=0)
    g = tunnel(world)
    assert g.degree("0") == 1  # the base is at the entrance
    junctions = [n for n in g if g.degree(n) >= 3]
    assert len(junctions) >= 5
    main = nx.shortest_path(g, "0", max(g, key=lambda n: nx.shortest_path_length(g, "0", n)))
    assert any(j not in main for j in junctions)  # some side branch forks again


def test_tunnel_frontiers_are_the_branch_tips() -> None:
    world = generate_cave(100, seed=2)
    g = tunnel(world)
    tips = tunnel_frontiers(world)
    assert "0" not in tips
    assert tips and all(g.degree(t) == 1 for t in tips)
    assert set(tips) == {n for n in g if g.degree(n) == 1} - {"0"}


# ------------------------------------------------------------------ determinism
def test_same_seed_same_cave_other_seed_other_cave() -> None:
    a = generate_cave(60, seed=5).model_dump()
    b = generate_cave(60, seed=5).model_dump()
    c = generate_cave(60, seed=6).model_dump()
    assert a == b
    assert a["network"] != c["network"]


def test_default_name_and_given_name() -> None:
    assert generate_cave(30, seed=9).name == "cave30-s9"
    assert generate_cave(30, seed=9, name="mine").name == "mine"


# ------------------------------------------------------------------ communication
def test_default_radio_links_neighbours_only() -> None:
    world = generate_cave(60, seed=1)
    net = world.network
    assert pairs(net.communication_edges) == pairs(net.mobility_edges)
    assert {e.cost for e in net.mobility_edges} == {1.0}
    assert {e.cost for e in net.communication_edges} == {0.01}


def _straight(path: list[str], pos: dict[str, tuple[float, float]]) -> bool:
    """Whether a tunnel path is one straight stretch (its length equals the straight-line distance)."""
    along = sum(math.dist(pos[a], pos[b]) for a, b in itertools.pairwise(path))
    return along - math.dist(pos[path[0]], pos[path[-1]]) < 0.05


@pytest.mark.parametrize("radio", [120.0, 260.0])
def test_radio_range_links_every_pair_in_line_of_sight_and_range(radio: float) -> None:
    world = generate_cave(100, seed=3, radio_range=radio)
    pos = xy(world)
    g = tunnel(world)
    paths = dict(nx.all_pairs_shortest_path(g))
    expected = {
        frozenset((a, b))
        for a, b in itertools.combinations(world.network.ids, 2)
        if math.dist(pos[a], pos[b]) <= radio + 0.05 and _straight(paths[a][b], pos)
    }
    got = pairs(world.network.communication_edges)
    assert got == expected
    assert pairs(world.network.mobility_edges) <= got  # neighbours are always in sight and in range
    assert len(got) > len(world.network.mobility_edges)  # and some links skip locations
    assert {e.cost for e in world.network.communication_edges} == {0.01}


def test_radio_range_below_spacing_gives_no_links() -> None:
    world = generate_cave(30, seed=0, spacing=50.0, radio_range=40.0)
    assert world.network.communication_edges == []


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"locations": 0}, "locations"), ({"spacing": 0.0}, "spacing"), ({"radio_range": -5.0}, "radio_range")],
)
def test_bad_arguments_name_the_argument(kwargs: dict, field: str) -> None:
    with pytest.raises(InvalidInput) as exc:
        generate_cave(**kwargs)
    assert [e.path for e in exc.value.errors] == [field]


# ------------------------------------------------------------------ world model
def _world_data(**changes) -> dict:
    data = {
        "format": "cavex-world/1",
        "name": "w",
        "base": "0",
        "network": {
            "locations": [{"id": "0"}, {"id": "1"}, {"id": "2"}],
            "mobility_edges": [{"u": "0", "v": "1"}, {"u": "1", "v": "2"}],
        },
    }
    data.update(changes)
    return data


def test_world_defaults() -> None:
    world = parse_model(World, _world_data(), "w.json")
    assert world.step_seconds == 1.0
    assert world.network.communication_edges == []


def test_world_unknown_base_names_the_field() -> None:
    with pytest.raises(InvalidInput) as exc:
        parse_model(World, _world_data(base="9"), "w.json")
    assert [e.path for e in exc.value.errors] == ["base"]
    assert "'9'" in exc.value.errors[0].message


def test_world_unreachable_locations_are_named() -> None:
    data = _world_data()
    data["network"]["locations"] += [{"id": "lost"}, {"id": "oneway"}]
    data["network"]["mobility_edges"].append({"u": "oneway", "v": "2", "oneway": True})
    with pytest.raises(InvalidInput) as exc:
        parse_model(World, data, "w.json")
    (err,) = exc.value.errors
    assert err.path == "network.locations"
    assert "'lost'" in err.message and "'oneway'" in err.message
    assert "'1'" not in err.message


@pytest.mark.parametrize(
    ("changes", "path"),
    [({"colour": "red"}, "colour"), ({"step_seconds": 0}, "step_seconds"), ({"format": "cavex-world/2"}, "format")],
)
def test_world_format_errors_name_the_field(changes: dict, path: str) -> None:
    with pytest.raises(InvalidInput) as exc:
        parse_model(World, _world_data(**changes), "w.json")
    assert path in [e.path for e in exc.value.errors]


def test_load_world_names_file_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.world.json"
    bad.write_text(json.dumps(_world_data(base="nowhere")))
    with pytest.raises(InvalidInput) as exc:
        load_world(bad)
    assert exc.value.source == str(bad)
    assert "base: unknown location 'nowhere'" in str(exc.value)


def test_generated_world_round_trips_through_a_file(tmp_path: Path) -> None:
    from planner.files import write_json

    world = generate_cave(40, seed=8, radio_range=150.0)
    write_json(tmp_path / "w.json", world)
    assert load_world(tmp_path / "w.json") == world


# ------------------------------------------------------------------ command line
def test_cli_cave_writes_a_loadable_world_and_a_png(tmp_path: Path) -> None:
    out, png = tmp_path / "cave.json", tmp_path / "cave.png"
    result = CliRunner().invoke(
        app, ["cave", "--locations", "30", "--seed", "2", "--radio-range", "120", "-o", str(out), "--png", str(png)]
    )
    assert result.exit_code == 0, result.output
    world = load_world(out)
    assert len(world.network.ids) == 30
    assert world == generate_cave(30, seed=2, radio_range=120.0)
    assert "30 locations" in result.output and "branch tips" in result.output and " m," in result.output
    assert png.read_bytes()[:8] == PNG_MAGIC


def test_cli_cave_rejects_a_bad_size(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["cave", "--locations", "0", "-o", str(tmp_path / "w.json")])
    assert result.exit_code == 2
    assert "locations" in result.output
    assert not (tmp_path / "w.json").exists()
