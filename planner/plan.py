"""The plan of spec section 2 (``cavex-plan/1``): trajectories plus a message schedule."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from cavex.errors import FieldError
from planner.validation import ID_PATTERN, Strict, raise_if

__all__ = ["SOLVER_STATUSES", "Communication", "Cost", "Plan", "SolverInfo", "settled_from"]

SOLVER_STATUSES = ("optimal", "time_limit", "feasible", "heuristic")


class Communication(Strict):
    """At step ``t`` robot ``from`` sends the information labelled ``info`` to robot ``to``."""

    t: int = Field(ge=0)
    sender: str = Field(alias="from", pattern=ID_PATTERN)
    receiver: str = Field(alias="to", pattern=ID_PATTERN)
    info: str = Field(pattern=ID_PATTERN)


class Cost(Strict):
    """What the plan costs: mobility plus communication."""

    mobility: float
    communication: float
    total: float


class SolverInfo(Strict):
    """How the plan was found: solver, status, seconds and the relative MIP gap."""

    name: str
    status: str
    seconds: float = Field(ge=0)
    gap: float | None = None


class Plan(Strict):
    """Trajectories (T + 1 positions per robot) and communications; see spec section 2."""

    format: Literal["cavex-plan/1"]
    problem: str = ""
    horizon: int = Field(ge=0)
    trajectories: dict[str, list[str]]
    communications: list[Communication] = Field(default_factory=list)
    cost: Cost
    reward: float
    objective: float
    solver: SolverInfo | None = None
    leaders: dict[str, dict[str, str]] | None = None

    @model_validator(mode="after")
    def _check(self) -> Plan:
        errors: list[FieldError] = []
        for rid, traj in self.trajectories.items():
            if len(traj) != self.horizon + 1:
                errors.append(
                    FieldError(
                        f"trajectories.{rid}", f"has {len(traj)} positions, horizon {self.horizon} needs {self.horizon + 1}"
                    )
                )
        for i, c in enumerate(self.communications):
            if c.t > self.horizon:
                errors.append(FieldError(f"communications[{i}].t", f"t={c.t} is after the horizon {self.horizon}"))
        if self.leaders is not None:
            for key in self.leaders:
                if not key.isdigit():
                    errors.append(FieldError(f"leaders.{key}", "keys must be time steps (whole numbers)"))
        raise_if(errors)
        return self

    def at(self, rid: str, t: int) -> str:
        """Position of robot ``rid`` at time ``t``."""
        return self.trajectories[rid][t]

    def message_counts(self) -> tuple[int, int]:
        """(ExtCom, IntCom): messages across communication edges, and between robots at one location."""
        ext = internal = 0
        for c in self.communications:
            if self.trajectories[c.sender][c.t] == self.trajectories[c.receiver][c.t]:
                internal += 1
            else:
                ext += 1
        return ext, internal

    def dump(self) -> dict[str, Any]:
        """The plan as the JSON object of spec section 2."""
        return self.model_dump(by_alias=True, exclude_none=True, mode="json")


def settled_from(path: list[str]) -> int:
    """The step of a trajectory from which it stays where it ends (0 for a robot that never leaves its end)."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == path[-1]:
        t -= 1
    return t
