"""Whom a robot still counts on: signs of life that crossed the radio, judged against what the plan expects.

A robot judges a teammate only by what reaches it through the radio, the
simulated one in ``cavex run`` and the real one in a deployment: any message
the radio forwarded from it (plan, information, acknowledgement, position
report). Zenoh's liveliness tokens play no part: in ``cavex run`` they travel
outside the simulated radio (they would keep a radio-silent robot alive), and
on a real radio, where Zenoh runs over the same link, a token disappears
whenever a robot is out of range, which exploration brings about by design.

When contact is expected comes from the cycle plan
(:class:`~planner.schedule.CycleSchedule`). A robot expects a teammate while
it stands at a step of its plan whose exchange with that teammate is not done:
it waits for the teammate's message, or for the acknowledgement of one it
sent. That is its next planned exchange with whom the plan names: an explorer
is expected by its partners from its rejoin step on, the base station expects
each delivery at the step its relay brings it, a robot that is handed the
plan expects its courier. Everything else is never suspicious, however long
it lasts: a teammate out of range as planned, exploring, waiting for a plan,
or walking home. A robot waiting for the next cycle's plan expects nobody
either: the base station may plan cycles that do not reach it (it is parked
out of range as planned). Only after several cycles' worth of waiting does it
drive home on its own (:func:`plan_overdue`), in case its relay is gone. The
rule, written once by :class:`Vigil`:

* **suspect**: contact expected, and nothing heard from the teammate for the
  *grace* (``grace_steps`` plan steps plus ``grace_seconds``), counted from
  when the expectation began or from the last thing heard, whichever is later;
* **lost**: the suspicion lasted ``lost_after`` seconds more without a sign of life;
  once per cycle the loss is put off when the plan has the teammate exchange
  with another one silent to this robot for the grace too, or given up
  (:func:`held_by`: it may be waiting for that one out of range), by the
  grace and ``lost_after`` (the time it needs to give that one up), and at
  the base station, whose verdict the mission reports, by what it gives
  every survivor of a loss to come home (:func:`hold_up`), so that only the
  silent robot, not the partners it holds up, is given up;
* heard again, a suspect is cleared; a teammate given up that is heard again
  has **returned** (:func:`hear`);
* **stalled** (the base station only): heard, but the exchange the plan
  expected with it has not completed for the grace, ``lost_after`` and what a
  held-up teammate is given: the radio may carry one way only; it is given up
  like a silent one (:func:`stalls`).

Then (:meth:`~executive.robot.runtime.RobotRuntime.lose`) the robot gives up the
cycle, and says so in its position reports (``gave_up``, ``lost``): a
teammate that hears it gives up the same cycle, and takes the loss over if the
lost robot has been silent to it for ``lost_after`` seconds too, and longer
if a partner of its that may hold it up is given up too (its own evidence
wins: a robot out of its range as planned is not lost on another's word).
The base station plans the next cycle without the lost robots once every
survivor reports that it waits for a plan (:func:`settled`).
One that returns is taken back by the base station once it reports that it
waits for a plan at a location on the base station's map
(:meth:`~executive.robot.base_station.BaseStation.rejoin`); the next plan carries
it, and names it among those that owe the base station their data
(``deliver``): at the first step at which it holds the plan and the plans put
it in the base station's radio range, it hands its label over
(:func:`handover`).

The mission's last plan brings everyone home; at its last step each robot
standing at home hands the base station its label (:func:`check_ins`), and
the base station holds on until every one arrived. That is the base
station's last expected contact: a robot that never comes home is judged by
the same rule, before the base station ends the mission, and a survivor that
gave the last plan up is planned home again (those that checked in are done:
:func:`checked_in`). A robot that gave the last plan up and waits at home
with no word of the base station for as long as it waits for any plan ends
its own mission (:func:`home_after_last_plan`): the base station's is over.

The rules read values and return decisions. The runtime gives them a
:class:`Sight` (the plan and its step's exchange, the clock, whom it gave up,
the base station's :class:`Roster`) and the robot's :class:`Vigil` (when each
teammate was heard, who is suspect: the rule's own memory); they give back
:class:`Suspect`, :class:`Cleared`, :class:`Loss`, :class:`Returned` and
:class:`MissionOver` decisions, in the order the runtime acts on them
(:meth:`~executive.robot.runtime.RobotRuntime.act`). The base station's
planning asks :func:`first_step`, :func:`waiting_since`, :func:`settled` and
:func:`checked_in` with its team's reports. Nothing here writes the runtime.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

from executive.comm.messages import Message, PositionMessage
from executive.robot.suspicion import Cleared, Decision, Loss, MissionOver, Returned, Suspect, Verdict, Vigil
from planner.plan import Communication
from planner.problem import MASTER

if TYPE_CHECKING:  # and planner.check when a plan comes: a robot loads the cycle plan's models with the first plan
    from planner.schedule import CycleSchedule

__all__ = [
    "Cleared",
    "Decision",
    "Loss",
    "MissionOver",
    "PlanWait",
    "Report",
    "Returned",
    "Roster",
    "Sight",
    "Suspect",
    "Verdict",
    "Vigil",
    "check_ins",
    "checked_in",
    "expectations",
    "first_step",
    "handover",
    "hear",
    "held_by",
    "hold_up",
    "home_after_last_plan",
    "keep_watch",
    "partners",
    "plan_overdue",
    "settled",
    "stalls",
    "waiting_since",
]

log = logging.getLogger("cavex.robot")

Report = tuple[str, int | None, bool, float]
"""A teammate's last position report, as a robot keeps it: location, step, idle (waiting for a plan), when received."""


class PlanWait(Protocol):
    """The settings the rules read (:class:`~executive.robot.state.RobotConfig` is one)."""

    base_robot: str
    time_limit: float
    plan_wait_cycles: int
    plan_wait_steps: int
    step_seconds: float
    regroup_timeout: float


@dataclass(frozen=True)
class Roster:
    """The base station's count of its team, as the rules read it: whom it plans for, whom it gave up, its map."""

    team: tuple[str, ...]
    lost: frozenset[str]
    mapped: Callable[[], frozenset[str]]
    """The locations on its map (asked only when a rule needs them: it merges every fragment)."""


@dataclass(frozen=True)
class Sight:
    """What the rules read of a robot at one look, as values (:meth:`~executive.robot.runtime.RobotRuntime.sight`)."""

    robot: str
    is_base: bool
    settings: PlanWait
    now: float
    """The robot's clock at this look."""
    cycle: int
    schedule: CycleSchedule | None
    """The plan it follows (None: it waits for one)."""
    awaited: Mapping[str, float]
    """Whom its step's exchange waits for, each since when (empty: no exchange under way, or it is done)."""
    lost: frozenset[str]
    """The teammates it gave up."""
    regroup: bool
    mission_over: bool
    mission_ended: bool
    numbered: bool
    """Whether it began a first cycle (it has a courier): before that it waits for no plan."""
    longest_planning: float
    base_planning_at: float | None
    """When the base station last reported that it plans (waits for a plan)."""
    at_home: Callable[[], bool]
    """Whether it stands at home with no drive home of its own under way (asked only when a rule needs it)."""
    roster: Roster | None = None
    """The base station's count of its team (at the base station, once it knows its start)."""

    def after(self, loss: Loss) -> Sight:
        """What the robot looks like once it acted on ``loss``: those robots given up, the cycle with them."""
        return replace(self, lost=self.lost | loss.robots, regroup=True)


# ------------------------------------------------------------------ the runtime's side
def expectations(s: Sight) -> dict[str, float]:
    """Whom the robot's plan has it wait for now, each since when: the partners of its step's exchange not yet done."""
    if s.regroup or s.schedule is None:
        return {}
    return dict(s.awaited)


def keep_watch(s: Sight, v: Vigil) -> list[Decision]:
    """One look at the team (each turn of the host loop): suspicions, cleared ones, losses, in the order to act on them.

    Each later judgement sees the robot as the earlier decisions leave it (:meth:`Sight.after`).
    """
    now = s.now
    v.expect({r: since for r, since in expectations(s).items() if r not in s.lost})
    verdict = v.judge(now)
    out: list[Decision] = [Suspect(r, round(now - v.quiet_since(r), 2)) for r in verdict.suspected]
    out += [Cleared(r, heard=v.silence(r, now) < v.grace) for r in verdict.cleared]
    if s.schedule is not None and v.cycle != s.cycle:
        v.cycle = s.cycle
        v.new_cycle()
    for r in v.deferred & set(v.suspects):
        if not held_by(s, v, r):
            v.release(r, now)
    lost = [r for r in verdict.lost if not (held_by(s, v, r) and v.defer(r, now, hold_up(s, v, r)))]
    out += [Suspect(r, round(now - v.quiet_since(r), 2), deferred=True) for r in sorted(set(verdict.lost) - set(lost))]
    if lost:
        why = f"no sign of life over the radio for {v.grace + v.lost_after:g} s while the plan expected contact"
        out.append(loss := Loss(frozenset(lost), why))
        s = s.after(loss)
    stalled = stalls(s, v)
    if stalled:
        why = "heard, but the exchange the plan expected with it never completed (the radio may carry one way only)"
        out.append(loss := Loss(frozenset(stalled), why))
        s = s.after(loss)
    overdue = plan_overdue(s, v)
    if overdue is not None and home_after_last_plan(s):
        out.append(MissionOver(f"{overdue}, home after the mission's last plan: the base station's mission is over"))
    elif overdue is not None:
        out.append(Loss(frozenset(), overdue))
    return out


def partners(schedule: CycleSchedule | None, robot: str) -> set[str]:
    """Whom ``robot`` exchanges messages with in the cycle plan ``schedule`` (whom it may be waiting for)."""
    if schedule is None:
        return set()
    out: set[str] = set()
    for k in range(schedule.last + 1):
        for c in schedule.messages(k).communications:
            if robot in (c.sender, c.receiver):
                out |= {c.sender, c.receiver}
    return out - {robot}


def stalls(s: Sight, v: Vigil) -> set[str]:
    """The base station: the expected teammates it hears, but whose exchange with it has not completed for far too long.

    Signs of life prove a teammate's radio reaches the base station, not that
    the base station's reaches it: on a link that carries one way only (or
    drops the copies an exchange needs while reports pass), both would wait
    for ever, each hearing the other (bench/chaos.py seed 8: the base station
    re-sent a plan the radio never delivered, the robot waited for it, the
    mission hung). An exchange expected for the grace, ``lost_after`` and what
    a held-up teammate is given (:func:`hold_up`) is given up with the
    teammate, and the cycle with it; a robot that waits for a plan reports so
    and is taken back the way any robot given up is. Only the base station
    judges so: its reports end the cycle for whoever hears them, and a
    robot's wrong verdict would be taken over on its word.
    """
    if not s.is_base:
        return set()
    now = s.now
    return {r for r, since in v.expected.items()
            if r not in s.lost and v.silence(r, now) < v.grace and now - since >= v.grace + v.lost_after + hold_up(s, v, r)}


def held_by(s: Sight, v: Vigil, robot: str, lost: Iterable[str] = (), *, silent: bool = True,
            _seen: frozenset[str] = frozenset()) -> set[str]:
    """The teammates that may hold ``robot`` up, to the robot's knowledge: its partners in the plan given up, or silent.

    Given up by the robot or in ``lost`` (a report that names them), or, with
    ``silent``, silent to it for the grace: ``robot`` may be waiting for
    one of them at an exchange of its own, out of range, and then
    give it up and drive home. A partner held up in turn holds it up too
    (CI: r3 waited for r1, which waited for r2, killed; the base station heard
    r1 and gave r3 up while it was on its way home).
    """
    gone = set(s.lost) | set(lost)
    seen = _seen | {robot}  # a chain of waits never loops back: who waits for robot does not hold it up
    return {r for r in partners(s.schedule, robot) - seen - {s.robot}
            if r in gone or (silent and v.silence(r, s.now) >= v.grace)
            or held_by(s, v, r, lost, silent=silent, _seen=seen)}


def hold_up(s: Sight, v: Vigil, robot: str) -> float:
    """Seconds by which the robot puts off the loss of a teammate that a partner may hold up (:func:`held_by`).

    A robot gives it the grace and ``lost_after`` again: the time it needs to
    give that partner up, after which it leaves the exchange (a
    wrong verdict of a robot costs a cycle, and its teammates take it over only
    on evidence of their own). The base station, whose verdict is the
    mission's (``lost_data``), gives it what it gives every survivor of a loss
    to come home (``regroup_timeout``,
    :meth:`~executive.robot.planning.BasePlanning.regrouped`): a robot held up in
    its cycle may be a survivor the base station has not heard of yet, and
    its drive home takes what the world's pace makes of it (many seconds on
    a loaded machine). Once nobody holds it up, ``lost_after`` more (:meth:`Vigil.release`).
    """
    if s.is_base:
        return max(s.settings.regroup_timeout, v.grace + v.lost_after)
    return v.grace + v.lost_after


def plan_overdue(s: Sight, v: Vigil) -> str | None:
    """Why the robot gives up waiting for the next cycle's plan (None: it holds one, or may still wait).

    Waiting for a plan is never suspicious: the base station may plan cycles
    without a parked robot. But a robot whose relay is gone would wait for
    ever out of everyone's range; after ``plan_wait_cycles`` cycles' worth of
    waiting (each twice the longest planning of the plans it held, at most
    the planner's time limit, plus ``plan_wait_steps`` steps),
    the grace and ``lost_after`` more, it drives home, where the base station
    hears it. It names nobody lost: it cannot tell whose radio failed. The
    wait counts from the base station's last report that it plans (waits for
    a plan itself): a robot in its range hears those while it plans (however
    long that takes on a loaded machine), and has no reason to leave. Any
    other word of it is no reason to stay: following a plan, or regrouping
    after a cycle this robot finished without hearing of the loss, it does
    not plan this robot's next cycle, and may be waiting for this robot's
    report (bench/chaos.py seed 12: a rogue replayed the base station's
    messages to r1, parked out of range, which took them for a base station
    planning, waited on, and was given up at ``regroup_timeout``). After the mission's last
    plan the wait counts on during a drive home of its own, so that, home, the
    robot ends its mission once no word comes (:func:`home_after_last_plan`).
    """
    cfg, now = s.settings, s.now
    if s.schedule is not None or (s.regroup and not s.mission_over) or s.is_base or not s.numbered:
        v.plan_since = None
        return None
    if v.plan_since is None:
        v.plan_since = now
    planning = min(cfg.time_limit, 2 * s.longest_planning)  # what planning took so far, with a margin
    due = cfg.plan_wait_cycles * (planning + cfg.plan_wait_steps * cfg.step_seconds) + v.grace + v.lost_after
    # the base station is there, planning; home after the last plan, any word of it will do: it may count this robot
    # in or plan it home again whatever it does meanwhile (regroup after another loss, say)
    there = v.heard_at.get(cfg.base_robot) if home_after_last_plan(s) else s.base_planning_at
    since = max(v.plan_since, there if there is not None else v.plan_since)
    if now - since < due:
        return None
    v.plan_since = None
    return f"no plan for cycle {s.cycle} within {due:.3g} s of waiting"


def home_after_last_plan(s: Sight) -> bool:
    """Whether the robot waits for a plan at home after the mission's last plan: once its wait is overdue, its mission ends.

    A robot waits for a plan after the mission's last one only if it gave
    that plan up (a loss, or the base station silent at its check-in). It has
    driven home and offered the base station what it holds
    (:func:`~executive.robot.operations.handed_home`), and its reports say
    that it waits at home: a base station still up counts it home (its
    check-in arrived) or plans it home once more, a plan it takes. When its
    wait is overdue with no word of the base station all that while
    (:func:`plan_overdue`), the base station has ended its mission or is gone
    (bench/chaos.py seed 3: killed between its check-in and the checkpoint of
    the acknowledgement, the robot restarted after the base station had ended,
    and waited for ever). Nothing is left to wait for: it ends its own
    (:class:`MissionOver`).
    """
    return not s.is_base and s.mission_over and s.schedule is None and s.at_home()


def hear(s: Sight, v: Vigil, msg: Message) -> list[Returned | Loss]:
    """A fresh message the radio forwarded: a sign of life of its sender, maybe its return, maybe news of a loss."""
    v.heard(msg.sender, s.now)
    out: list[Returned | Loss] = []
    back = _returned(s, msg) if msg.sender in s.lost else None
    if back is not None:
        out.append(back)
        s = replace(s, lost=s.lost - {back.teammate})
    if isinstance(msg, PositionMessage) and msg.gave_up is not None and msg.gave_up == s.cycle and _this_plan(s, msg):
        silent = {r for r in msg.lost if r != s.robot and r not in s.lost and _taken_over(s, v, r, msg)}
        if silent:
            out.append(Loss(frozenset(silent), f"given up by {msg.sender}, and silent to {s.robot} for over {v.lost_after:g} s"))
        elif not s.regroup:
            out.append(Loss(frozenset(), f"{msg.sender} gave cycle {msg.gave_up} up"))
    return out


def _taken_over(s: Sight, v: Vigil, robot: str, msg: PositionMessage) -> bool:
    """Whether the robot takes over the loss of ``robot`` that ``msg``'s sender reports: silent to it too, long enough.

    For ``lost_after``; but a robot whose partner in the plan is given up too
    (by this robot, or in the same report: :func:`held_by`) may only have been
    held up by it, out of range as planned, and be driving home: it
    is taken over once its silence outlasts the time it needs for that
    (:func:`hold_up`). The report is one partner's view of a partner.
    """
    silence = v.silence(robot, s.now)
    if silence < v.lost_after:
        return False
    held = held_by(s, v, robot, msg.lost, silent=False) - {msg.sender}
    return not held or silence >= hold_up(s, v, robot)


def _this_plan(s: Sight, msg: PositionMessage) -> bool:
    """Whether a report of a cycle given up is about the plan the robot holds, not an earlier plan of the same number.

    A give-up of the plan held comes from a step of it; a report from before
    its start is about an earlier plan (a last plan made again takes the next
    number, :meth:`~executive.robot.base_station.BaseStation.next_cycle`, but a
    robot restored from its checkpoint may hold a plan of the number it had).
    """
    sch = s.schedule
    return sch is None or msg.step is None or msg.step >= sch.start


def _returned(s: Sight, msg: Message) -> Returned | None:
    """A teammate given up was heard again; the base station takes it back once it waits at a known location."""
    robot, roster = msg.sender, s.roster
    if roster is None:
        return Returned(robot)
    if not isinstance(msg, PositionMessage) or not msg.idle or robot not in roster.lost:
        return None  # judged when it reports waiting for a plan (it may still be driving home)
    if s.mission_ended:
        return None  # too late: the mission is over, and it stays lost (the launcher ends its process)
    if msg.location not in roster.mapped():
        log.warning("%s: %s is back but waits at %s, which is not on the map yet", s.robot, robot, msg.location)
        return None
    return Returned(robot, at=msg.location, step=msg.step)


def first_step(roster: Roster | None, reports: Mapping[str, Report], start: int) -> int:
    """The step at which the base station's next cycle may start: not before a teammate waiting for it stands.

    A robot that came back drove home on its own clock; its next plan must not
    start at a step before the one it waits at.
    """
    team = set(roster.team) if roster is not None else set()
    waiting = [step for r, (_at, step, idle, _when) in reports.items() if r in team and idle and step is not None]
    return max([start, *waiting])


def handover(schedule: CycleSchedule, robot: str, base: str) -> Communication | None:
    """The message by which a robot that came back hands the base station its label (None: not in this cycle).

    None as well when the plans bring its label to the base station anyway.
    Else it goes at the first cycle step at which the robot holds the plan (by the
    pre plan) and both plans put it in the base station's radio range, both
    ways (the acknowledgement comes back), neither exploring.
    """
    if robot in schedule.arrivals(base):
        return None  # the plan brings its label anyway (one delivery per label and cycle: the planned one)
    pre = schedule.cycle.pre
    if pre.plan is None or robot not in pre.plan.trajectories or base not in pre.plan.trajectories:
        return None
    from planner.check import holdings

    held = holdings(pre.problem, pre.plan)
    first = next((t for t, h in enumerate(held) if MASTER in h.get(robot, ())), None)
    if first is None:
        return None
    radio = pre.problem.network.communication
    for k in range(first, schedule.last + 1):
        if "exploration" in (schedule.activity(robot, k), schedule.activity(base, k)):
            continue
        a, b = schedule.position(robot, k), schedule.position(base, k)
        if a == b or (radio.has_edge(a, b) and radio.has_edge(b, a)):
            return Communication.model_validate({"t": k, "from": robot, "to": base, "info": robot})
    return None


def check_ins(schedule: CycleSchedule, base: str) -> list[Communication]:
    """The messages by which, at the last step of the mission's last plan, each robot at home hands ``base`` its label.

    None before the last plan (``schedule.final``). The base station waits for
    every one before it ends the mission, so the plan expects contact with
    every robot once more; a robot the plan leaves elsewhere (stranded), or
    does not hand ``m``, has none.
    """
    if not schedule.final:
        return []
    k = schedule.last
    home = schedule.position(base, k)
    pre = schedule.cycle.pre
    from planner.check import holdings

    held = holdings(pre.problem, pre.plan)[-1] if pre.plan is not None else {}
    return [
        Communication.model_validate({"t": k, "from": r, "to": base, "info": r})
        for r in schedule.robots
        if r != base and schedule.position(r, k) == home and MASTER in held.get(r, ())
    ]


def checked_in(schedule: CycleSchedule | None, base: str, arrived: Callable[[int, str, str], bool] | None) -> set[str]:
    """The robots whose check-in (:func:`check_ins`) of the last plan ``schedule`` reached ``base``.

    ``arrived(step, sender, label)`` says whether a message reached the base
    station (its courier's ledger; None before its first cycle).
    """
    if schedule is None or arrived is None or not schedule.final:
        return set()
    step = schedule.global_step(schedule.last)
    return {c.sender for c in check_ins(schedule, base) if arrived(step, c.sender, c.info)}


def waiting_since(roster: Roster, reports: Mapping[str, Report], since: float) -> dict[str, str]:
    """The base station: the teammates that reported, at ``since`` (monotonic) or later, waiting for a plan, and where.

    A robot that gave up waiting drove home on its own: the next plan starts
    it where it says it waits.
    """
    known = roster.mapped()
    out: dict[str, str] = {}
    for r in roster.team:
        at, _step, idle, when = reports.get(r, ("", None, False, float("-inf")))
        if idle and when >= since and at in known:
            out[r] = at
    return out


def settled(roster: Roster, reports: Mapping[str, Report], regroup_since: float | None) -> dict[str, str]:
    """The base station regrouping since ``regroup_since``: the survivors it need not wait for any more, each where it waits.

    Those that reported, since the cycle was given up, that they wait for a
    plan at a location of the base station's map (:func:`waiting_since`). A
    survivor that gave the cycle up reports once it is home; one parked out of
    range, or waiting at the end of the plan without having heard of the loss,
    drives home once its plan is overdue (:func:`plan_overdue`).
    """
    if regroup_since is None:
        return {}
    return waiting_since(roster, reports, regroup_since)
