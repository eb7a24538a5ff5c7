"""What a robot saves in its checkpoint and takes back after a restart (the runtime part; the engine's is the host's).

Part of :class:`~executive.robot.runtime.RobotRuntime` (split by concern; the state is
:class:`~executive.robot.state.RobotState`). The file itself is :class:`~executive.robot.checkpoint.CheckpointFile`.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any, cast

from executive.comm.protocol import Courier
from executive.comm.store import InformationStore, MapFragment
from executive.robot.state import RobotState
from planner.problem import MASTER

if TYPE_CHECKING:
    from planner.schedule import CycleSchedule

__all__ = ["Recovery"]

log = logging.getLogger("cavex.robot")


class Recovery(RobotState):
    """The runtime part of a checkpoint: written after every change that matters, read back after a restart."""

    RESTART_SEQ_GAP = 100_000
    """Sequence numbers skipped after a restart: messages sent after the last checkpoint keep theirs."""

    def snapshot(self) -> dict[str, Any]:
        """This robot's mission state as JSON data (the runtime part of a checkpoint)."""
        with self.lock:
            sch, job, mv = self.schedule, self.explorer, self.move_job
            return {
                "cycle": self.cycle,
                "next_start": self.next_start,
                "k": self.k,
                "seq": self.factory.next_seq if self.factory is not None else self.seq,
                "schedule": None if sch is None else {"start": sch.start, "final": sch.final, "walks": sch.walks},
                "received_plan_at": self.received_plan_at,
                "mission_over": self.mission_over,
                "store": self.store.snapshot().model_dump(mode="json") if self.store is not None else None,
                "ledger": self.courier.ledger.snapshot() if self.courier is not None else None,
                "collected": [f.model_dump(mode="json") for f in self.collected],
                "trace": self.trace,
                "sent": self.sent,
                "moves": self.moves,
                "explore_step": self.explore_step,
                "busy_until": self.busy_until,
                "walk_step": self.walk_step,
                "exploring": job.log() if job is not None else None,
                "move": None if mv is None else {"to": mv.to, "origin": mv.origin, "step": mv.step, "done": mv.done},
                "station": self.station.snapshot() if self.station is not None else None,
                "restarts": self.restarts,
                "resent": self.resends(),
                "lost": sorted(self.lost),
                "regroup": self.regroup,
                "gave_up": self.gave_up,
                "home_location": self.home_location,
                "ended_alone": self.ended_alone,
            }

    def save(self) -> None:
        """Write the checkpoint (engine as last serialized, runtime as now); nothing without a checkpoint file."""
        if self.checkpoint is None or self.engine_text is None:
            return
        with self.lock:
            body = {"engine": self.engine_text, "runtime": self.snapshot()}
            self.checkpoint.write(body)

    def restore(self, data: dict[str, Any]) -> dict[str, Any]:
        """Take the runtime part of a checkpoint; returns what was under way (``move``, ``exploring``)."""
        from executive.comm.ledger import Ledger

        with self.lock:
            self.restarts = int(data.get("restarts", 0)) + 1
            self.cycle = int(data["cycle"])
            self.next_start = int(data["next_start"])
            self.k = int(data["k"])
            self.seq = int(data["seq"]) + self.RESTART_SEQ_GAP
            self.received_plan_at = data.get("received_plan_at")
            self.collected = [MapFragment.model_validate(f) for f in data.get("collected", [])]
            self.trace = list(data.get("trace", []))
            self.sent = list(data.get("sent", []))
            self.explore_step = int(data.get("explore_step", 0))
            self.busy_until = int(data.get("busy_until", 0))
            self.walk_step = int(data.get("walk_step", 0))
            self.moves = int(data.get("moves", 0))
            self.resent_before = int(data.get("resent", 0))
            self.lost = set(data.get("lost", []))
            self.regroup = bool(data.get("regroup", False))
            self.gave_up = data.get("gave_up")
            self.regroup_since = time.monotonic() if self.regroup else None
            self.home_location = data.get("home_location")
            self.ended_alone = data.get("ended_alone")
            self.mission_ended = self.ended_alone is not None
            if self.station is not None and data.get("station") is not None:
                self.station.restore(data["station"])
            if data.get("store") is not None:
                self.store = InformationStore.from_json(data["store"], f"checkpoint of {self.robot}")
                ledger = Ledger.from_snapshot(data["ledger"] or {})
                self.courier = Courier(
                    self.robot, self.store, self.transport, mission=self.config.mission, require_master=True,
                    clock=self.clock, resend_interval=self.config.resend_interval, first_seq=self.seq,
                    ledger=ledger, persist=self.save,
                )
                self.factory = self.courier.factory
            self.schedule = None
            if self.store is not None and self.store.holds(MASTER):
                self.adopt(self.store.get(MASTER))
                adopted = cast("CycleSchedule", self.schedule)  # adopt() set it
                for robot, steps in ((data.get("schedule") or {}).get("walks") or {}).items():
                    adopted = adopted.with_walk(robot, int(steps))  # a homeward walk done before the restart
                self.schedule = adopted
                if data.get("schedule") is None:  # m was stored (and saved) just before it was adopted
                    held = next(h for h in self.store.snapshot().holdings if h.label == MASTER)
                    self.received_plan_at = adopted.cycle_step(held.step) if held.step is not None else 0
            if self.schedule is None or data.get("schedule") is not None:  # (the base station's finish() may have said no)
                self.mission_over = bool(data.get("mission_over", self.mission_over))
            # else m was saved just before it was adopted: its plan says whether it is the last (bench/chaos.py seed 20:
            # a robot restarted so ran the last plan as any, and waited for a next one for ever)
            return {"move": data.get("move"), "exploring": data.get("exploring")}
