"""What the process-level tests read back from a mission: results without timings, event logs."""

from __future__ import annotations

import json
from pathlib import Path

from sim.mission import MissionResult


def comparable(result: MissionResult) -> dict:
    """A result without what depends on the machine's speed (wall and planning seconds, the log's path)."""
    data = result.model_dump(mode="json", exclude={"wall_seconds", "planning_seconds_total", "events"})
    for p in data["plans"]:
        del p["planning_seconds"]
    return data


def events(path: Path) -> list[dict]:
    """Every record of a JSON-lines event log."""
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
