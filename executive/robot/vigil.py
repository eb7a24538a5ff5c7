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
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, Protocol

from executive.comm.messages import Message, PositionMessage
from executive.robot.suspicion import Loss, MissionOver, Verdict, Vigil
from planner.plan import Communication
from planner.problem import MASTER

if TYPE_CHECKING:  # and planner.check when a plan comes: a robot loads the cycle plan's models with the first plan
    from executive.comm.protocol import Courier
    from executive.robot.base_station import BaseStation
    from planner.schedule import CycleSchedule

__all__ = [
    "Loss",
    "MissionOver",
    "PlanWait",
    "Verdict",
    "Vigil",
    "Watcher",
    "check_ins",
    "checked_in",
    "expectations",
    "finish",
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


class PlanWait(Protocol):
    """How long a robot waits for a plan (:func:`plan_overdue`): the settings it reads."""

    base_robot: str
    time_limit: float
    plan_wait_cycles: int
    plan_wait_steps: int
    step_seconds: float
    regroup_timeout: float


class Watcher(Protocol):
    """What vigil's rules below read of a robot's runtime, and what they ask of it: log (losses are :class:`Loss` decisions).

    :class:`~executive.robot.runtime.RobotRuntime` is one; written as a protocol, vigil needs no import of it.
    The courier and the station are the runtime's components' (read-only here).
    """

    robot: str
    is_base: bool
    clock: Callable[[], float]
    vigil: Vigil
    cycle: int
    k: int
    schedule: CycleSchedule | None
    lost: set[str]
    mission_over: bool
    mission_ended: bool
    home_location: str | None
    regroup: bool
    regroup_since: float | None
    longest_planning: float
    reports: dict[str, tuple[str, int | None, bool, float]]
    base_planning_at: float | None

    @property
    def courier(self) -> Courier | None: ...

    @property
    def station(self) -> BaseStation | None: ...

    @property
    def config(self) -> PlanWait: ...

    def event(self, kind: str, **fields: Any) -> None: ...

    def here(self) -> str: ...

    def walking_home(self) -> bool: ...


# ------------------------------------------------------------------ the runtime's side
def expectations(rt: Watcher) -> dict[str, float]:
    """Whom ``rt``'s plan has it wait for now, each since when: the partners of its step's exchange not yet done."""
    ex = rt.courier.current if rt.courier is not None else None
    if rt.regroup or rt.schedule is None or ex is None or ex.done:
        return {}
    return {r: ex.started_at for r in ex.awaited()}


def keep_watch(rt: Watcher) -> Iterator[Loss | MissionOver]:
    """One look at the team (each turn of the host loop, under the runtime's lock): log suspicions, decide losses.

    A generator: the caller acts on each :class:`Loss` (or :class:`MissionOver`) before the next is judged.
    """
    v = rt.vigil
    now = rt.clock()
    v.expect({r: since for r, since in expectations(rt).items() if r not in rt.lost})
    verdict = v.judge(now)
    for r in verdict.suspected:
        rt.event("suspect", teammate=r, cycle=rt.cycle, k=rt.k, silent=round(now - v.quiet_since(r), 2))
    for r in verdict.cleared:
        rt.event("suspicion_cleared", teammate=r, cycle=rt.cycle, k=rt.k, heard=v.silence(r, now) < v.grace)
    if rt.schedule is not None and v.cycle != rt.cycle:
        v.cycle = rt.cycle
        v.new_cycle()
    for r in v.deferred & set(v.suspects):
        if not held_by(rt, r, now):
            v.release(r, now)
    lost = [r for r in verdict.lost if not (held_by(rt, r, now) and v.defer(r, now, hold_up(rt, r)))]
    for r in sorted(set(verdict.lost) - set(lost)):
        rt.event("suspect", teammate=r, cycle=rt.cycle, k=rt.k, silent=round(now - v.quiet_since(r), 2), deferred=True)
    if lost:
        why = f"no sign of life over the radio for {v.grace + v.lost_after:g} s while the plan expected contact"
        yield Loss(frozenset(lost), why)
    stalled = stalls(rt, now)
    if stalled:
        yield Loss(frozenset(stalled),
                   "heard, but the exchange the plan expected with it never completed (the radio may carry one way only)")
    overdue = plan_overdue(rt, now)
    if overdue is not None and home_after_last_plan(rt):
        yield MissionOver(f"{overdue}, home after the mission's last plan: the base station's mission is over")
    elif overdue is not None:
        yield Loss(frozenset(), overdue)


def partners(rt: Watcher, robot: str) -> set[str]:
    """Whom ``robot`` exchanges messages with in ``rt``'s current cycle plan (whom it may be waiting for)."""
    sch = rt.schedule
    if sch is None:
        return set()
    out: set[str] = set()
    for k in range(sch.last + 1):
        for c in sch.messages(k).communications:
            if robot in (c.sender, c.receiver):
                out |= {c.sender, c.receiver}
    return out - {robot}


def stalls(rt: Watcher, now: float) -> set[str]:
    """Base station ``rt``: the expected teammates it hears, but whose exchange with it has not completed for far too long.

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
    v = rt.vigil
    if not rt.is_base:
        return set()
    return {r for r, since in v.expected.items()
            if r not in rt.lost and v.silence(r, now) < v.grace and now - since >= v.grace + v.lost_after + hold_up(rt, r)}


def held_by(rt: Watcher, robot: str, now: float, lost: Iterable[str] = (), *, silent: bool = True,
            _seen: frozenset[str] = frozenset()) -> set[str]:
    """The teammates that may hold ``robot`` up, to ``rt``'s knowledge: its partners in the plan given up, or silent.

    Given up by ``rt`` or in ``lost`` (a report that names them), or, with
    ``silent``, silent to ``rt`` for the grace: ``robot`` may be waiting for
    one of them at an exchange of its own, out of ``rt``'s range, and then
    give it up and drive home. A partner held up in turn holds it up too
    (CI: r3 waited for r1, which waited for r2, killed; the base station heard
    r1 and gave r3 up while it was on its way home).
    """
    v = rt.vigil
    gone = set(rt.lost) | set(lost)
    seen = _seen | {robot}  # a chain of waits never loops back: who waits for robot does not hold it up
    return {r for r in partners(rt, robot) - seen - {rt.robot}
            if r in gone or (silent and v.silence(r, now) >= v.grace) or held_by(rt, r, now, lost, silent=silent, _seen=seen)}


def hold_up(rt: Watcher, robot: str) -> float:
    """Seconds by which ``rt`` puts off the loss of a teammate that a partner may hold up (:func:`held_by`).

    A robot gives it the grace and ``lost_after`` again: the time it needs to
    give that partner up, after which it leaves the exchange with ``rt`` (a
    wrong verdict of a robot costs a cycle, and its teammates take it over only
    on evidence of their own). The base station, whose verdict is the
    mission's (``lost_data``), gives it what it gives every survivor of a loss
    to come home (``regroup_timeout``,
    :meth:`~executive.robot.planning.BasePlanning.regrouped`): a robot held up in
    its cycle may be a survivor the base station has not heard of yet, and
    its drive home takes what the world's pace makes of it (many seconds on
    a loaded machine). Once nobody holds it up, ``lost_after`` more (:meth:`Vigil.release`).
    """
    v = rt.vigil
    if rt.is_base:
        return max(rt.config.regroup_timeout, v.grace + v.lost_after)
    return v.grace + v.lost_after


def plan_overdue(rt: Watcher, now: float) -> str | None:
    """Why ``rt`` gives up waiting for the next cycle's plan (None: it holds one, or may still wait).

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
    v, cfg = rt.vigil, rt.config
    if rt.schedule is not None or (rt.regroup and not rt.mission_over) or rt.is_base or rt.courier is None:
        v.plan_since = None
        return None
    if v.plan_since is None:
        v.plan_since = now
    planning = min(cfg.time_limit, 2 * rt.longest_planning)  # what planning took so far, with a margin
    due = cfg.plan_wait_cycles * (planning + cfg.plan_wait_steps * cfg.step_seconds) + v.grace + v.lost_after
    # the base station is there, planning; home after the last plan, any word of it will do: it may count this robot
    # in or plan it home again whatever it does meanwhile (regroup after another loss, say)
    there = v.heard_at.get(cfg.base_robot) if home_after_last_plan(rt) else rt.base_planning_at
    since = max(v.plan_since, there if there is not None else v.plan_since)
    if now - since < due:
        return None
    v.plan_since = None
    return f"no plan for cycle {rt.cycle} within {due:.3g} s of waiting"


def home_after_last_plan(rt: Watcher) -> bool:
    """Whether ``rt`` waits for a plan at home after the mission's last plan: once its wait is overdue, its mission ends.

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
    home = rt.home_location
    return (not rt.is_base and rt.mission_over and rt.schedule is None and home is not None and rt.here() == home
            and not rt.walking_home())


def hear(rt: Watcher, msg: Message) -> Iterator[Loss]:
    """A message the radio forwarded (under the runtime's lock): a sign of life of its sender, maybe news of a loss.

    A generator: the caller acts on the :class:`Loss` it may yield.
    """
    now = rt.clock()
    rt.vigil.heard(msg.sender, now)
    if msg.sender in rt.lost:
        _returned(rt, msg)
    if isinstance(msg, PositionMessage) and msg.gave_up is not None and msg.gave_up == rt.cycle and _this_plan(rt, msg):
        silent = {r for r in msg.lost if r != rt.robot and r not in rt.lost and _taken_over(rt, r, msg, now)}
        if silent:
            why = f"given up by {msg.sender}, and silent to {rt.robot} for over {rt.vigil.lost_after:g} s"
            yield Loss(frozenset(silent), why)
        elif not rt.regroup:
            yield Loss(frozenset(), f"{msg.sender} gave cycle {msg.gave_up} up")


def _taken_over(rt: Watcher, robot: str, msg: PositionMessage, now: float) -> bool:
    """Whether ``rt`` takes over the loss of ``robot`` that ``msg``'s sender reports: silent to ``rt`` too, long enough.

    For ``lost_after``; but a robot whose partner in the plan is given up too
    (by ``rt``, or in the same report: :func:`held_by`) may only have been
    held up by it, out of ``rt``'s range as planned, and be driving home: it
    is taken over once its silence outlasts the time it needs for that
    (:func:`hold_up`). The report is one partner's view of a partner.
    """
    silence = rt.vigil.silence(robot, now)
    if silence < rt.vigil.lost_after:
        return False
    held = held_by(rt, robot, now, msg.lost, silent=False) - {msg.sender}
    return not held or silence >= hold_up(rt, robot)


def _this_plan(rt: Watcher, msg: PositionMessage) -> bool:
    """Whether a report of a cycle given up is about the plan ``rt`` holds, not an earlier plan of the same number.

    A give-up of the plan held comes from a step of it; a report from before
    its start is about an earlier plan (a last plan made again takes the next
    number, :meth:`~executive.robot.base_station.BaseStation.next_cycle`, but a
    robot restored from its checkpoint may hold a plan of the number it had).
    """
    sch = rt.schedule
    return sch is None or msg.step is None or msg.step >= sch.start


def _returned(rt: Watcher, msg: Message) -> None:
    """A teammate given up was heard again; the base station takes it back once it waits at a known location."""
    robot = msg.sender
    station = rt.station
    if station is None:
        rt.lost.discard(robot)
        rt.event("returned", teammate=robot, cycle=rt.cycle)
        return
    if not isinstance(msg, PositionMessage) or not msg.idle or robot not in station.lost:
        return  # judged when it reports waiting for a plan (it may still be driving home)
    if rt.mission_ended:
        return  # too late: the mission is over, and it stays lost (the launcher ends its process)
    if msg.location not in station.known()[0].ids:
        log.warning("%s: %s is back but waits at %s, which is not on the map yet", rt.robot, robot, msg.location)
        return
    rt.lost.discard(robot)
    station.rejoin(robot, msg.location)
    rt.event("rejoined", teammate=robot, at=msg.location, step=msg.step, cycle=rt.cycle)
    log.warning("%s: robot %s is back at %s; the next plans count on it again", rt.robot, robot, msg.location)


def first_step(rt: Watcher, start: int) -> int:
    """The step at which the base station's next cycle may start: not before a teammate waiting for it stands.

    A robot that came back drove home on its own clock; its next plan must not
    start at a step before the one it waits at.
    """
    station = rt.station
    team = set(station.team) if station is not None else set()
    waiting = [step for r, (_at, step, idle, _when) in rt.reports.items() if r in team and idle and step is not None]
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


def checked_in(rt: Watcher) -> set[str]:
    """The robots whose check-in (:func:`check_ins`) of the current last plan reached the base station ``rt``."""
    sch = rt.schedule
    if sch is None or rt.courier is None or not sch.final:
        return set()
    step = sch.global_step(sch.last)
    return {c.sender for c in check_ins(sch, rt.robot) if rt.courier.ledger.arrived(step, c.sender, c.info)}


def finish(rt: Watcher) -> bool:
    """The base station ``rt`` at the end of a last plan given up: whether nobody is left to plan home.

    The robots that checked in are done (their processes end); the base
    station plans the others home once more (:meth:`~executive.robot.base_station.BaseStation.finish`).
    """
    station = rt.station
    assert station is not None
    done = checked_in(rt)
    station.finish(done)
    if done:
        rt.event("checked_in", robots=sorted(done), cycle=rt.cycle)
    return not station.team


def waiting_since(rt: Watcher, since: float) -> dict[str, str]:
    """Base station ``rt``: the teammates that reported, at ``since`` (monotonic) or later, waiting for a plan, and where.

    A robot that gave up waiting drove home on its own: the next plan starts
    it where it says it waits.
    """
    station = rt.station
    assert station is not None
    known = station.known()[0].ids
    out: dict[str, str] = {}
    for r in station.team:
        at, _step, idle, when = rt.reports.get(r, ("", None, False, float("-inf")))
        if idle and when >= since and at in known:
            out[r] = at
    return out


def settled(rt: Watcher) -> dict[str, str]:
    """Base station ``rt`` regrouping: the survivors it need not wait for any more, each where it waits.

    Those that reported, since the cycle was given up, that they wait for a
    plan at a location of the base station's map (:func:`waiting_since`). A
    survivor that gave the cycle up reports once it is home; one parked out of
    range, or waiting at the end of the plan without having heard of the loss,
    drives home once its plan is overdue (:func:`plan_overdue`).
    """
    if rt.regroup_since is None:
        return {}
    return waiting_since(rt, rt.regroup_since)
