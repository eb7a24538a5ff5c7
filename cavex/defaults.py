"""Every default of a mission, written once: the simulator, the real stack and the command line all read them here.

A scenario that names none of these, ``cavex sim --world W --robots N`` and
``cavex run`` of a scenario naming only ``W`` and ``N`` therefore plan the same
mission (``tests/test_defaults.py``).
"""

from __future__ import annotations

from typing import Final, Literal

__all__ = [
    "EXPLORATION_STEPS",
    "GRACE_SECONDS",
    "GRACE_STEPS",
    "LOST_AFTER",
    "MAX_CYCLES",
    "MAX_RESTARTS",
    "MAX_ROBOTS",
    "MAX_WALL_SECONDS",
    "PLAN_WAIT_CYCLES",
    "PLAN_WAIT_STEPS",
    "POLICY",
    "RESEND_INTERVAL",
    "ROBOTS",
    "SEED",
    "SOLVER",
    "SWAP_TIMEOUT",
    "TIME_LIMIT",
    "TIME_SCALE",
]

EXPLORATION_STEPS = 10
"""Each explorer's exploration budget per cycle, in steps (the ``paper`` policy's fixed one, ``cavex``'s least).

10, the budget of the paper's figures as the sweeps reproduce them and of every comparison; the real stack
and scenarios used 6 before it was written once here."""

TIME_LIMIT = 10.0
"""Seconds the MILP solver may take for one plan (then the best plan found so far is used)."""

SOLVER: Final[Literal["highs", "cbc"]] = "highs"
"""The MILP solver (``highs`` or ``cbc``)."""

POLICY: Final[Literal["cavex", "paper"]] = "cavex"
"""How the base station sets up each cycle (:mod:`executive.robot.policy`)."""

ROBOTS = 4
"""Mobile robots of a scenario that does not say."""

MAX_ROBOTS = 64
"""The most mobile robots a mission has (a scenario, ``cavex sim``, ``demo``, a sweep or comparison)."""

SEED = 1
"""The seed of a generated cave (``caveN``) and of a mission's random choices."""

MAX_CYCLES = 200
"""Mission cycles after which a mission gives up (a one-robot team on cave100 needs some dozens)."""

MAX_WALL_SECONDS = 900.0
"""Seconds of wall-clock time after which ``cavex run`` gives a mission up."""

MAX_RESTARTS = 3
"""How often ``cavex run`` starts a robot process again that died of a signal."""

RESEND_INTERVAL = 0.2
"""Seconds between re-sends of a message not acknowledged yet."""

LOST_AFTER = 15.0
"""Seconds a teammate stays suspect (silent while the plan expects contact) before the team gives it up."""

GRACE_STEPS = 10
GRACE_SECONDS = 2.0
"""Silence while the plan expects contact that is not suspicious yet: this many plan steps plus seconds."""

PLAN_WAIT_CYCLES = 4
PLAN_WAIT_STEPS = 48
"""A robot waiting for a plan drives home after this many cycles of planning plus this many plan steps."""

TIME_SCALE = 0.01
"""Wall seconds per simulated second: a step of the world's ``step_seconds`` takes that times this on the wall clock
(a scenario's ``time_scale``, ``cavex world --time-scale``, the demo, the ROS 2 stand-in alone on a world)."""

SWAP_TIMEOUT = 30.0
"""Seconds a round of the explorers' swaps waits for a silent peer before it goes on without it (:mod:`sim.rounds`)."""
