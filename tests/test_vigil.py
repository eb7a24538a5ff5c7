"""The plan-based rule for lost teammates (executive.vigil.Vigil), on a hand-driven clock."""

from __future__ import annotations

from executive.vigil import Vigil


def _vigil() -> Vigil:
    return Vigil("r1", ["base", "r1", "r2"], grace=2.0, lost_after=3.0, now=0.0)


def test_a_teammate_the_plan_does_not_expect_is_never_suspicious_however_long_it_is_silent() -> None:
    v = _vigil()
    v.expect({})
    verdict = v.judge(1e6)
    assert verdict.suspected == verdict.lost == []


def test_an_expected_teammate_is_suspect_after_the_grace_and_lost_after_lost_after_more() -> None:
    v = _vigil()
    v.expect({"r2": 10.0})  # the exchange with r2 began at 10 s; r2 was last heard at 0 s
    assert v.judge(11.9).suspected == []
    assert v.judge(12.0).suspected == ["r2"]
    assert v.judge(14.9).lost == []
    verdict = v.judge(15.0)
    assert verdict.lost == ["r2"] and "r2" not in v.suspects


def test_a_sign_of_life_clears_a_suspect_and_restarts_the_grace() -> None:
    v = _vigil()
    v.expect({"r2": 0.0})
    assert v.judge(2.5).suspected == ["r2"]
    v.heard("r2", 4.0)
    assert v.judge(4.5).cleared == ["r2"]
    assert v.judge(5.9).suspected == []
    assert v.judge(6.0).suspected == ["r2"]
    assert v.judge(9.0).lost == ["r2"]


def test_an_expectation_that_ends_clears_the_suspicion() -> None:
    v = _vigil()
    v.expect({"r2": 0.0, "base": 0.0})
    assert sorted(v.judge(2.0).suspected) == ["base", "r2"]
    v.expect({"base": 0.0})  # the plan no longer waits for r2 (say it moved on to the next step)
    verdict = v.judge(2.5)
    assert verdict.cleared == ["r2"] and verdict.lost == []
    assert v.judge(5.0).lost == ["base"]


def test_silence_counts_from_the_last_message_the_radio_forwarded() -> None:
    v = _vigil()
    v.heard("r2", 7.0)
    v.heard("r2", 5.0)  # an older copy arriving late does not turn the clock back
    assert v.silence("r2", 10.0) == 3.0
    assert v.silence("r9", 10.0) == float("inf")


def test_a_loss_put_off_once_gives_the_grace_and_lost_after_again() -> None:
    v = _vigil()
    v.expect({"r2": 0.0})
    assert v.judge(5.0).lost == ["r2"]
    v.expect({"r2": 0.0})
    assert v.defer("r2", 5.0) and not v.defer("r2", 5.0)
    assert v.judge(9.9).lost == []  # suspect again from 7 s (the grace), lost 3 s later
    assert v.judge(10.0).lost == ["r2"]
    v.new_cycle()
    assert v.defer("r2", 10.0)
