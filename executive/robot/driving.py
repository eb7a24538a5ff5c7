"""A robot's moves: planned moves and its own, on worker threads; the way home; the walk beyond a frontier.

Part of :class:`~executive.robot.runtime.RobotRuntime` (split by concern; the state is
:class:`~executive.robot.state.RobotState`). Every move asks the body for one step of the plan's
clock; a move off the plan (driving home, a user's task) starts after any planned one.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from cavex.errors import BodyFailure, CavexError, ExecutiveError
from executive.comm.store import MapFragment
from executive.robot.exploration import Explorer
from executive.robot.jobs import ExplorationJob, MoveJob, sighting
from executive.robot.state import RobotState
from executive.robot.swaps import Swap, news
from planner.network import first_move

__all__ = ["Driving"]

log = logging.getLogger("cavex.robot")


class Driving(RobotState):
    """Moves and walks of the robot: planned, its own, home, and exploration beyond a frontier."""

    def move_steps(self, origin: str, to: str) -> int:
        """How many steps the move from ``origin`` to ``to`` takes on the map this robot knows (1 unless a long passage)."""
        for net in [self.last_network, *self.collected]:
            for e in net.mobility_edges if net is not None else ():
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
        if self.explorer is None and self.restarts and self.body.position() == to:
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
            after_plan = self.global_step() + 1 if self.schedule is not None else self.next_start
            step = self.walk_step = max(self.walk_step, after_plan, self.busy_until, self.body_step())
            self.walk_step += steps
            self.busy_until = self.walk_step
            self.next_start = max(self.next_start, self.walk_step)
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

    def move_finished(self) -> bool:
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

    def global_step(self) -> int:
        return self.schedule.global_step(self.k) if self.schedule else self.next_start

    def record_position(self) -> None:
        if self.schedule is not None:
            self.trace.append({"cycle": self.cycle, "k": self.k, "at": self.body.position()})

    def home(self) -> str:
        """The base location, where every robot started (the base station's, from the last plan held)."""
        if self.station is not None:
            return self.station.home
        return self.home_location if self.home_location is not None else self.body.position()

    def way_home(self) -> list[str] | None:
        """A shortest way from here to the base location over the map this robot knows (both ends), or None."""
        way = [self.body.position()]
        home = self.home()
        arcs = [arc for net in [self.last_network, *self.collected] if net is not None
                for e in net.mobility_edges for arc in e.arcs()]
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

    def walk_home(self) -> None:
        """Drive home while waiting for a plan (the safe behaviour of a robot that lost its team mate)."""
        if self.home_walk is not None and self.home_walk.is_alive():
            return

        def walk() -> None:
            try:
                while not self.mission_over and self.schedule is None:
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
        sch = self.schedule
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
        job.thread = threading.Thread(target=self.explore_beyond, args=(job,), name=f"{self.robot}-explore", daemon=True)
        self.explorer = job
        job.thread.start()
