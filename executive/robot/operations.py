"""The mission's operations: what each service task of ``bpmn/robot.bpmn`` does.

:data:`OPERATIONS` binds the diagram's service tasks to handlers, each of which
receives the robot's runtime as a :class:`~executive.robot.context.MissionContext`
(what these operations use of it; a user's own operations get a
:class:`~executive.robot.context.TaskContext`):

=====================  ===================================================================
``is_leader``          the base station plans (OK); every other robot waits (EBE)
``plan_cycle``         COPS: merge the map, plan the next cycle (or bring everyone home)
``wait_for_plan``      Pending until the cycle's plan (``m``) arrives; join at that step
``should_explore``     OK at the step after a robot reached its frontier, else EBE
``communicate``        Pending until the step's messages are sent, acknowledged, received
``transition``         Pending while the robot drives this step's mobility edge
``plan_finished``      OK after the cycle's last step, else EBE (next step)
``explore``            Pending: Algorithm 1 beyond the frontier, until the timer or budget
                       (a homeward walk's timer is 0 s: its end, not a clock, ends it)
``return_to_frontier`` Pending: drive back to the frontier over known locations
``store_information``  Pending for the whole mission (the background information store)
=====================  ===================================================================

A Pending task is completed by :class:`~executive.robot.host.RobotHost` once its
condition holds. Register your own operations in a :class:`Registry` of
your own (see the README); these are the ones the mission needs.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from executive.robot.context import MissionContext
from executive.robot.jobs import ExplorationJob
from executive.workflow.registry import BpmnError, Pending, Registry
from planner.plan import Communication
from planner.problem import MASTER

if TYPE_CHECKING:
    from executive.workflow.engine import RobotEngine

__all__ = ["OPERATIONS", "check_diagram", "follow_or_give_up", "handed_home", "mission_registry", "off_plan"]

OPERATIONS = Registry()


@OPERATIONS.operation()
def store_information(ctx: MissionContext) -> Pending:
    """The background information store: runs beside the whole mission."""
    return Pending(kind="storage")


@OPERATIONS.operation()
def is_leader(ctx: MissionContext, cycle: int) -> dict[str, Any]:
    """The base station leads (plans); every other robot returns EBE and waits for the plan."""
    with ctx.lock:
        ctx.new_cycle(cycle + 1, ctx.next_start)
    if not ctx.is_base:
        raise BpmnError("NOT_LEADER", f"{ctx.robot} waits for the plan of cycle {cycle + 1}")
    return {"cycle": cycle + 1}


@OPERATIONS.operation("plan_cycle")
def cops(ctx: MissionContext, cycle: int) -> dict[str, Any]:
    """COPS: plan the cycle at the base station; the base station holds m from now on."""
    payload = ctx.planning.plan()
    with ctx.lock:
        assert ctx.store is not None
        ctx.store.add(MASTER, payload, source=ctx.robot, step=ctx.next_start)
        ctx.adopt(payload)
        ctx.k = 0
    return {"cycle": cycle, "step": 0, "mission_over": ctx.mission_over}


@OPERATIONS.operation()
def wait_for_plan(ctx: MissionContext, cycle: int) -> Pending:
    """A robot without m stays idle (and keeps answering) until the plan reaches it."""
    return Pending(kind="plan", cycle=cycle)


@OPERATIONS.operation()
def should_explore(ctx: MissionContext, step: int) -> dict[str, Any]:
    """OK (explore) at the step after the robot reached its frontier; EBE otherwise."""
    sch = ctx.schedule
    a = sch.cycle.explorer(ctx.robot) if sch is not None and not ctx.regroup else None
    walked = sch is not None and ctx.robot in sch.walks  # a homeward walk of one step rejoins where it began
    if a is None or a.steps <= 0 or ctx.k != a.start + 1 or ctx.driver.explorer is not None or walked:
        raise BpmnError("NOT_EXPLORING", f"{ctx.robot} follows the plan at step {ctx.k}")
    # out and back within the budget, one move per step from the step at which it stands at the frontier
    # (that step's messages are behind it), so it stands at its frontier again when post-exploration starts
    assert sch is not None
    job = ExplorationJob(frontier=a.frontier, index=a.index, budget=a.steps, start_step=sch.global_step(a.start))
    ctx.driver.start_exploring(job)
    # The Exploration Timer lasts the budget's nominal time; when it ends the exploration action, the
    # walk (which keeps to its budget and ends at the frontier) finishes during Transit to Return Node.
    # A homeward walk ends when it is done, not when a timer fires: its timer ends the action at once, and
    # Transit to Return Node waits for the walk (a timer of the budget's length would hold a walk that is done).
    seconds = 0.0 if sch.homeward else a.steps * ctx.config.step_seconds
    return {"exploration_timer": f"PT{seconds:.3f}S", "step": ctx.k}


@OPERATIONS.operation()
def explore(ctx: MissionContext, step: int) -> Pending:
    """Algorithm 1 beyond the frontier, until the Exploration Timer or the budget ends it."""
    return Pending(kind="explore")


@OPERATIONS.operation()
def return_to_frontier(ctx: MissionContext, step: int) -> Pending:
    """Transit to Return Node: drive back to the frontier over known locations."""
    return Pending(kind="return")


def off_plan(ctx: MissionContext) -> str | None:
    """Why ``ctx`` cannot follow its cycle plan from where it stands (None: it can, or it checked already).

    Checked once per cycle plan, at the first step the robot acts on it. The
    base station plans each robot from where it last reported it waits; a
    robot that drove off on its own since (home, after giving up waiting for
    a plan) may be handed a plan that starts it where it no longer is. It
    must not try the plan's moves from elsewhere (a move that is no passage
    fails the robot). It waits for a drive of its own to end before it looks.
    """
    sch = ctx.schedule
    if ctx.is_base or sch is None or ctx.start_checked == (ctx.cycle, sch.start):
        return None
    ctx.start_checked = (ctx.cycle, sch.start)
    walk = ctx.driver.home_walk
    if walk is not None and walk.is_alive():
        walk.join(timeout=60.0)  # one hop at most: the walk ends once a plan is held
    here, planned = ctx.body.position(), sch.position(ctx.robot, ctx.k)
    if here in (planned, sch.move(ctx.robot, ctx.k)):  # a robot restarted mid-move stands where the move took it
        return None
    ctx.event("off_plan", cycle=ctx.cycle, k=ctx.k, at=here, planned=planned)
    return f"the plan of cycle {ctx.cycle} starts {ctx.robot} at {planned}, but it stands at {here}"


def follow_or_give_up(ctx: MissionContext) -> None:
    """Give the cycle up when the plan starts the robot elsewhere (:func:`off_plan`): it says so, and drives home.

    Its position reports name the cycle given up; teammates that hear them give
    it up too, and the base station plans the next cycle from where each
    robot reports it waits.
    """
    if ctx.regroup:
        return
    why = off_plan(ctx)
    if why is not None:
        ctx.lose(set(), why)


@OPERATIONS.operation()
def communicate(ctx: MissionContext, step: int) -> Pending:
    """Communication Action: this step's messages, PreIntCom, ExtCom, PostIntCom, until all are done.

    After a loss (regroup) the cycle's remaining messages are given up; so
    they are when the plan starts the robot where it does not stand
    (:func:`follow_or_give_up`).
    """
    follow_or_give_up(ctx)
    with ctx.lock:
        if ctx.regroup:
            return Pending(kind="comm", k=ctx.k)
        ctx.record_position()
        ctx.begin_exchange()
    return Pending(kind="comm", k=ctx.k)


@OPERATIONS.operation()
def transition(ctx: MissionContext, step: int) -> dict[str, Any] | Pending:
    """Transition Action: drive this step's mobility edge (the Action Timer runs beside it).

    After a loss (regroup) it drives one step home instead; so it does when
    the plan starts it where it does not stand (:func:`follow_or_give_up`).
    """
    sch = ctx.schedule
    assert sch is not None
    follow_or_give_up(ctx)
    if ctx.regroup:
        walk = ctx.driver.home_walk
        if walk is not None and walk.is_alive():  # one body, one driver: a drive of its own ends first (its steps
            walk.join(timeout=60.0)               # are later than the plan's: bench/chaos.py seed 22)
        hop = None if ctx.is_base else ctx.next_hop_home()
        if hop is None:
            return {}
        ctx.driver.start_move(hop, ctx.body.position())
        return Pending(kind="move", to=hop)
    to = sch.move(ctx.robot, ctx.k)
    if to is None:
        return {}
    ctx.driver.start_move(to, sch.position(ctx.robot, ctx.k))
    return Pending(kind="move", to=to)


def handed_home(ctx: MissionContext) -> bool:
    """A robot home after giving a cycle up: whether the base station has what it holds (it hands it over first).

    The cycle's exchanges were given up, so what the robot explored in it (and
    the labels it carries for teammates) would reach the base station only in
    a later cycle, after the base station had planned the next one without it
    and sent robots to explore the same frontiers again. At home, in the base
    station's range, it sends them (one message per label, re-sent until
    acknowledged) before it reports that it waits for a plan; the base station
    merges them when it plans again. It stops trying after the grace and
    ``lost_after`` (the base station may be down).
    """
    sch, courier, store = ctx.schedule, ctx.courier, ctx.store
    if ctx.gave_up is None or sch is None or courier is None or store is None:
        return True
    base = sch.cycle.base_robot
    if ctx.handing_home is None:
        labels = sorted(x for x in store.labels() if x not in (MASTER, base))
        calls = [Communication.model_validate({"t": ctx.k, "from": ctx.robot, "to": base, "info": x}) for x in labels]
        if not calls:
            return True
        with ctx.lock:
            ctx.unplanned = {(base, x) for x in labels}
            courier.begin(ctx.k, calls, step=ctx.global_step(), abandon=True)
        ctx.handing_home = ctx.clock()
        ctx.event("handing_home", cycle=ctx.cycle, k=ctx.k, labels=labels)
        return False
    if courier.done:
        return True
    return ctx.clock() - ctx.handing_home > ctx.vigil.grace + ctx.vigil.lost_after


@OPERATIONS.operation()
def plan_finished(ctx: MissionContext, step: int) -> dict[str, Any]:
    """OK after the cycle's last step; EBE (go on with the next step) before it.

    After a loss (regroup) a robot is finished once it is home, the base
    station once every survivor reported from home.
    """
    sch = ctx.schedule
    assert sch is not None
    if ctx.regroup:
        done = ctx.planning.regrouped() if ctx.is_base else ctx.next_hop_home() is None
        if done and not ctx.is_base and not handed_home(ctx):
            raise BpmnError("PLAN_NOT_FINISHED", f"step {ctx.k}: home, handing the base station what it holds", step=ctx.k)
        if done:
            if ctx.is_base:
                ctx.planning.absorb()
                if sch.final and ctx.planning.finish():
                    ctx.mission_ended = True
                    return {"step": ctx.k, "mission_over": True}
            with ctx.lock:
                end = ctx.planning.regroup_end() if ctx.is_base else max(sch.end_for(ctx.robot), ctx.global_step())
                ctx.next_start = end + 1
            return {"step": ctx.k, "mission_over": False}
        ctx.k += 1
        raise BpmnError("PLAN_NOT_FINISHED", f"step {ctx.k}: driving home after a loss", step=ctx.k)
    if ctx.is_base and sch.homeward:  # done when the last robot is home, as the labels that arrived tell
        sch = ctx.planning.walks_told()
    if ctx.k >= (sch.last if ctx.is_base else sch.done_at(ctx.robot)):  # a homeward cycle's robot: once home
        if ctx.is_base:
            ctx.planning.absorb()  # a homeward cycle's end is known now: when the last robot came home
            if sch.final and ctx.planning.left_out(sch):
                # a robot taken back after this last plan was made is not in it: plan it home too
                ctx.mission_over = ctx.planning.finish()  # over only when nobody is left to plan home
        with ctx.lock:
            assert ctx.schedule is not None
            ctx.next_start = ctx.schedule.end_for(ctx.robot) + 1
            ctx.mission_ended = ctx.mission_over
        return {"step": ctx.k, "mission_over": ctx.mission_over}
    ctx.k += 1
    raise BpmnError("PLAN_NOT_FINISHED", f"step {ctx.k} of {sch.last}", step=ctx.k)


def mission_registry(plugins: bool = True) -> Registry:
    """The mission's operations and, with ``plugins``, users' own (entry point group ``cavex.operations``)."""
    registry = Registry()
    registry.update(OPERATIONS)
    if plugins:
        registry.load_entry_points()
    return registry


def check_diagram(path: str | Path | None, registry: Registry | None = None) -> RobotEngine:
    """Load a robot diagram the way a robot runs it, without running it (None: the shipped one).

    Raises
    ------
    cavex.errors.InvalidInput
        Naming the file and the element: not BPMN, a task the mission needs is
        missing, an operation nobody registered.
    """
    from executive.workflow.diagram import MISSION_OPERATIONS
    from executive.workflow.engine import RobotEngine

    return RobotEngine(registry or mission_registry(), None, diagram=path, required=MISSION_OPERATIONS)
