"""A robot's driver (:class:`Driver`): planned moves and its own, on worker threads; the way home; the walk beyond a frontier.

The driver owns what its moves need to keep: the move and the exploration walk
under way, the steps they take, the moves made, the drive home. It reads the
robot's place in its cycle plan through :class:`Course`, a narrow view the
runtime (:class:`~executive.robot.runtime.RobotRuntime`) offers, and writes
nothing of it but through :meth:`Course.hold_start`. Every move asks the body for one step of the plan's
clock; a move off the plan (driving home, a user's task) starts after any planned one.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from cavex.errors import BodyFailure, CavexError, ExecutiveError
from executive.comm.store import MapFragment
from executive.robot.exploration import Explorer
from executive.robot.jobs import ExplorationJob, MoveJob, sighting
from executive.robot.swaps import Swap, news
from planner.network import first_move

if TYPE_CHECKING:
    from executive.comm.transport import Transport
    from executive.robot.body import Body
    from planner.network import Network
    from planner.schedule import CycleSchedule

__all__ = ["Course", "Driver"]

log = logging.getLogger("cavex.robot")


class Course(Protocol):
    """What the driver reads of the robot's place in its mission, and the one thing it asks of it.

    :class:`~executive.robot.runtime.RobotRuntime` is one. The driver needs
    the plan (its steps and moves), the maps the robot knows (its way home) and
    where home is; a move of its own pushes the next cycle's start on
    (:meth:`hold_start`).
    """

    @property
    def schedule(self) -> CycleSchedule | None: ...

    @property
    def next_start(self) -> int: ...

    @property
    def mission_over(self) -> bool: ...

    def global_step(self) -> int: ...

    def hold_start(self, step: int) -> None:
        """The next cycle starts no earlier than global step ``step`` (a move of the robot's own ends then)."""
        ...

    def known_maps(self) -> list[Network | MapFragment]:
        """The maps this robot knows: the last plan's and every fragment it explored."""
        ...

    def home(self) -> str: ...

    def event(self, kind: str, **fields: Any) -> None: ...

    def save(self) -> None: ...


class Driver:
    """Moves and walks of one robot: planned, its own, home, and exploration beyond a frontier.

    Its state is its own: the move and the walk under way (:attr:`move_job`,
    :attr:`explorer`), their steps, the moves made and the drive home.
    """

    def __init__(self, robot: str, body: Body, transport: Transport, course: Course, lock: threading.RLock,
                 wake: threading.Event) -> None:
        self.robot = robot
        self.body = body
        self.transport = transport
        self.course = course
        self.lock = lock
        """The runtime's lock: held while the host loop or a message reads what the worker threads change."""
        self.wake = wake
        """Set when a move or a walk ends (the host loop looks then)."""
        self.explorer: ExplorationJob | None = None
        """The exploration walk under way (until the host takes its result: :meth:`end_exploring`)."""
        self.explore_step = 0
        """The global step of the walk's next move."""
        self.move_job: MoveJob | None = None
        self.moves = 0
        """Moves this robot made; counted when a move request completes (also one a crash interrupted)."""
        self.home_walk: threading.Thread | None = None
        self.walk_step = 0
        """The global step after the last move of the robot's own."""
        self.busy_until = 0
        """The step at which this robot's latest move arrives (a move of several steps keeps it busy till then)."""
        self.resumed = False
        """Whether this process took its moves up from a checkpoint (:meth:`restore`)."""

    def checkpoint_part(self) -> dict[str, Any]:
        """The driver's part of the checkpoint: its steps, moves, and the move and walk under way."""
        with self.lock:
            job, mv = self.explorer, self.move_job
            return {
                "moves": self.moves,
                "explore_step": self.explore_step,
                "busy_until": self.busy_until,
                "walk_step": self.walk_step,
                "exploring": job.log() if job is not None else None,
                "move": None if mv is None else {"to": mv.to, "origin": mv.origin, "step": mv.step, "done": mv.done},
            }

    def take_back(self, data: dict[str, Any]) -> None:
        """Take the driver's part of a checkpoint back (what was under way is the host's to resume)."""
        with self.lock:
            self.resumed = True
            self.explore_step = int(data.get("explore_step", 0))
            self.busy_until = int(data.get("busy_until", 0))
            self.walk_step = int(data.get("walk_step", 0))
            self.moves = int(data.get("moves", 0))

    def global_step(self) -> int:
        return self.course.global_step()

    def event(self, kind: str, **fields: Any) -> None:
        self.course.event(kind, **fields)

    def save(self) -> None:
        self.course.save()

    def move_steps(self, origin: str, to: str) -> int:
        """How many steps the move from ``origin`` to ``to`` takes on the map this robot knows (1 unless a long passage)."""
        for net in self.course.known_maps():
            for e in net.mobility_edges:
                if e.steps > 1 and (origin, to) in e.arcs():
                    return e.steps
        return 1

    def start_move(self, to: str, origin: str) -> None:
        """Drive from ``origin`` to ``to`` on a worker thread; the host loop sees when it is done."""
        steps = self.move_steps(origin, to)
        if self.explorer is not None:
            step = self.explore_step  # exploration moves take their steps, from the step after the frontier
            self.explore_step += steps
        else:
            # a move off the plan (driving home after a loss) leaves once the last one has arrived
            step = max(self.global_step(), self.busy_until, self.body_step())
        if self.explorer is None and self.resumed and self.body.position() == to:
            # made before a restart (killed as it began: the checkpoint had it begun, the world made it): run again, it
            # is a move done, which arrived when the world says (bench/chaos.py seed 26: counted again, it put every
            # later move a step behind the plan, and the world refused the exploration's first)
            self.busy_until = max(self.global_step(), self.body_step())
        else:
            self.busy_until = step + steps
        self.event("move_started", to=to, step=self.global_step())
        self.drive(MoveJob(to=to, origin=origin, step=step), lambda: self.body.move(to, step))

    def own_step(self, steps: int = 1) -> int:
        """The step of a move the robot makes off the plan, of ``steps`` steps, after any planned one."""
        with self.lock:
            course = self.course
            after_plan = self.global_step() + 1 if course.schedule is not None else course.next_start
            step = self.walk_step = max(self.walk_step, after_plan, self.busy_until, self.body_step())
            self.walk_step += steps
            self.busy_until = self.walk_step
            course.hold_start(self.walk_step)
        return step

    def body_step(self) -> int:
        """The step the body last said it stands at (0 if it does not tell): a move of the robot's own starts no earlier.

        The robot's own record of its moves is its checkpoint, which a process
        killed as a move began does not hold (bench/chaos.py seed 22: after the
        restart, its drive home asked for a step the world had passed).
        """
        return int(getattr(self.body, "latest_step", 0))

    def start_own_move(self, to: str) -> None:
        """Drive one move of the robot's own choosing, off the plan (a user's task, say, going home to recharge)."""
        step = self.own_step(self.move_steps(self.body.position(), to))
        self.event("move_started", to=to, step=step)
        self.drive(MoveJob(to=to, origin=self.body.position(), step=step), lambda: self.body.move(to, step))

    def drive(self, job: MoveJob, move: Callable[[], None]) -> None:
        """Run ``move`` (one move) on a worker thread; it counts once made, and the host loop sees it done."""

        def run() -> None:
            try:
                move()
                with self.lock:
                    self.moves += 1
                    job.done = True
            except BaseException as exc:  # reported by the host loop
                job.error = exc
                job.done = True
            self.wake.set()

        job.thread = threading.Thread(target=run, name=f"{self.robot}-move", daemon=True)
        self.move_job = job
        job.thread.start()

    def adopt_move(self, job: MoveJob) -> None:
        """After a restart: a move the checkpoint has made (the host loop completes its task)."""
        self.move_job = job

    def move_finished(self) -> bool:
        """Whether no move is under way (one that ended is taken: a failure raises here, in the host loop)."""
        job = self.move_job
        if job is None:
            return True
        if not job.done:
            return False
        self.move_job = None
        if isinstance(job.error, BodyFailure):
            raise BodyFailure(f"robot {self.robot!r} could not move to {job.to!r}: {job.error}") from job.error
        if job.error is not None:
            raise ExecutiveError(f"robot {self.robot!r} could not move to {job.to!r}: {job.error}")
        self.event("move_finished", at=job.to, step=self.global_step())
        return True

    def resume_move(self, to: str, origin: str, step: int) -> None:
        """After a restart: finish a move the checkpoint says had begun (the caller counts it).

        The world may have completed it while this process was down, or be still
        driving it (``body.move`` waits for the arrival then).
        """
        here = self.body.position()
        if here not in (to, origin):
            settle = getattr(self.body, "settle", None)
            if settle is not None:
                settle()
                here = self.body.position()
        if here not in (to, origin):
            raise ExecutiveError(f"robot {self.robot!r} was driving {origin!r} -> {to!r} at step {step}, but is at {here!r}")
        self.body.move(to, step)

    def way_home(self) -> list[str] | None:
        """A shortest way from here to the base location over the map this robot knows (both ends), or None."""
        way = [self.body.position()]
        home = self.course.home()
        arcs = [arc for net in self.course.known_maps() for e in net.mobility_edges for arc in e.arcs()]
        while way[-1] != home:
            hop = first_move(arcs, way[-1], home)
            if hop is None:
                return None
            way.append(hop)
        return way

    def next_hop_home(self) -> str | None:
        """The next location on a shortest known way home, or None at home (or with no known way)."""
        way = self.way_home()
        return way[1] if way is not None and len(way) > 1 else None

    def walking_home(self) -> bool:
        """Whether a drive home of this robot's own is under way (:meth:`walk_home`)."""
        return self.home_walk is not None and self.home_walk.is_alive()

    def walk_home(self) -> None:
        """Drive home while waiting for a plan (the safe behaviour of a robot that lost its team mate)."""
        if self.walking_home():
            return

        def walk() -> None:
            try:
                while not self.course.mission_over and self.course.schedule is None:
                    hop = self.next_hop_home()
                    if hop is None:
                        return
                    here = self.body.position()
                    self.body.move(hop, self.own_step(self.move_steps(here, hop)))
                    with self.lock:
                        self.moves += 1
                    self.event("walked_home", at=hop)
            except CavexError as exc:  # it stays where it is; the base station replans around it
                log.error("%s could not drive home: %s", self.robot, exc)

        self.home_walk = threading.Thread(target=walk, name=f"{self.robot}-home", daemon=True)
        self.home_walk.start()

    def explore_beyond(self, job: ExplorationJob) -> None:
        """Algorithm 1 beyond the frontier (on the exploration thread); replays ``job``'s log first."""
        sch = self.course.schedule
        assert sch is not None
        problem = sch.cycle.pre.problem
        frontiers = [f.location for f in problem.frontiers]
        sightings, moves, heard = list(job.sightings), list(job.moves), list(job.swaps)
        swaps = sch.homeward and self.transport.holds_rounds  # the walk swaps where the radio holds rounds (sim.rounds)
        mine = sch.cycle.explorer(self.robot)
        assert mine is not None
        peers = {a.robot: sch.global_step(a.start) for a in sch.cycle.exploration if a.robot != self.robot}
        try:
            walker = Explorer(self.robot, job.frontier, job.index, job.budget, problem.network, frontiers, sch.group(self.robot),
                              swaps=swaps, start=mine.start, courier_after=sch.cycle.courier_after)
            self.explore_step = job.start_step
            while True:
                if walker.needs_sighting:
                    if sightings:
                        seen = sightings.pop(0)
                        walker.see(sighting(MapFragment.model_validate(seen["seen"]), seen["at"]))
                    else:
                        fragment = self.body.sense()
                        with self.lock:
                            job.sightings.append({"at": walker.position, "seen": fragment.model_dump(mode="json")})
                        self.save()
                        walker.see(sighting(fragment, walker.position))
                if walker.done or (sch.homeward and walker.settled):  # homeward: it heads home at once
                    break
                if swaps:
                    walker.hear(self._round(job, heard, walker, peers))
                here = walker.position
                nxt = walker.step()
                if nxt != here:
                    if moves:
                        to, step, done = moves.pop(0)
                        if to != nxt or step != self.explore_step:
                            raise ExecutiveError(f"robot {self.robot!r}: the replayed walk goes to {nxt!r} at step "
                                                 f"{self.explore_step}, the log says {to!r} at step {step}")
                        if not done:
                            self.resume_move(nxt, here, step)
                            self._moved(job, len(job.moves) - len(moves) - 1)
                    else:
                        with self.lock:
                            job.moves.append([nxt, self.explore_step, False])
                        self.save()
                        self.body.move(nxt, self.explore_step)
                        self._moved(job, len(job.moves) - 1)
                    self.event("explored", at=nxt)
                self.explore_step += walker.last_steps  # a move through a long passage takes several
            if swaps:
                self.transport.leave_rounds(self.explore_step)
            job.result = walker.result()
        except BaseException as exc:  # reported by the host loop
            job.error = exc
        job.done = True
        self.wake.set()

    def _round(self, job: ExplorationJob, heard: list[list[dict[str, Any]]], walker: Explorer,
               peers: dict[str, int]) -> list[Swap]:
        """This step's swaps: replayed from the job's log, or heard in the radio's round (then logged, as news)."""
        if heard:
            return [Swap.from_json(h) for h in heard.pop(0)]
        mine = walker.swap()
        got = [Swap.from_json(h) for h in self.transport.swap_round(self.explore_step, peers, mine.to_json())]
        with self.lock:
            job.swaps.append([sw.to_json() for sw in news(got, mine.known)])
        if got:  # a round that brought nothing is saved with the next move (and heard alike if asked again)
            self.save()
            self.event("swapped", step=self.explore_step, heard=[sw.robot for sw in got])
        return got

    def _moved(self, job: ExplorationJob, i: int) -> None:
        with self.lock:
            self.moves += 1
            job.moves[i][2] = True
        self.save()

    def start_exploring(self, job: ExplorationJob) -> None:
        """Walk beyond ``job``'s frontier on the exploration thread (:meth:`explore_beyond`); the host loop sees it end."""
        job.thread = threading.Thread(target=self.explore_beyond, args=(job,), name=f"{self.robot}-explore", daemon=True)
        self.explorer = job
        job.thread.start()

    def end_exploring(self) -> None:
        """The host took the walk's result: no walk is under way any more."""
        self.explorer = None
