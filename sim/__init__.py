"""The simulated world: ground-truth caves, the radio, the world service, the launcher and the simulator.

The experiments on it (sweeps, comparisons, baselines, metrics, tuning) are
the layer above, :mod:`sim.experiments`; nothing here imports them.

Modules besides the names below: ``sim.radio`` (the simulated radio medium) and ``sim.radio_faults``
(the losses, delays and outages it applies),
``sim.world_service`` and ``sim.world_client`` (the ground truth over Zenoh),
``sim.body`` (the ``world`` body plugin), ``sim.launcher`` and ``sim.hub``
(a mission as OS processes), ``sim.scenario`` (``cavex-scenario/1``),
``sim.mission`` (a whole mission in one process, discrete time), ``sim.result``
(its ``cavex-mission/1`` result), ``sim.record`` (its step-by-step trace),
``sim.sightings``, ``sim.team``, ``sim.animation``, ``sim.log_folder``,
``sim.positions`` and ``sim.timers``; ``sim.sensing`` (ground-truth sensing:
what a simulated robot sees), ``sim.field`` and ``sim.rounds`` (the
explorers' in-field swaps, in the simulator and on the real stack's radio),
``sim.radio_model`` (a world's radio models), ``sim.subt`` (DARPA SubT
worlds imported), ``sim.activity`` and ``sim.figures`` (what every robot does
at every step, and what the experiments' figures share) and ``sim.standin``
(a stand-in ROS 2 robot).

Offers
------
World, load_world
    the ``cavex-world/1`` model of spec section 5 and its file loader (errors name file and field).
generate_cave
    a seeded, tunnel-like cave: base at the entrance, a main tunnel, forking side branches.
tunnel_frontiers
    a world's branch tips, the natural frontiers of a problem on it.
cave_depth
    how far the deepest location lies from the base along the tunnels, in metres.

The names are imported on first use (PEP 562): a process that needs only
``sim.world_service`` or ``sim.radio`` does not load the cave generator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cavex.lazy import lazy_exports

if TYPE_CHECKING:
    from sim.cave import cave_depth, generate_cave, tunnel_frontiers
    from sim.world import World, load_world

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(["cave_depth", "generate_cave", "tunnel_frontiers"], "sim.cave"),
    **dict.fromkeys(["World", "load_world"], "sim.world"),
}
"""Each public name and the submodule that defines it."""

__all__ = ["World", "cave_depth", "generate_cave", "load_world", "tunnel_frontiers"]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
