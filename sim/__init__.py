"""The simulator side of cavex: ground-truth cave worlds and a generator of tunnel-like caves.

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

__all__ = ["World", "load_world", "generate_cave", "tunnel_frontiers", "cave_depth"]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
