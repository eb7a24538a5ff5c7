"""Reading a user's text file, with an error that names the file and says what is wrong.

It needs only the standard library (``planner.validation`` re-exports it), so
a robot process can check its scenario file exists before anything heavy loads.
"""

from __future__ import annotations

from pathlib import Path

from cavex.errors import InvalidInput

__all__ = ["read_text"]


def read_text(path: str | Path) -> str:
    """The UTF-8 text of a file; :class:`InvalidInput` naming the file if it is missing, unreadable or not UTF-8."""
    path = Path(path)
    source = str(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidInput(source, "file not found") from None
    except IsADirectoryError:
        raise InvalidInput(source, "is a directory, not a file") from None
    except UnicodeDecodeError as exc:
        raise InvalidInput(source, f"not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise InvalidInput(source, f"cannot read file: {exc.strerror or exc}") from None
