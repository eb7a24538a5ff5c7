"""Experiments on the simulated world: many missions, measured alike, for every policy.

The layer above :mod:`sim`: it runs missions of the simulator (and of the
plan-less baselines) and measures them; nothing in :mod:`sim` imports it.

Modules
-------
sim.experiments.metrics
    ``MissionMetrics``: one mission's measures, computed the same way for every policy.
sim.experiments.baselines
    the plan-less baseline policies, and ``run_policy`` for any policy by name.
sim.experiments.sweep
    the paper's Figures 7 and 8: missions over a range of team sizes.
sim.experiments.compare
    ``cavex compare``: every policy on the same worlds, team sizes and seeds.
sim.experiments.executors
    where the missions run: a local process pool, or a Dask cluster.
sim.experiments.candidates
    the tuning protocol's worlds, team sizes and objective, and ``best_of``: which candidate wins, written once.
sim.experiments.tuning
    one tuning protocol for every policy: grid search on caves the comparison does not use.
sim.experiments.timeline
    ``cavex timeline``: one row per robot, where a mission's time went (activities of :mod:`sim.activity`).

Nothing is imported here; import the modules by name.
"""

__all__: list[str] = []
