"""A robot's checkpoint on disk: written atomically, checked on load, with the last good one kept.

A robot process that is killed (``kill -9``, a power cut) and started again
with the same command resumes from its checkpoint (:mod:`executive.robot.runtime`
decides what goes in it: the workflow serialized by SpiffWorkflow's
serializer, the information store, what it has sent and received).

On disk, ``<dir>/<robot>.ckpt`` is one JSON document::

    {"format": "cavex-checkpoint/1", "robot": "r2", "mission": "m-17",
     "sequence": 412, "sha256": "<hex of the body's canonical JSON>", "body": {...}}

Writing goes to a temporary file in the same folder, which is flushed and
fsynced, then the current checkpoint becomes ``<robot>.ckpt.prev``, the
temporary file is renamed into place and the folder is fsynced: at every
moment one complete checkpoint is on disk. Then ``.prev`` is replaced by a
mirror of the new one, the same way, so that a checkpoint damaged later (a bad
disk block, a stray write) loses nothing: between the two renames ``.prev`` is
the one before. Loading checks the format, robot, mission and checksum; a
corrupt or truncated checkpoint is reported (the reason goes to the caller's
log) and the last good one is used instead.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cavex.errors import CheckpointError

__all__ = ["CHECKPOINT_FORMAT", "Checkpoint", "CheckpointFile"]

CHECKPOINT_FORMAT = "cavex-checkpoint/1"

log = logging.getLogger("cavex.checkpoint")


def _canonical(body: Any) -> str:
    """The body's canonical JSON (sorted keys, no spaces): what its checksum is taken of."""
    return json.dumps(body, sort_keys=True, separators=(",", ":"))


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: its body, its sequence number, the file it came from, what was wrong with newer ones."""

    body: dict[str, Any]
    sequence: int
    path: Path
    rejected: tuple[str, ...] = ()
    """Why newer files were not used (each names the file and the reason)."""


class CheckpointFile:
    """The checkpoint of one robot of one mission in folder ``folder``.

    Examples
    --------
    >>> import tempfile
    >>> cp = CheckpointFile(tempfile.mkdtemp(), "r1", "demo")
    >>> cp.write({"k": 3}); cp.write({"k": 4})
    >>> cp.load().body
    {'k': 4}
    >>> _ = cp.path.write_text('{"format": "cavex-checkpoint/1", "rob')  # damaged after it was written
    >>> got = cp.load()
    >>> got.body, got.path.name, got.rejected[0].endswith("is not JSON (truncated or corrupt)")
    ({'k': 4}, 'r1.ckpt.prev', True)
    """

    def __init__(self, folder: str | Path, robot: str, mission: str) -> None:
        self.folder = Path(folder)
        self.robot = robot
        self.mission = mission
        self.path = self.folder / f"{robot}.ckpt"
        self.previous = self.folder / f"{robot}.ckpt.prev"
        self.sequence = 0
        self.writes = 0
        self._lock = threading.Lock()

    def write(self, body: dict[str, Any]) -> None:
        """Replace the checkpoint with ``body`` (JSON-serializable), atomically and durably."""
        with self._lock:
            self.sequence += 1
            canonical = _canonical(body)  # serialized once: the checksum's text is the file's body
            head = {
                "format": CHECKPOINT_FORMAT,
                "robot": self.robot,
                "mission": self.mission,
                "sequence": self.sequence,
                "sha256": _digest(canonical),
            }
            text = f'{json.dumps(head, separators=(",", ":"))[:-1]},"body":{canonical}}}'
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                tmp = self._durable(text)
                if self.path.exists():
                    os.replace(self.path, self.previous)  # from here until the mirror, .prev is one write older
                os.replace(tmp, self.path)
                self._sync_folder()
                os.replace(self._durable(text), self.previous)  # the mirror: a damaged .ckpt loses nothing
                self._sync_folder()
            except OSError as exc:
                raise CheckpointError(str(self.path), f"cannot write: {exc}") from exc
            self.writes += 1

    def _durable(self, text: str) -> Path:
        """``text`` in a temporary file of the folder, flushed and fsynced."""
        tmp = self.folder / f".{self.robot}.ckpt.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        return tmp

    def _sync_folder(self) -> None:
        fd = os.open(self.folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def _read(self, path: Path) -> tuple[dict[str, Any], int]:
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise CheckpointError(str(path), f"cannot read: {exc}") from None
        except UnicodeDecodeError:
            raise CheckpointError(str(path), "is not text (corrupt)") from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError:
            raise CheckpointError(str(path), "is not JSON (truncated or corrupt)") from None
        if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(str(path), f"format is not {CHECKPOINT_FORMAT!r}")
        for key, want in (("robot", self.robot), ("mission", self.mission)):
            if doc.get(key) != want:
                hint = (f" (left by an earlier mission? remove it, or keep this mission's state in another folder, "
                        f"to start {want!r} afresh)" if key == "mission" else "")
                raise CheckpointError(str(path), f"is for {key} {doc.get(key)!r}, not {want!r}{hint}")
        body, seq = doc.get("body"), doc.get("sequence")
        if not isinstance(body, dict) or not isinstance(seq, int):
            raise CheckpointError(str(path), "has no body or sequence")
        if doc.get("sha256") != _digest(_canonical(body)):
            raise CheckpointError(str(path), "checksum does not match its content (corrupt)")
        return body, seq

    def load(self) -> Checkpoint | None:
        """The newest good checkpoint, or None when there is none at all.

        Raises
        ------
        CheckpointError
            when checkpoint files exist but none of them is good.
        """
        with self._lock:
            rejected: list[str] = []
            for path in (self.path, self.previous):
                if not path.exists():
                    continue
                try:
                    body, seq = self._read(path)
                except CheckpointError as exc:
                    rejected.append(str(exc))
                    log.error("checkpoint %s", exc)
                    continue
                self.sequence = max(self.sequence, seq)
                return Checkpoint(body=body, sequence=seq, path=path, rejected=tuple(rejected))
            if rejected:
                raise CheckpointError(str(self.path), "no good checkpoint: " + "; ".join(rejected))
            return None
