"""The mission monitor: each robot's BPMN task, the cave map and the radio, live or replayed, in the browser.

monitor.logs, monitor.lines
    a log folder (``cavex run``'s) read into the mission model and one timeline of events; one log line
    taken in, or the reason it is left out (the monitor trusts nothing in a log).
monitor.activity
    what each robot did over time, in the activities of :mod:`sim.activity`.
monitor.reducer
    the one state reducer: events in, the mission's state at a time out.
monitor.timeline
    the events in time order, with snapshots for seeking; live feeds append to it.
monitor.view
    the JSON of ``/api/mission`` and ``/api/state``.
monitor.live
    a read-only Zenoh subscriber on ``cavex/<mission>/**`` that feeds a timeline.
monitor.diagram
    the diagram drawn as SVG from its own BPMN DI (when bpmn-js is not installed).
monitor.server, monitor.guard
    the Starlette app: the page, the JSON endpoints and a server-sent event stream; what it checks of
    every request, and the security headers of every answer.
monitor.command
    ``cavex monitor`` and ``cavex run --monitor``.
monitor.browser
    headless Chromium over the DevTools protocol (the browser test, the benchmark, screenshots).
"""

__all__: list[str] = []
