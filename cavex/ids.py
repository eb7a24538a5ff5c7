"""The one pattern every id matches: robots, locations, labels, missions.

It lives apart from the pydantic models that use it (``planner.validation``
re-exports it) so that code which only needs to check an id, such as a robot
announcing itself on the network before anything else is loaded, does not
import pydantic.
"""

from __future__ import annotations

__all__ = ["ID_PATTERN"]

ID_PATTERN = r"^[A-Za-z0-9_.:-]{1,64}$"
"""1 to 64 letters, digits, ``_``, ``.``, ``:`` or ``-``; no ``/`` or ``*``, so an id is always one key chunk."""
