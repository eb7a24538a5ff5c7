"""The executive: what runs on each robot (and the base station) during a mission.

Communication layer (below the BPMN engine, above the radio)
------------------------------------------------------------
executive.messages
    the wire messages (``cavex-msg/1``): models, ``encode``, ``decode``.
executive.transport
    the ``Transport`` interface and an in-memory network with seeded faults for tests.
executive.store
    ``InformationStore``: the labels a robot holds; map fragments and their merge.
executive.protocol
    ``StepExchange`` / ``Courier``: the communications of a plan step, dependency-driven,
    re-sent until acknowledged, applied once; phase and leader helpers.

The robot itself (imported on demand: SpiffWorkflow, Zenoh and the planner are heavy)
--------------------------------------------------------------------------------------
executive.registry
    ``Registry``, ``Pending``, ``BpmnError``: how service tasks are bound to Python handlers.
executive.engine
    ``RobotEngine``: any BPMN diagram on SpiffWorkflow 3.2, with error boundaries, signals,
    timers and asynchronous tasks.
executive.diagram, executive.spiff, executive.task_events, executive.compaction
    the robot diagram (the shipped one is package data of ``bpmn``), its data contract and the
    checks that reject a bad one; SpiffWorkflow's specs as the engine runs them;
    the events a running engine reports; the task tree kept small for missions of any length.
executive.runtime
    ``RobotRuntime``: one robot's mission state, the context every operation receives.
executive.operations
    ``OPERATIONS``: the mission's operations, one per service task of ``bpmn/robot.bpmn``.
executive.host
    ``RobotHost``: the loop that drives the engine, completes pending tasks and keeps the checkpoint.
executive.exploration
    Algorithm 1: communication-free exploration beyond a frontier.
executive.body
    the ``Body`` interface (position, move, sense) and the ``cavex.bodies`` plugins that
    implement it: the seam to a simulator or a real robot.
executive.scenario
    the mission's part of a scenario: team, planner, limits, diagram.
executive.zenoh_transport, executive.zenoh_config
    the Zenoh transport and the one config builder of every process.
executive.keys, executive.presence
    the mission's key expressions, and a robot's inbox and liveliness token
    (Zenoh only, so a robot process announces itself before loading the rest).
executive.trace, executive.process
    executed traces as plans, one robot as an OS process.
executive.event_log, executive.reporting
    a robot process's event log: JSON lines to its file and, live, to ``cavex/<m>/events/<robot>``;
    what it logs beyond the runtime's events (accepted and rejected messages, the base station's map).

The communication layer's public names are re-exported below, one block per
module, and imported on first use (PEP 562): ``import executive.messages``
then costs only that module, not the protocol, the store and the planner
models behind them, so a robot process starts faster and smaller. A new
module adds its names to the ``TYPE_CHECKING`` imports, to ``__all__`` and to
``_EXPORTS`` the same way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cavex.lazy import lazy_exports

if TYPE_CHECKING:
    from executive.messages import (
        BROADCAST,
        MESSAGE_FORMAT,
        AckMessage,
        HeartbeatMessage,
        InfoMessage,
        Message,
        MessageFactory,
        MessageRef,
        PlanMessage,
        PositionMessage,
        decode,
        encode,
    )
    from executive.protocol import (
        PHASES,
        Courier,
        ExchangeStats,
        Ledger,
        Phase,
        StepExchange,
        leaders,
        phase_of,
        plan_leaders,
        plan_positions,
    )
    from executive.store import InformationStore, MapFragment, MergedMap, NotHeld, merge_fragments
    from executive.transport import (
        Faults,
        InMemoryNetwork,
        InMemoryTransport,
        Transport,
        VirtualClock,
    )

__all__: list[str] = []

# executive.messages
__all__ += [
    "BROADCAST",
    "MESSAGE_FORMAT",
    "AckMessage",
    "HeartbeatMessage",
    "InfoMessage",
    "Message",
    "MessageFactory",
    "MessageRef",
    "PlanMessage",
    "PositionMessage",
    "decode",
    "encode",
]

# executive.transport
__all__ += ["Faults", "InMemoryNetwork", "InMemoryTransport", "Transport", "VirtualClock"]

# executive.store
__all__ += ["InformationStore", "MapFragment", "MergedMap", "NotHeld", "merge_fragments"]

# executive.protocol
__all__ += [
    "PHASES",
    "Courier",
    "ExchangeStats",
    "Ledger",
    "Phase",
    "StepExchange",
    "leaders",
    "phase_of",
    "plan_leaders",
    "plan_positions",
]

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(
        ["BROADCAST", "MESSAGE_FORMAT", "AckMessage", "HeartbeatMessage", "InfoMessage", "Message", "MessageFactory",
         "MessageRef", "PlanMessage", "PositionMessage", "decode", "encode"],
        "executive.messages",
    ),
    **dict.fromkeys(["Faults", "InMemoryNetwork", "InMemoryTransport", "Transport", "VirtualClock"], "executive.transport"),
    **dict.fromkeys(["InformationStore", "MapFragment", "MergedMap", "NotHeld", "merge_fragments"], "executive.store"),
    **dict.fromkeys(
        ["PHASES", "Courier", "ExchangeStats", "Ledger", "Phase", "StepExchange", "leaders", "phase_of", "plan_leaders",
         "plan_positions"],
        "executive.protocol",
    ),
}
"""Each public name and the module that defines it (``tests/test_lazy_imports.py`` keeps it equal to ``__all__``)."""


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
