"""What every robot does at every mission step, and the idle share: one definition for every policy.

A robot's step ``t`` is the interval from mission step ``t`` to ``t + 1``;
a mission of ``T`` steps gives each mobile robot ``T`` of them. Each gets
exactly one of :data:`ACTIVITIES`, the first that applies:

``home``
    at the base from its last arrival there to the mission's end: done;
``exploring``
    inside its Algorithm 1 walk, from the start of its exploration window
    until the walk is back at the frontier for good (a plan-less baseline's
    robot: a move towards a frontier it has claimed);
``moving``
    any other move;
``communicating``
    it stays, and sends or receives a message at that step;
``waiting for a plan``
    it stays, without the plan ``m`` it is to follow (the plan has not
    reached it yet; planning time too, where the mission clock counts it);
``waiting at a meeting``
    it stays for any other reason: for a plan step, a rejoin, a rendezvous.

The two ``waiting`` ones are :data:`IDLE`. The **idle share**
(:func:`idle_share`) is the idle robot-steps over all robot-steps from step
0 to the mission's end (the last step of its trace: every robot home, or the
mission stopped), so a robot already home for good counts as ``home``, not
as waiting. ``cavex timeline`` draws these rows and ``bench/mission.py``
reports the share, both from this module.

In an event log the activity is one ``activity`` event per robot,
``{"t": T, "event": "activity", "robot": "r1", "spans": [[start, end, kind], ...]}``
(:func:`activity_events`), the spans half-open and covering ``0 .. T``.

**On the mission clock.** Steps count moves; the team also waits for every
plan while it is solved (the mission clock of ``data_seconds`` and
``mission_seconds``). :func:`on_clock` turns step runs into seconds, each step
``step_seconds`` long, with each plan's solve time inserted where the plan
was made as ``waiting for a plan`` for every robot not yet home; the log's
``clock`` event (``step_seconds`` and ``waits``: ``[step, seconds]`` pairs)
holds what it needs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "ACTIVITIES",
    "IDLE",
    "Activity",
    "Spans",
    "activity_events",
    "classify",
    "clock_event",
    "durations",
    "idle_share",
    "on_clock",
    "read_activity",
    "runs_idle_share",
    "spans",
    "tally",
]

ACTIVITIES: tuple[str, ...] = (
    "moving", "exploring", "waiting for a plan", "waiting at a meeting", "communicating", "home",
)
"""Every activity, in the timeline's legend order."""

IDLE: frozenset[str] = frozenset({"waiting for a plan", "waiting at a meeting"})
"""The activities that count as idle."""

Activity = dict[str, list[str]]
"""Robot -> its activity at each step ``0 .. T - 1``."""


def classify(
    positions: Mapping[str, Sequence[str]],
    base: str,
    robots: Iterable[str],
    *,
    exploring: Iterable[tuple[str, int]] = (),
    awaiting: Iterable[tuple[str, int]] = (),
    talking: Iterable[tuple[str, int]] = (),
) -> Activity:
    """Each robot's activity per step (module docstring) from its positions and the steps it explored, awaited, talked.

    ``positions[r][t]`` is where ``r`` stands at mission step ``t``;
    ``exploring``, ``awaiting`` and ``talking`` are ``(robot, step)`` pairs.
    """
    explore, wait, talk = set(exploring), set(awaiting), set(talking)
    out: Activity = {}
    for r in robots:
        path = positions[r]
        steps = len(path) - 1
        home = steps
        while home > 0 and path[home] == base and path[home - 1] == base:
            home -= 1
        if path[home] != base:
            home = steps
        labels = []
        for t in range(steps):
            if t >= home:
                labels.append("home")
            elif (r, t) in explore:
                labels.append("exploring")
            elif path[t] != path[t + 1]:
                labels.append("moving")
            elif (r, t) in talk:
                labels.append("communicating")
            elif (r, t) in wait:
                labels.append("waiting for a plan")
            else:
                labels.append("waiting at a meeting")
        out[r] = labels
    return out


def tally(activity: Mapping[str, Sequence[str]]) -> Counter[str]:
    """Robot-steps per activity, over every robot."""
    return Counter(a for labels in activity.values() for a in labels)


Spans = dict[str, list[tuple[float, float, str]]]
"""Robot -> its activity as half-open runs ``(start, end, activity)``: mission steps, or seconds of a log folder."""


def durations(runs: Mapping[str, Sequence[tuple[float, float, str]]]) -> dict[str, float]:
    """Time (robot-steps, or robot-seconds) per activity, over every robot; every activity listed, in legend order."""
    out = dict.fromkeys(ACTIVITIES, 0.0)
    for rows in runs.values():
        for start, end, a in rows:
            out[a] += end - start
    return out


def runs_idle_share(runs: Mapping[str, Sequence[tuple[float, float, str]]]) -> float:
    """The idle share (module docstring): time in :data:`IDLE` over all robot time until the mission's end (0 without any)."""
    times = durations(runs)
    total = sum(times.values())
    return sum(times[a] for a in IDLE) / total if total else 0.0


def idle_share(activity: Mapping[str, Sequence[str]]) -> float:
    """The idle share of an activity per step (:func:`runs_idle_share` of its :func:`spans`)."""
    return runs_idle_share({r: [(float(a), float(b), k) for a, b, k in spans(labels)] for r, labels in activity.items()})


def spans(labels: Sequence[str]) -> list[tuple[int, int, str]]:
    """Runs of one activity: ``(start, end, activity)``, half-open, in order."""
    out: list[tuple[int, int, str]] = []
    for t, a in enumerate(labels):
        if out and out[-1][2] == a:
            out[-1] = (out[-1][0], t + 1, a)
        else:
            out.append((t, t + 1, a))
    return out


def activity_events(activity: Mapping[str, Sequence[str]]) -> list[dict[str, Any]]:
    """The ``activity`` events of an event log, one per robot (module docstring)."""
    return [
        {"t": len(labels), "event": "activity", "robot": r, "spans": [list(s) for s in spans(labels)]}
        for r, labels in activity.items()
    ]


def read_activity(events: Iterable[Mapping[str, Any]], where: str = "events") -> Activity:
    """The activity of an event log's ``activity`` events; :class:`InvalidInput` names a malformed one."""
    from cavex.errors import FieldError, InvalidInput

    out: Activity = {}
    errors = []
    for i, e in enumerate(events):
        if e.get("event") != "activity":
            continue
        robot, got = e.get("robot"), e.get("spans")
        labels: list[str] = []
        if not isinstance(robot, str) or not isinstance(got, list):
            errors.append(FieldError(f"line {i + 1}", "an activity event needs a robot and a list of spans"))
            continue
        for j, s in enumerate(got):
            ok = (isinstance(s, list) and len(s) == 3 and isinstance(s[0], int) and isinstance(s[1], int)
                  and s[0] == len(labels) and s[1] > s[0] and s[2] in ACTIVITIES)
            if not ok:
                errors.append(FieldError(f"line {i + 1}.spans[{j}]",
                                         f"expected [start, end, activity] continuing at step {len(labels)}, got {s!r}"))
                break
            labels += [s[2]] * (s[1] - s[0])
        out[robot] = labels
    if errors:
        raise InvalidInput(where, errors)
    return out


def on_clock(activity: Mapping[str, Sequence[str]], step_seconds: float,
             waits: Iterable[tuple[int, float]]) -> Spans:
    """Each robot's runs in seconds of the mission clock: steps of ``step_seconds``, plans waited for inserted.

    ``waits`` are ``(step, seconds)``: at the start of mission step ``step`` the
    team waited ``seconds`` for a plan (a robot already home stays ``home``).
    """
    at: dict[int, float] = {}
    for step, seconds in waits:
        at[step] = at.get(step, 0.0) + seconds
    return {r: _clocked(labels, step_seconds, at) for r, labels in activity.items()}


def _clocked(labels: Sequence[str], step_seconds: float, at: Mapping[int, float]) -> list[tuple[float, float, str]]:
    runs: list[tuple[float, float, str]] = []
    now = 0.0
    for t, kind in enumerate(labels):
        for length, what in ((at.get(t, 0.0), "home" if kind == "home" else "waiting for a plan"), (step_seconds, kind)):
            if length <= 0:
                continue
            if runs and runs[-1][2] == what:
                runs[-1] = (runs[-1][0], now + length, what)
            else:
                runs.append((now, now + length, what))
            now += length
    last = sum(seconds for t, seconds in at.items() if t >= len(labels))  # a plan solved after the last step (the homing)
    if last > 0 and labels:
        what = "home" if labels[-1] == "home" else "waiting for a plan"
        if runs and runs[-1][2] == what:
            runs[-1] = (runs[-1][0], now + last, what)
        else:
            runs.append((now, now + last, what))
    return runs


def clock_event(t: int, step_seconds: float, waits: Iterable[tuple[int, float]]) -> dict[str, Any]:
    """The event log's ``clock`` event (module docstring)."""
    return {"t": t, "event": "clock", "step_seconds": step_seconds, "waits": [[s, round(w, 4)] for s, w in waits]}
