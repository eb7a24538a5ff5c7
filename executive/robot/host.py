"""The loop that drives one robot's engine on the real diagram.

:class:`RobotHost` pumps the workflow, completes pending tasks of
:mod:`executive.robot.operations` when their condition holds (messages done, a move
finished, an exploration walk ended), feeds received messages to the courier,
keeps the checkpoint and naps until something is due.
"""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cavex.errors import BodyFailure, CavexError, CheckpointError, ExecutiveError
from executive.robot.checkpoint import CheckpointFile
from executive.robot.jobs import ExplorationJob, MoveJob
from executive.robot.operations import OPERATIONS
from executive.robot.runtime import RobotRuntime, log
from executive.workflow.engine import MISSION_OPERATIONS, RobotEngine
from executive.workflow.registry import Registry
from planner.network import first_move

__all__ = ["RobotHost"]


class RobotHost:
    """Drives one robot's engine on the real diagram: pump, complete pending tasks, handle messages."""

    LINGER_MAX = 30.0
    """Longest time a robot keeps acknowledging after its mission ended (a teammate needs a few re-sends at most)."""

    def __init__(
        self,
        runtime: RobotRuntime,
        diagram: str | Path | None = None,
        registry: Registry | None = None,
        checkpoint: CheckpointFile | None = None,
    ) -> None:
        """With ``checkpoint``, resume from it when it holds one (a restart), and keep it up to date."""
        self.runtime = runtime

        def on_event(e: dict[str, Any]) -> None:
            runtime.event("task", **{("task_event" if k == "kind" else k): v for k, v in e.items()})

        saved = checkpoint.load() if checkpoint is not None else None
        self._underway: dict[str, Any] | None = None
        self._walked: ExplorationJob | None = None
        """A restart's exploration walk that had ended before the Exploration Timer did: :meth:`_return` replays it."""
        if saved is not None:
            try:
                self.engine = RobotEngine.restore(
                    saved.body["engine"], registry or OPERATIONS, runtime, required=MISSION_OPERATIONS, on_event=on_event
                )
                self._underway = runtime.restore(saved.body["runtime"])
            except (CavexError, KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
                # its checksum held, so this is a checkpoint another version wrote, or a bug: say so, do not guess
                raise CheckpointError(str(saved.path), f"cannot resume from it: {type(exc).__name__}: {exc}") from None
            runtime.checkpoints.keep_engine(saved.body["engine"])
            runtime.event("restored", file=str(saved.path), sequence=saved.sequence, restarts=runtime.checkpoints.restarts,
                          rejected=list(saved.rejected), cycle=runtime.cycle, k=runtime.k)
            for why in saved.rejected:
                log.error("%s: checkpoint %s; resumed from %s", runtime.robot, why, saved.path)
        else:
            self.engine = RobotEngine(
                registry or OPERATIONS, runtime, diagram=diagram, required=MISSION_OPERATIONS, on_event=on_event
            )
        runtime.checkpoints.attach(checkpoint)
        self.stop = threading.Event()
        runtime.transport.on_receive(runtime.on_message)

    def _resume(self) -> None:
        """After a restart: take up again what the checkpoint says was under way."""
        rt, driver = self.runtime, self.runtime.driver
        underway, self._underway = self._underway, None
        assert underway is not None
        kinds = {t.info.get("kind") for t in self.engine.pending()}
        if "comm" in kinds and rt.schedule is not None and rt.courier is not None:
            rt.begin_exchange()
        mv = underway.get("move")
        if mv is not None:
            job = MoveJob(to=mv["to"], origin=mv["origin"], step=int(mv["step"]), done=bool(mv["done"]))
            if job.done:
                driver.adopt_move(job)
            else:
                driver.drive(job, lambda: driver.resume_move(job.to, job.origin, job.step))
        ex = underway.get("exploring")
        if ex is not None:
            walk = ExplorationJob(
                frontier=ex["frontier"], index=int(ex["index"]), budget=int(ex["budget"]), start_step=int(ex["start_step"]),
                sightings=list(ex["sightings"]), moves=[list(m) for m in ex["moves"]], swaps=list(ex.get("swaps", [])),
            )
            if kinds & {"explore", "return"}:
                driver.start_exploring(walk)
            else:  # the walk had ended, its timer not (bench/chaos.py seed 20): Transit to Return Node replays it
                self._walked = walk

    def start(self) -> None:
        cfg = self.runtime.config
        self.engine.start({"action_timer": f"PT{cfg.step_seconds:.3f}S", "exploration_timer": "PT0S"})

    def run(self, timeout: float | None = None) -> bool:
        """Run until the mission ends (True) or ``timeout`` seconds pass (False).

        It ends when the workflow does, or when the robot ends its mission on
        its own while it waits for a plan (:meth:`RobotRuntime.end_alone`).
        """
        if not self.engine.started:
            self.start()
        deadline = None if timeout is None else time.monotonic() + timeout
        wake = self.runtime.wake
        while not self.engine.is_completed() and self.runtime.ended_alone is None:  # (or it ended its mission alone)
            if self.stop.is_set() or (deadline is not None and time.monotonic() > deadline):
                return False
            if self.step():
                time.sleep(self.runtime.config.poll_seconds)
            else:  # nothing to do: sleep until a message, a finished move or walk, or the next timer
                wake.wait(self._idle_wait())
            wake.clear()
        self.linger(deadline)
        return True

    IDLE_WAIT = 0.1
    """Longest nap of an idle loop while something is under way: re-sends (every ``resend_interval``) still run."""

    QUIET_WAIT = 1.0
    """Longest nap of a robot waiting for a plan (the heartbeat says it is ``quiet``): it checks on its teammates."""

    def _idle_wait(self) -> float:
        rt = self.runtime
        beat = rt.heartbeat
        cap = min(self.QUIET_WAIT, max(rt.config.poll_seconds, beat.until_next())) if beat.quiet() else self.IDLE_WAIT
        due = self.engine.next_due()
        if due is None:
            return cap
        left = (due - datetime.now(UTC)).total_seconds()
        return min(cap, max(rt.config.poll_seconds, left))

    def linger(self, deadline: float | None = None) -> None:
        """After the mission, keep acknowledging until the radio has been quiet for a while.

        A teammate whose last message we got but whose acknowledgement was lost
        re-sends it; leaving at once would leave it waiting for ever.
        """
        rt = self.runtime
        quiet = max(2.0, 8 * rt.config.resend_interval)
        began = time.monotonic()
        while time.monotonic() - rt.couriers.last_message_at < quiet and not self.stop.is_set():
            if deadline is not None and time.monotonic() > deadline:
                return
            if time.monotonic() - began > self.LINGER_MAX:  # somebody keeps replaying old messages at us
                rt.event("linger_cut", seconds=self.LINGER_MAX)
                return
            with rt.lock:
                if rt.courier is not None:
                    rt.courier.poll()
            time.sleep(0.05)

    def step(self) -> bool:
        """One turn of the loop: pump the engine, complete what is done, save the checkpoint if anything changed.

        Returns whether anything changed (else the loop may nap).

        It holds the runtime's lock throughout, so a message is applied (and
        checkpointed) between two turns, never in the middle of one.
        """
        rt = self.runtime
        with rt.lock:
            if self._underway is not None:
                self._resume()
            rt.watch()
            changed = bool(self.engine.pump())
            if rt.courier is not None:
                rt.courier.poll()
            for task in self.engine.pending():
                kind = task.info.get("kind")
                if kind == "plan":
                    if rt.schedule is not None:
                        changed |= self.engine.complete(task.task_id, rt.plan_taken())
                elif kind == "comm":
                    if rt.regroup:
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                    elif rt.courier is not None and rt.courier.done:
                        rt.exchange_done()
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                elif kind == "move":
                    try:
                        finished = rt.driver.move_finished()
                    except BodyFailure as exc:
                        changed |= self._body_failed(task.task_id, exc)
                        continue
                    if finished:
                        changed |= self.engine.complete(task.task_id, {"step": rt.k})
                elif kind == "explore":
                    changed |= self._explore(task.task_id)
                elif kind == "return":
                    changed |= self._return(task.task_id)
            if changed and rt.checkpoints.file is not None:
                rt.checkpoints.keep_engine(self.engine.serialize())
                rt.save()
            return changed

    def _explore(self, task_id: str) -> bool:
        """Exploration Action: done when Algorithm 1's walk (out and back) has ended."""
        job = self.runtime.driver.explorer
        if job is not None and job.done:
            if isinstance(job.error, BodyFailure):
                return self._body_failed(task_id, BodyFailure(f"robot {self.runtime.robot!r} failed exploring: {job.error}"))
            if job.error is not None:
                raise ExecutiveError(f"robot {self.runtime.robot!r} failed exploring: {job.error}")
            return self.engine.complete(task_id, {"step": self.runtime.k})
        return False

    def _body_failed(self, task_id: str, exc: BodyFailure) -> bool:
        """The body failed this task: note why, and leave the task through its BODY_FAILED error boundary."""
        self.runtime.body_failed(str(exc))
        try:
            return self.engine.fail(task_id, "BODY_FAILED", str(exc))
        except ExecutiveError as missing:  # a diagram without the boundary: the robot stops all the same
            raise BodyFailure(f"{exc} ({missing})") from exc

    def _return(self, task_id: str) -> bool:
        """Transit to Return Node: wait for the walk to end, drive to the frontier if it is not there, store the data."""
        rt, driver = self.runtime, self.runtime.driver
        job = driver.explorer
        if job is None and self._walked is not None:  # restarted between the walk's end and the timer's
            driver.start_exploring(self._walked)  # its log replayed: no move, no sensing again
            self._walked = None
            return False
        try:
            if job is None or not job.done or not driver.move_finished():
                return False
        except BodyFailure as exc:  # the hop back to the frontier failed
            return self._body_failed(task_id, exc)
        if isinstance(job.error, BodyFailure):  # the walk failed after the timer ended Exploration Action
            return self._body_failed(task_id, BodyFailure(f"robot {rt.robot!r} failed exploring: {job.error}"))
        if job.error is not None:
            raise ExecutiveError(f"robot {rt.robot!r} failed exploring: {job.error}")
        assert rt.schedule is not None and job.result is not None
        here = rt.body.position()
        if here != job.frontier:  # only if the walk was cut short
            edges = [*job.result.fragment.mobility_edges, *rt.schedule.cycle.pre.problem.network.mobility_edges]
            hop = first_move([arc for e in edges for arc in e.arcs()], here, job.frontier)
            if hop is None:
                raise ExecutiveError(f"robot {rt.robot!r} at {here!r} knows no way back to its frontier {job.frontier!r}")
            driver.start_move(hop, here)
            return True
        fragment = job.result.fragment
        rt.walk_rejoins(fragment, job.result.end)
        rt.event("information", label=rt.robot, locations=len(fragment.locations), forks=len(job.result.forks))
        return self.engine.complete(task_id, {"step": rt.k})
