"""Plan-less baseline policies, and every policy a comparison can run, by name.

Offers
------
POLICIES
    every policy name: the planned ``paper`` and ``cavex``, the baselines
    ``sneakernet``, ``relay-chain`` and ``rendezvous``, and the reference
    ``oracle``, a schedule that reads the whole cave (a bound, not a baseline).
DEFAULTS
    each baseline's parameters, as the tuning protocol chose them (:mod:`sim.experiments.tuning`).
make_baseline
    a baseline policy object by name (parameters default to :data:`DEFAULTS`).
policy_label
    how tables name a policy (the oracle marked as the bound it is).
run_policy
    one mission of any policy, measured (:class:`sim.experiments.metrics.MissionMetrics`).

Modules
-------
sim.experiments.baselines.knowledge
    what a plan-less robot knows: its merged map, the claims it heard, what it has delivered.
sim.experiments.baselines.runner
    ``BaselineMission``: the discrete-time loop every plan-less policy runs in, maps merged over the radio.
sim.experiments.baselines.sneakernet, sim.experiments.baselines.relay_chain, sim.experiments.baselines.rendezvous
    the three baselines.
sim.experiments.baselines.oracle
    the ``oracle``: a centralised schedule that reads the whole cave, a bound and not a baseline.
sim.experiments.baselines.planned
    ``paper`` and ``cavex`` through the simulator, measured like the baselines.
"""

from __future__ import annotations

from typing import Any

from cavex.errors import FieldError, InvalidInput
from sim.activity import idle_share
from sim.experiments.baselines.knowledge import Knowledge, Whereabouts
from sim.experiments.baselines.oracle import LABEL as ORACLE_LABEL
from sim.experiments.baselines.oracle import ORACLE, Oracle
from sim.experiments.baselines.planned import PLANNED, run_planned
from sim.experiments.baselines.relay_chain import RelayChain
from sim.experiments.baselines.rendezvous import Rendezvous
from sim.experiments.baselines.runner import BaselineMission, BaselineTrace, Policy
from sim.experiments.baselines.sneakernet import Sneakernet
from sim.experiments.metrics import MissionMetrics, coverage_points, home_step, latencies
from sim.world import World

__all__ = [
    "BASELINES",
    "DEFAULTS",
    "ORACLE",
    "ORACLE_LABEL",
    "PLANNED",
    "POLICIES",
    "BaselineMission",
    "BaselineTrace",
    "Knowledge",
    "Oracle",
    "Policy",
    "RelayChain",
    "Rendezvous",
    "Sneakernet",
    "Whereabouts",
    "check_policies",
    "make_baseline",
    "policy_label",
    "run_baseline",
    "run_oracle",
    "run_policy",
]

BASELINES: dict[str, type[Sneakernet]] = {"sneakernet": Sneakernet, "relay-chain": RelayChain, "rendezvous": Rendezvous}
POLICIES: list[str] = [*PLANNED, *BASELINES, ORACLE]
"""Every name ``--policy`` / ``--policies`` takes; ``oracle`` is the reference bound (it knows the cave), not a baseline."""


def policy_label(name: str) -> str:
    """How tables and figures name a policy: the oracle with its mark, every other by its name."""
    return ORACLE_LABEL if name == ORACLE else name

DEFAULTS: dict[str, dict[str, int]] = {
    "sneakernet": {"deliver_after": 90},
    "relay-chain": {"max_relays": 1, "deliver_after": 60},
    "rendezvous": {"period": 60},
}
"""The tuned parameters: the choice of ``python -m sim.experiments.tuning`` (its four worlds, teams 2-20;
docs/experiments.md gives the main trials, a run's ``DIR/tuning.md`` all of them). On its first two worlds alone
they were N = 60, R = 1 with N = 60, P = 40; before that protocol N = 30, R = 20, P = 30, tuned on cave60 seed 2."""


def check_policies(names: list[str], where: str = "--policies") -> list[str]:
    """The names, or :class:`InvalidInput` naming each unknown one (with the closest known one) and the known ones."""
    from cavex.spelling import did_you_mean

    bad = [n for n in names if n not in POLICIES]
    if bad:
        raise InvalidInput(where, [FieldError("", f"unknown policy {n!r}{did_you_mean(n, POLICIES)}; "
                                                  f"choose from {', '.join(POLICIES)}") for n in bad])
    return names


def make_baseline(name: str, **params: int) -> Sneakernet:
    """A fresh baseline policy object; ``params`` override :data:`DEFAULTS`."""
    check_policies([name], "policy")
    if name not in BASELINES:
        what = "the reference bound" if name == ORACLE else "a planned policy"
        raise InvalidInput("policy", [FieldError("", f"{name!r} is {what}, not a baseline")])
    return BASELINES[name](**{**DEFAULTS[name], **params})


def run_baseline(name: str, world: World, robots: int, seed: int, max_steps: int | None = None, **params: int) -> MissionMetrics:
    """One baseline mission, measured."""
    return _measured(name, world, robots, seed, make_baseline(name, **params), max_steps)


def run_oracle(world: World, robots: int, seed: int, max_steps: int | None = None) -> MissionMetrics:
    """One mission of the :mod:`~sim.experiments.baselines.oracle` reference (it reads the world), measured like a baseline."""
    return _measured(ORACLE, world, robots, seed, Oracle(world), max_steps)


def _measured(name: str, world: World, robots: int, seed: int, policy: Policy, max_steps: int | None) -> MissionMetrics:
    mission = BaselineMission(world, robots, policy, max_steps=max_steps)
    trace = mission.run()
    team = mission.team
    known = len(mission.know["base"].seen)
    frontiers = mission.know["base"].frontiers
    total = len(world.network.ids)
    return MissionMetrics(
        policy=name,
        world=world.name or "world",
        robots=robots,
        seed=seed,
        complete=known == total and not frontiers,
        robots_home=all(trace.positions[r][-1] == world.base for r in team),
        data_step=max(trace.news, default=0),
        home_step=home_step(trace.positions, world.base, team),
        locations_known_at_base=known,
        locations_total=total,
        transitions=[trace.moves(r) for r in team],
        latency=latencies(trace.sightings, trace.arrivals),
        messages=trace.messages,
        coverage=coverage_points(trace.arrivals),
        wall_seconds=trace.wall_seconds,
        idle_share=idle_share(activity := trace.activity()),
        activity=activity,
        data_seconds=max(trace.news, default=0) * world.step_seconds,
        note="" if trace.finished else f"stopped after max_steps={mission.max_steps}",
    )


def run_policy(name: str, world: World, robots: int, seed: int, **options: Any) -> MissionMetrics:
    """One mission of any policy; ``options`` go to :func:`run_planned` or to the baseline (its parameters)."""
    check_policies([name], "policy")
    if name in PLANNED:
        return run_planned(name, world, robots, seed, **options)
    if name == ORACLE:
        return run_oracle(world, robots, seed, **options)
    return run_baseline(name, world, robots, seed, **options)
