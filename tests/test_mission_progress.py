"""The progress line of ``cavex run``: cycle, the base station's map, the data delivered to it."""

from __future__ import annotations

from sim.launcher import _Status


def test_the_line_follows_the_base_station_s_events() -> None:
    s = _Status()
    assert s.note() == "cycle 0 · 0 map fragments at base (0 locations)"
    assert s.update([{"kind": "planned", "cycle": 1, "known": 3, "frontiers": 2}])
    assert not s.update([{"kind": "task"}, {"kind": "information", "label": "base", "locations": 3, "forks": 0}])
    assert s.update([{"kind": "information", "label": "r1", "locations": 7, "step": 8},
                     {"kind": "information", "label": "r2", "locations": 5, "step": 8},
                     {"kind": "planned", "cycle": 2, "known": 14, "frontiers": 4}])
    assert s.cycle == 2
    assert s.note() == "cycle 2 · 14 locations known, 4 frontiers · 2 map fragments at base (12 locations)"
