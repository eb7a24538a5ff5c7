"""The robot itself (and the base station): its mission state, its operations, its process.

Modules
-------
executive.robot.runtime
    ``RobotRuntime``: one robot's cycles and messages (the plan and its step, the store, the teammates' reports
    and losses), and the components it is made of.
executive.robot.driving, executive.robot.planning, executive.robot.recovery, executive.robot.couriers,
executive.robot.heartbeat, executive.robot.teammates
    the runtime's components, each owning its own state and seeing the runtime through a narrow protocol of its
    module: ``Driver`` (moves and walks, the way home; ``Course``), ``BasePlanning`` (the base station's
    planning; ``Station``), ``Checkpoints`` (the checkpoint, gathered from each component's ``Part``),
    ``Couriers`` (a courier per cycle, one numbering, routing), ``Heartbeat`` (position reports and the pace of
    the watch; ``Reporter``), ``Teammates`` (what was heard of the teammates, vigil's memory).
executive.robot.state
    ``RobotConfig``: the settings every component reads.
executive.robot.context
    ``TaskContext`` (what a user's operation may use of its robot) and ``MissionContext`` (what the mission's own
    use: the cycle, and the driver and planning through the narrow ``Moves`` and ``Planning``), not the whole runtime.
executive.robot.vigil
    whom a robot still counts on, judged by what crossed the radio against the plan: rules that read a
    ``Sight`` (values the runtime gives) and return decisions the runtime acts on; they write no runtime state.
executive.robot.suspicion
    the suspicion rule as a state machine (``Vigil``, ``Verdict``) and vigil's decisions (``Suspect``,
    ``Cleared``, ``Loss``, ``Returned``, ``MissionOver``).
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
