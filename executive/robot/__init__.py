"""The robot itself (and the base station): its mission state, its operations, its process.

Modules
-------
executive.robot.runtime
    ``RobotRuntime``: one robot's mission state; every operation receives it; cycles and messages.
executive.robot.driving, executive.robot.recovery, executive.robot.planning
    the runtime's other parts: moves and walks; checkpoints; the base station's planning.
executive.robot.state
    ``RobotConfig`` and the runtime's state, declared once for all its parts.
executive.robot.context
    ``TaskContext`` (what a user's operation may use of it) and ``MissionContext`` (what the mission's own use).
executive.robot.vigil
    ``Vigil``: whom a robot still counts on, judged by what crossed the radio against the plan.
executive.robot.suspicion
    the suspicion rule as a state machine (``Vigil``, ``Verdict``) and the ``Loss`` decisions it leads to.
executive.robot.jobs
    ``MoveJob``, ``ExplorationJob``: what a robot runs on worker threads, logged for a restart.
executive.robot.operations
    ``OPERATIONS``: the mission's operations, one per service task of ``bpmn/robot.bpmn``.
executive.robot.host
    ``RobotHost``: the loop that drives the engine, completes pending tasks and keeps the checkpoint.
executive.robot.base_station, executive.robot.policy
    the base station's planning and mission clock; how a policy sets up each cycle.
executive.robot.exploration
    Algorithm 1: exploration beyond a frontier, alone or swapping maps with the teammates in range.
executive.robot.walk_map, executive.robot.swaps
    the map an explorer keeps on its walk (and ``Sighting``, what it sees); what explorers tell each other.
executive.robot.body
    the ``Body`` interface (position, move, sense) and the ``cavex.bodies`` plugins that
    implement it: the seam to a simulator or a real robot.
executive.robot.scenario
    the mission's part of a scenario: team, planner, limits, diagram.
executive.robot.checkpoint
    a robot's checkpoint on disk, written atomically.
executive.robot.trace, executive.robot.process
    executed traces as plans, one robot as an OS process.
executive.robot.event_log, executive.robot.reporting
    a robot process's event log: JSON lines to its file and, live, to ``cavex/<m>/events/<robot>``;
    what it logs beyond the runtime's events (accepted and rejected messages, the base station's map).

Nothing is imported here (SpiffWorkflow, Zenoh and the planner are heavy); import the modules by name.
"""

__all__: list[str] = []
