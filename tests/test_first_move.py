"""``planner.network.first_move``: the first hop of a shortest way, in plain Python, the same every run."""

from __future__ import annotations

import random

import networkx as nx
import pytest

from planner.network import first_move


def test_ties_go_to_the_smallest_location_and_oneway_arcs_count() -> None:
    arcs = [("A", "L10"), ("A", "L9"), ("L10", "C"), ("L9", "C"), ("C", "D")]
    assert first_move(arcs, "A", "D") == "L9"  # 9 < 10 by location order
    assert first_move(arcs, "D", "A") is None  # no arc leads back
    assert first_move(arcs, "C", "C") is None
    assert first_move(arcs, "Z", "C") is None  # unknown source


@pytest.mark.parametrize("seed", range(30))
def test_the_hop_starts_a_shortest_way(seed: int) -> None:
    rng = random.Random(seed)
    nodes = [f"L{i}" for i in range(12)]
    arcs = [(a, b) for a in nodes for b in nodes if a != b and rng.random() < 0.15]
    g = nx.DiGraph(arcs)
    g.add_nodes_from(nodes)
    for source in nodes:
        for target in nodes:
            hop = first_move(arcs, source, target)
            if source == target or not nx.has_path(g, source, target):
                assert hop is None
                continue
            d = nx.shortest_path_length(g, source, target)
            assert (source, hop) in g.edges and nx.shortest_path_length(g, hop, target) == d - 1
