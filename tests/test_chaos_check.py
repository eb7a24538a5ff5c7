"""bench/chaos.py's loss check reads signs of life from the radio log as a robot reads them (issue 20, seed 12).

A robot counts a teammate heard only on a message numbered above every one
before from it. In seed 12 a rogue replayed the messages of r4, killed for
good, through the radio; the check took the replays for signs of life and
called r4's loss "a healthy robot given up".
"""

from __future__ import annotations

from typing import Any

from bench.chaos import ROGUE_SEQ, heard_by, silence_before


def _copy(at: float, seq: int, sender: str = "r4", receiver: str = "base", decision: str = "forward") -> dict[str, Any]:
    return {"decision": decision, "sender": sender, "receiver": receiver, "seq": seq, "time": at, "delay": 0.01}


def test_only_copies_newer_than_any_before_are_signs_of_life() -> None:
    radio = [_copy(10.0, 5), _copy(11.0, 6), _copy(11.5, 6),  # a re-send (or duplicate) of 6
             _copy(20.0, 5), _copy(30.0, 6),  # the rogue replays them after r4 died
             _copy(31.0, ROGUE_SEQ + 3),  # and forges one in r4's name
             _copy(32.0, 9, decision="drop")]
    times = heard_by(radio)[("r4", "base")]
    assert times == [10.01, 11.01]
    assert silence_before(times, 40.0, 0.0) > 28.0, "r4 has been silent since 11 s, whatever the rogue replays"


def test_each_receiver_counts_its_own_newest() -> None:
    radio = [_copy(10.0, 5, receiver="r1"), _copy(12.0, 5, receiver="r2"), _copy(13.0, 7, receiver="r1")]
    got = heard_by(radio)
    assert got[("r4", "r1")] == [10.01, 13.01] and got[("r4", "r2")] == [12.01]
