"""The ``cavex`` command line: one front for planning, checking, running and simulating.

User errors (bad files, infeasible problems, invalid plans) print a clear
message and exit with the status of their :class:`~cavex.errors.CavexError`
class; they never show a traceback.

The application and what its commands share are in :mod:`cavex.cli.application`;
the Planning commands in :mod:`cavex.cli.planning`, the Processes commands in
:mod:`cavex.cli.processes`; the Start here and Experiments commands are here.
Importing this module registers every command, in the order ``--help`` lists them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from cavex import defaults
from cavex.cli import planning, processes  # noqa: F401 - importing them registers their commands on app
from cavex.cli.application import (
    EXPERIMENTS,
    PANELS,
    START_HERE,
    SolverName,
    app,
    checks,
    console,
    err_console,
    user_errors,
    wait_for_signal,
)

__all__ = ["PANELS", "app", "main"]


def _given(ctx: typer.Context) -> set[str]:
    """The options typed on the command line (not left at their defaults), each by its longest flag.

    The parameter source is compared by name: typer may carry its own copy of click's enum.
    """
    given = set()
    for p in ctx.command.params:
        source = ctx.get_parameter_source(p.name) if p.name else None
        if source is not None and source.name in ("COMMANDLINE", "ENVIRONMENT"):
            given.add(max(p.opts, key=len))
    return given


def _run_and_report(scn: Any, scenario_file: Path, base_dir: Optional[Path], log_dir: Path, json_out: Optional[Path],
                    monitor: Any = None) -> Any:
    from cavex.cli.progress import Progress
    from planner import write_json
    from sim.launcher import run_scenario

    def world_up(m: Any) -> None:  # cavex run --monitor: the monitor subscribes before any robot starts
        err_console.print(f"monitor: {monitor.start(m.mission, m.endpoint, log_dir)}", highlight=False)

    try:
        with Progress(err_console, f"mission {scn.name}", every=1.0) as bar:
            bar.update(note="starting processes")
            result = run_scenario(scn, scenario_file, log_dir, base_dir,
                                  progress=lambda cycles, note: bar.update(note=note),
                                  world_up=world_up if monitor is not None else None)
            bar.update(note="done")
    except BaseException:
        if monitor is not None:
            monitor.stop()
        raise
    if json_out is not None:
        write_json(json_out, result)
    console.print(
        f"{result.world}: {result.locations_known_at_base}/{result.locations_total} locations at base, "
        f"complete={result.complete}, robots home={result.robots_home}, {result.cycles} cycle(s), {result.steps} steps, "
        f"home at step {result.home_step}, "
        f"planning {result.planning_seconds_total:.1f} s, wall {result.wall_seconds:.1f} s; logs in {log_dir}",
        highlight=False, soft_wrap=True,
    )
    if json_out is not None:
        err_console.print(f"result: {json_out}", highlight=False, soft_wrap=True)
    if monitor is not None:
        err_console.print(f"monitor: {monitor.url} shows the finished mission (or: cavex monitor {log_dir}); "
                          "Ctrl-C to stop", highlight=False, soft_wrap=True)
        try:
            wait_for_signal()
        finally:
            monitor.stop()
    else:
        err_console.print(f"replay it in the browser: cavex monitor {log_dir}", highlight=False, soft_wrap=True)
    return result


@app.command(rich_help_panel=START_HERE)
@user_errors
def run(
    scenario: Path = typer.Argument(..., help="cavex-scenario/1 file (JSON, or YAML with PyYAML)."),
    json_out: Optional[Path] = typer.Option(None, "-o", "--output", "--json", help="Write the cavex-mission/1 result here."),
    log_dir: Optional[Path] = typer.Option(
        None, "--out-dir", "--log-dir", help="Folder for the event logs (default: out/<scenario name>)."),
    monitor: bool = typer.Option(False, "--monitor", help="Watch it in the browser (prints the URL); "
                                 "after the mission the monitor replays it until Ctrl-C."),
    monitor_port: Optional[int] = typer.Option(None, help="The monitor's port on 127.0.0.1 (default: a free one)."),
) -> None:
    """Run a mission as one OS process per robot, over Zenoh, through the simulated radio."""
    from sim.scenario import load_scenario

    c = checks("cavex run")
    c.file_to_write(json_out, "--output")
    c.folder_to_write(log_dir, "--out-dir")
    c.free_port(monitor_port, "--monitor-port")
    if not monitor:
        c.not_with({"--monitor-port": monitor_port}, "it is the port of the page of --monitor")
    c.done()
    scn, base_dir = load_scenario(scenario)  # checks every diagram it names, before anything is written
    if log_dir is None:
        c.folder_to_write(Path("out") / scn.name, "--out-dir")
        c.done()
    child = None
    if monitor:
        from monitor.command import MonitorChild

        child = MonitorChild(port=monitor_port)
    result = _run_and_report(scn, scenario, base_dir, log_dir or Path("out") / scn.name, json_out, child)
    raise typer.Exit(0 if result.complete else 1)


@app.command("monitor", rich_help_panel=START_HERE)
@user_errors
def monitor_cmd(
    log_dir: Optional[Path] = typer.Argument(None, help="A mission's log folder to replay (cavex run writes out/<name>)."),
    mission: Optional[str] = typer.Option(None, "--mission", help="Follow this live mission (cavex/<mission>/...)."),
    connect: Optional[list[str]] = typer.Option(None, "--connect", help="Zenoh endpoint of its router (repeatable)."),
    port: Optional[int] = typer.Option(None, help="Port of the page (default 8470, or a free one when it is taken)."),
    host: str = typer.Option("127.0.0.1", help="Address to serve on (default: this machine only)."),
    world: Optional[str] = typer.Option(
        None, "--world", help="Live: the world (a file, or a built-in cave name like cave100), to show what is still unknown."),
    seed: int = typer.Option(1, "--seed", help="Live: the seed of a built-in --world cave (the scenario's seed)."),
    diagram: Optional[Path] = typer.Option(None, help="Live: one diagram every robot runs (default: the scenario's)."),
    scenario: Optional[Path] = typer.Option(
        None, "--scenario", help="Live: the mission's scenario, for its team, world and each robot's diagram."),
    key_file: Optional[Path] = typer.Option(None, help="Live: the mission key (else $CAVEX_MISSION_KEY), to mark forgeries."),
    zenoh_file: Optional[Path] = typer.Option(None, "--zenoh-config", help="JSON5 Zenoh config to start from."),
    bpmn_js: Optional[Path] = typer.Option(None, help="bpmn-js's dist folder (default: $CAVEX_BPMN_JS or .tools)."),
    exit_with_parent: bool = typer.Option(False, hidden=True),
) -> None:
    """Watch a mission in the browser: each robot's BPMN task, the cave map, the radio; replay or live.

    With LOG_DIR it replays a finished mission from its folder; with --mission and --connect it follows a live one
    as a read-only Zenoh subscriber (a LOG_DIR or --scenario beside them adds the run's world, team and diagrams).
    """
    from monitor.command import run_monitor

    ground: Any = None
    if world is not None:
        from sim.scenario import world_for

        ground = Path(world) if Path(world).is_file() else world_for(world, seed)
    run_monitor(log_dir, mission, connect or [], host, port, ground, diagram, key_file, zenoh_file, bpmn_js,
                exit_with_parent, announce=lambda text: console.print(text, highlight=False, soft_wrap=True),
                scenario=scenario)


@app.command(rich_help_panel=START_HERE)
@user_errors
def demo(
    json_out: Optional[Path] = typer.Option(
        None, "-o", "--output", "--json", help="Write the cavex-mission/1 result here (default: OUT_DIR/mission.json)."),
    log_dir: Path = typer.Option(Path("out/demo"), "--out-dir", help="Folder for the logs and the result."),
    monitor: bool = typer.Option(False, "--monitor", help="Watch it in the browser (prints the URL); "
                                 "after the mission the monitor replays it until Ctrl-C."),
    monitor_port: Optional[int] = typer.Option(None, help="The monitor's port on 127.0.0.1 (default: a free one)."),
    robots: int = typer.Option(4, help="Mobile robots besides the base station."),
) -> None:
    """The built-in scenario: a generated 100-location tunnel cave, base station plus 4 robots, end to end."""
    from cavex.defaults import MAX_ROBOTS
    from sim.scenario import Scenario

    c = checks("cavex demo")
    c.whole(robots, "--robots", 1, MAX_ROBOTS)
    c.free_port(monitor_port, "--monitor-port")
    if not monitor:
        c.not_with({"--monitor-port": monitor_port}, "it is the port of the page of --monitor")
    c.file_to_write(json_out, "--output")
    c.folder_to_write(log_dir, "--out-dir")
    c.done()
    scn = Scenario(name="demo", world="cave100", seed=defaults.SEED, robots=robots, time_scale=defaults.TIME_SCALE)
    log_dir.mkdir(parents=True, exist_ok=True)
    scenario_file = log_dir / "demo.scenario.json"
    scenario_file.write_text(scn.model_dump_json(indent=1, exclude_none=True))
    child = None
    if monitor:
        from monitor.command import MonitorChild

        child = MonitorChild(port=monitor_port)
    result = _run_and_report(scn, scenario_file, None, log_dir, json_out or log_dir / "mission.json", child)
    raise typer.Exit(0 if result.complete else 1)


@app.command("sim", rich_help_panel=START_HERE)
@user_errors
def sim_cmd(
    ctx: typer.Context,
    world: Optional[str] = typer.Option(
        None, "--world", help="A cavex-world/1 file, or a built-in cave name like cave100 (N locations)."
    ),
    robots: Optional[int] = typer.Option(
        None, "--robots", min=1, help="Number of mobile robots (the base station comes on top)."
    ),
    scenario: Optional[Path] = typer.Option(
        None,
        "--scenario",
        help="Simulate this cavex-scenario/1 as `cavex run` would run it (instead of --world/--robots and the options below).",
    ),
    seed: int = typer.Option(defaults.SEED, "--seed", help="Seed of a built-in cave (reported in the result)."),
    json_out: Optional[Path] = typer.Option(None, "-o", "--output", "--json", help="Write the cavex-mission/1 result here."),
    gif: Optional[Path] = typer.Option(None, "--gif", help="Animate the mission into this GIF."),
    time_limit: float = typer.Option(
        defaults.TIME_LIMIT, "--time-limit", help="Seconds per solver call (the best plan found is kept)."
    ),
    solver: SolverName = typer.Option(SolverName.highs, help="MILP solver."),
    exploration_steps: int = typer.Option(
        defaults.EXPLORATION_STEPS, "--exploration-steps", min=0, help="Each explorer's budget per cycle, out and back."
    ),
    max_cycles: int = typer.Option(defaults.MAX_CYCLES, "--max-cycles", min=1, help="Give up after this many cycles."),
    events: Optional[Path] = typer.Option(None, "--events", help="Write the JSON-lines event log here."),
    policy: str = typer.Option(
        "cavex", "--policy",
        help="cavex (planned cycles, the budget grows with the frontiers' depth), paper (the paper's fixed budget) "
        "or a baseline: sneakernet, relay-chain, rendezvous; or oracle, the reference bound (bound: knows the cave). "
        "With --scenario the scenario's policy field decides.",
    ),
) -> None:
    """Simulate an exploration mission in discrete time (exit 0 complete, 1 not complete)."""
    from cavex.cli.experiments import simulate

    raise typer.Exit(simulate(
        world, robots, scenario, seed, json_out=json_out, gif=gif, time_limit=time_limit, solver=solver.value,
        exploration_steps=exploration_steps, max_cycles=max_cycles, events=events, policy=policy,
        console=console, err=err_console, given=_given(ctx),
    ))


_EXECUTOR = typer.Option("local", "--executor", help="local (a process pool, -j N) or dask (pip install 'cavex\\[dask]').")
_SCHEDULER = typer.Option(None, "--scheduler", help="The Dask scheduler, tcp://HOST:8786 (with --executor dask).")
_JOBS = typer.Option(1, "-j", "--jobs", min=1, help="Local worker processes.")


@app.command("sweep", rich_help_panel=EXPERIMENTS)
@user_errors
def sweep_cmd(
    world: str = typer.Option("cave100", "--world", help="A cavex-world/1 file, or a built-in cave name like cave100."),
    robots: str = typer.Option("1-20", "--robots", help="Team sizes: a range 1-20, a list 1,5,10, or both."),
    seeds: str = typer.Option("1", "--seeds", help="Seeds: a range 1-10 or a list (one generated cave per seed)."),
    out: Path = typer.Option(..., "--out-dir", "--out", help="Folder for results.csv, fig7.png, fig8.png and missions/."),
    time_limit: float = typer.Option(defaults.TIME_LIMIT, "--time-limit", help="Seconds per solver call."),
    solver: SolverName = typer.Option(SolverName.highs, help="MILP solver."),
    exploration_steps: str = typer.Option(
        str(defaults.EXPLORATION_STEPS), "--exploration-steps",
        help="Each explorer's budget per cycle; a list 6,10,16 also draws budget.png.",
    ),
    executor: str = _EXECUTOR,
    scheduler: Optional[str] = _SCHEDULER,
    jobs: int = _JOBS,
    policy: str = typer.Option(
        "cavex", "--policy", help="Planned policy: cavex (budget grows with the frontiers' depth) or paper (fixed budget)."
    ),
) -> None:
    """Run the experiment of the paper's Figures 7 and 8 over team sizes, seeds and exploration budgets."""
    from cavex.cli.experiments import sweep

    raise typer.Exit(sweep(world, robots, seeds, out, budgets=exploration_steps, executor=executor, workers=jobs,
                           scheduler=scheduler, time_limit=time_limit, solver=solver.value, console=console, err=err_console,
                           policy=policy))


@app.command("compare", rich_help_panel=EXPERIMENTS)
@user_errors
def compare_cmd(
    world: str = typer.Option("cave100", "--world", help="A cavex-world/1 file, or a built-in cave name like cave100."),
    robots: str = typer.Option("2-20", "--robots", help="Team sizes: a range 2-20, a list 3,6,10, or both."),
    seeds: str = typer.Option("1-10", "--seeds", help="Seeds: a range or a list (one generated cave per seed)."),
    policies: str = typer.Option(
        "paper,cavex,sneakernet,relay-chain,rendezvous,oracle", "--policies",
        help="Policies, comma-separated. oracle is the reference bound (it knows the cave), not a baseline.",
    ),
    out: Path = typer.Option(
        ..., "--out-dir", "--out", help="Folder for results.csv, coverage.png, data_step.png, latency.png, summary.md."),
    exploration_steps: int = typer.Option(
        defaults.EXPLORATION_STEPS, "--exploration-steps", min=0, help="The planned policies' exploration budget."
    ),
    time_limit: float = typer.Option(defaults.TIME_LIMIT, "--time-limit", help="Seconds per solver call."),
    solver: SolverName = typer.Option(SolverName.highs, help="MILP solver."),
    executor: str = _EXECUTOR,
    scheduler: Optional[str] = _SCHEDULER,
    jobs: int = _JOBS,
    best_tuned: bool = typer.Option(
        False, "--best-tuned",
        help="Also run each baseline at every value of its tuning grid on every mission; the tables and figures add "
        "each baseline at its best value there (POLICY@best, 'best here') beside the one tuned elsewhere.",
    ),
    radio: str = typer.Option("own", "--radio", help="own (the world's radio), range, or tunnel (the SubT model)."),
) -> None:
    """Compare policies, planned and plan-less, on the same worlds and metrics (exit 1 when a mission failed)."""
    from cavex.cli.experiments import compare

    raise typer.Exit(compare(world, robots, seeds, policies, out, executor=executor, workers=jobs, scheduler=scheduler,
                             exploration_steps=exploration_steps, time_limit=time_limit, solver=solver.value,
                             console=console, err=err_console, radio=radio, best_tuned=best_tuned))


@app.command("timeline", rich_help_panel=EXPERIMENTS)
@user_errors
def timeline_cmd(
    source: Path = typer.Argument(
        ..., help="A cavex sim result (written with -o R --events E) or a cavex run log folder.", show_default=False,
    ),
    output: Path = typer.Option(..., "-o", "--output", help="Write the PNG figure here."),
    mission_clock: bool = typer.Option(
        False, "--mission-clock",
        help="A sim result on the mission clock: seconds, each plan's solve time drawn as waiting for a plan.",
    ),
) -> None:
    """Where a mission's time went: one row per robot (moving, exploring, waiting, communicating, home)."""
    from cavex.cli.experiments import timeline

    raise typer.Exit(timeline(source, output, console=console, mission_clock=mission_clock))


def main() -> None:
    """Entry point for ``python -m cavex``."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
