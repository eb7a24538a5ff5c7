"""The error tree crosses process boundaries intact: a mission's error in a worker is the caller's error."""

from __future__ import annotations

import concurrent.futures
import pickle

import pytest

from cavex.errors import (
    CavexError,
    CheckpointError,
    FieldError,
    InfeasibleProblem,
    InvalidInput,
    InvalidPlan,
    MissingTask,
    UnknownOperation,
    UnknownRobot,
    Violation,
    WorldRefused,
)

ERRORS = [
    InvalidInput("scenario.json", [FieldError("robots", "must be >= 1 (got 0)")]),
    UnknownRobot("r9", ["r1", "r2"]),
    InvalidPlan([Violation(2, "r1 moves without m", t=3, robots=("r1",))]),
    InfeasibleProblem("cave20", 12, "no way home"),
    UnknownOperation("fly", "Task_1", ["drive", "sense"]),
    MissingTask("robot.bpmn", {"Task_2": "explore"}, ["explore", "report"]),
    CheckpointError("/tmp/r1.ckpt", "truncated"),
    WorldRefused("r2", "move", "not a neighbour"),
]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_every_error_pickles_as_itself(error: CavexError) -> None:
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error) and back.args == error.args
    assert vars(back) == vars(error)
    assert back.exit_code == error.exit_code


def _refuse(robots: int) -> None:
    raise InvalidInput("scenario.json", [FieldError("robots", f"must be >= 1 (got {robots})")])


def test_an_error_raised_in_a_worker_process_reaches_the_caller_with_its_fields() -> None:
    with concurrent.futures.ProcessPoolExecutor(1) as pool, pytest.raises(InvalidInput) as info:
        pool.submit(_refuse, 0).result()
    assert info.value.source == "scenario.json"
    assert info.value.errors == [FieldError("robots", "must be >= 1 (got 0)")]
