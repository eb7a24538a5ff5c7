"""Benchmarks of cavex (run as scripts, e.g. ``python bench/planner.py``); ``bench.cases`` builds their problems."""
