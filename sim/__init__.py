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
"""

from sim.cave import cave_depth, generate_cave, tunnel_frontiers
from sim.world import World, load_world

__all__ = ["World", "load_world", "generate_cave", "tunnel_frontiers", "cave_depth"]
