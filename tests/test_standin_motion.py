"""The stand-in's motion through a mission's world files what it saw where the world says it was seen."""

from __future__ import annotations

import threading
from typing import Any

from sim.standin.robot import MissionWorld


class _Client:
    """The world's answers to sense, one per call (a unit-test stand-in for the world client)."""

    def __init__(self, answers: list[str]) -> None:
        self.answers = answers

    def sense(self) -> dict[str, Any]:
        here = self.answers.pop(0)
        return {"location": here, "locations": [{"id": here}], "mobility_edges": [], "communication_edges": []}


def test_a_view_taken_as_a_move_ends_is_filed_under_where_the_world_said() -> None:
    motion = MissionWorld.__new__(MissionWorld)  # no world process: only the view cache is under test
    motion.client = _Client(["6", "14"])  # type: ignore[assignment]
    motion._seen = {}
    motion._asking = threading.Lock()
    motion.at = "14"  # the move 14 -> 6 has ended in the world, not yet here
    assert motion.seen()["location"] == "6"
    motion.at = "6"
    assert motion.seen()["location"] == "6", "the view of 6 was filed under 6"
    motion.at = "14"
    assert motion.seen()["location"] == "14", "and 14 is asked for again, not the view of 6"
