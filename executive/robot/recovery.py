"""A robot's checkpoints (:class:`Checkpoints`): written after every change that matters, read back after a restart.

A checkpoint holds the engine's part (the workflow as the host last serialized
it) and the runtime's: the mission state of every component, each of which
writes and takes back its own keys (a :class:`Part`). So no component reads
or writes another's state for the checkpoint's sake; :class:`Checkpoints` only
gathers the parts, in order, and owns the file, the engine's text and the
count of restarts. The file itself is :class:`~executive.robot.checkpoint.CheckpointFile`.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from executive.robot.checkpoint import CheckpointFile

__all__ = ["Checkpoints", "Part"]


class Part(Protocol):
    """A component with state in the checkpoint: its keys of the runtime part, and how it takes them back."""

    def checkpoint_part(self) -> dict[str, Any]:
        """This component's keys of the runtime part of a checkpoint, as JSON data."""
        ...

    def take_back(self, data: dict[str, Any]) -> None:
        """Set this component's state from the runtime part of a checkpoint (the lock is held)."""
        ...


class Checkpoints:
    """The runtime part of a robot's checkpoints: the parts' state gathered, the file, the engine's text, the restarts.

    ``parts`` are restored in their order; a part that adopts a plan (the
    cycle's) comes last, once the others hold their state.
    """

    def __init__(self, lock: threading.RLock, parts: Sequence[Part] = ()) -> None:
        self.lock = lock
        self.parts = list(parts)
        self.file: CheckpointFile | None = None
        self.engine_text: str | None = None
        """The workflow as last serialized by the host (the engine part of every checkpoint)."""
        self.restarts = 0
        """How many times this robot's process was restarted from a checkpoint."""

    def attach(self, file: CheckpointFile | None) -> None:
        """Keep the checkpoint in ``file`` from now on (None: keep none)."""
        self.file = file

    def keep_engine(self, text: str) -> None:
        """The workflow as the host serialized it now: the engine part of the next checkpoint."""
        self.engine_text = text

    @property
    def writes(self) -> int:
        """Checkpoints written by this process (0 without a file)."""
        return self.file.writes if self.file is not None else 0

    def snapshot(self) -> dict[str, Any]:
        """This robot's mission state as JSON data (the runtime part of a checkpoint): every part's keys."""
        with self.lock:
            out: dict[str, Any] = {"restarts": self.restarts}
            for part in self.parts:
                out.update(part.checkpoint_part())
            return out

    def save(self) -> None:
        """Write the checkpoint (engine as last serialized, runtime as now); nothing without a checkpoint file."""
        if self.file is None or self.engine_text is None:
            return
        with self.lock:
            body = {"engine": self.engine_text, "runtime": self.snapshot()}
            self.file.write(body)

    def restore(self, data: dict[str, Any]) -> dict[str, Any]:
        """Take the runtime part of a checkpoint; returns what was under way (``move``, ``exploring``)."""
        with self.lock:
            self.restarts = int(data.get("restarts", 0)) + 1
            for part in self.parts:
                part.take_back(data)
            return {"move": data.get("move"), "exploring": data.get("exploring")}
