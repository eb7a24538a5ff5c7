"""The ``cavex`` command line: one front for planning, checking, running and simulating.

User errors (bad files, infeasible problems, invalid plans) print a clear
message and exit with the status of their :class:`~cavex.errors.CavexError`
class; they never show a traceback.
"""

from __future__ import annotations

import functools
import json
import sys
from enum import Enum
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console
from rich.markup import escape

from cavex.errors import CavexError

__all__ = ["app", "main"]

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="cavex: information-consistent planning and BPMN execution for cave-exploring robot teams.",
)
console = Console()
err_console = Console(stderr=True)


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a :class:`CavexError` into a message on stderr and its exit status."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except CavexError as exc:
            err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, markup=True, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None

    return wrapper


class SchemaName(str, Enum):
    problem = "problem"
    plan = "plan"
    world = "world"
    state = "state"
    cycle = "cycle"
    scenario = "scenario"
    mission = "mission"


class SolverName(str, Enum):
    highs = "highs"
    cbc = "cbc"


@app.command()
@user_errors
def schema(name: SchemaName = typer.Argument(..., help="Which file format.")) -> None:
    """Print the JSON Schema of a cavex file format."""
    from cavex.schemas import schema_for

    print(json.dumps(schema_for(name.value), indent=2))


@app.command()
@user_errors
def check(
    problem: Path = typer.Argument(..., help="cavex-problem/1 file."),
    plan: Path = typer.Argument(..., help="cavex-plan/1 file."),
) -> None:
    """Check a plan against every rule of spec section 3 (exit 0 valid, 1 invalid)."""
    from planner import load_plan, load_problem
    from planner.check import check_plan

    report = check_plan(load_problem(problem), load_plan(plan))
    if report.valid:
        console.print(
            f"valid: cost {report.cost.total:.6g} (mobility {report.cost.mobility:.6g}, "
            f"communication {report.cost.communication:.6g}), reward {report.reward:.6g}, "
            f"objective {report.objective:.6g}",
            highlight=False,
            soft_wrap=True,
        )
        return
    for v in report.violations:
        print(str(v))
    raise typer.Exit(1)


@app.command()
@user_errors
def plan(
    problem: Path = typer.Argument(..., help="cavex-problem/1 file."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Write the plan here (default: stdout)."),
    solver: SolverName = typer.Option(SolverName.highs, help="MILP solver."),
    time_limit: Optional[float] = typer.Option(None, help="Stop the solver after this many seconds."),
    gap: Optional[float] = typer.Option(None, help="Relative MIP gap to stop at (default: prove optimality)."),
    png: Optional[Path] = typer.Option(None, help="Draw the network and trajectories to this PNG."),
    gif: Optional[Path] = typer.Option(None, help="Animate the plan step by step into this GIF."),
) -> None:
    """Find an optimal information-consistent plan with the MILP."""
    from planner import dump_model, load_problem, write_json
    from planner.milp import solve

    prob = load_problem(problem)
    result = solve(prob, solver=solver.value, time_limit=time_limit, gap=gap)
    if output is None:
        print(json.dumps(dump_model(result), indent=1))
    else:
        write_json(output, result)
    s = result.solver
    err_console.print(
        f"plan: horizon {result.horizon}, objective {result.objective:.6g} "
        f"({s.status if s else '?'}, gap {s.gap if s and s.gap is not None else '-'}, "
        f"{s.seconds if s else 0:.2f} s with {s.name if s else '?'})",
        highlight=False,
    )
    _pictures(prob, result, png, gif)


def _pictures(prob: Any, result: Any, png: Optional[Path], gif: Optional[Path]) -> None:
    if png is not None or gif is not None:
        from planner import draw

        if png is not None:
            draw.plan_png(prob, result, png)
            err_console.print(f"picture: {png}")
        if gif is not None:
            draw.plan_gif(prob, result, gif)
            err_console.print(f"animation: {gif}")


@app.command()
@user_errors
def cave(
    output: Path = typer.Option(..., "-o", "--output", help="Write the cavex-world/1 file here."),
    locations: int = typer.Option(100, help="Number of locations; location 0 is the base at the entrance."),
    seed: int = typer.Option(0, help="Random seed: the same arguments give the same cave."),
    spacing: float = typer.Option(50.0, help="Metres between neighbouring locations along a tunnel."),
    radio_range: Optional[float] = typer.Option(
        None, help="Radio range in metres along straight tunnel stretches (default: neighbours only)."
    ),
    png: Optional[Path] = typer.Option(None, help="Draw the cave to this PNG."),
    name: Optional[str] = typer.Option(None, help="World name (default cave<N>-s<seed>)."),
) -> None:
    """Generate a tunnel-like cave world: a main tunnel from the base with forking side branches."""
    from planner import write_json
    from sim.cave import cave_depth, generate_cave, tunnel_frontiers

    world = generate_cave(locations, seed=seed, spacing=spacing, radio_range=radio_range, name=name)
    write_json(output, world)
    net = world.network
    tips = tunnel_frontiers(world)
    console.print(
        f"{world.name}: {len(net.locations)} locations, {len(net.mobility_edges)} mobility edges, "
        f"{len(net.communication_edges)} communication edges, depth {cave_depth(world):.0f} m, "
        f"{len(tips)} branch tips -> {output}",
        highlight=False,
        soft_wrap=True,
    )
    if png is not None:
        from planner.draw import network_png

        marks = {tip: "orange" for tip in tips} | {world.base: "red"}
        network_png(net, png, title=f"{world.name} (base red, branch tips orange)", highlight=marks)
        console.print(f"picture: {png}", highlight=False)


@app.command("plan-cycle")
@user_errors
def plan_cycle_cmd(
    state: Path = typer.Argument(..., help="cavex-state/1 file: the base station's map, frontiers and robots."),
    output: Path = typer.Option(..., "-o", "--output", help="Write the cavex-cycle/1 plan here."),
    solver: SolverName = typer.Option(SolverName.highs, help="MILP solver."),
    time_limit: float = typer.Option(30.0, help="Seconds per solver call (the best plan found is kept)."),
    clusters: str = typer.Option("auto", help="auto, off, or a number of clusters."),
    png: Optional[Path] = typer.Option(None, help="Draw both phases' trajectories to this PNG."),
) -> None:
    """Plan one mission cycle: pre-exploration, exploration assignment, post-exploration."""
    from planner import write_json
    from planner.cycle import check_cycle, load_state, plan_cycle

    if clusters not in ("auto", "off") and not clusters.isdigit():
        from cavex.errors import InvalidInput

        raise InvalidInput("--clusters", f"expected auto, off or a whole number, got {clusters!r}")
    mode: Any = int(clusters) if clusters.isdigit() else clusters
    cyc = plan_cycle(load_state(str(state)), solver=solver.value, time_limit=time_limit, clusters=mode)
    problems = check_cycle(cyc)
    if problems:  # pragma: no cover - the planner verifies its plans
        from cavex.errors import InvalidPlan, Violation

        raise InvalidPlan([Violation(0, p) for p in problems])
    write_json(output, cyc)
    t = cyc.timing
    err_console.print(
        f"cycle {cyc.cycle}: pre 0..{t.pre_end}, explore {t.exploration_start}..{t.exploration_end} "
        f"({len(cyc.exploration)} explorers), post {t.post_start}..{t.post_end}; "
        f"{cyc.clusters} cluster(s), planned in {cyc.planning_seconds:.2f} s -> {output}",
        highlight=False,
    )
    if png is not None:
        from planner import draw

        draw.cycle_png(cyc, png)
        err_console.print(f"picture: {png}")


def _wait_for_signal() -> None:
    """Block the main thread until SIGINT or SIGTERM (see :func:`executive.zenoh_transport.install_signal_handlers`)."""
    import threading

    from executive.zenoh_transport import install_signal_handlers

    stop = threading.Event()
    restore = install_signal_handlers(stop.set)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        restore()


@app.command("world")
@user_errors
def world_cmd(
    world_file: Path = typer.Argument(..., help="cavex-world/1 file: the ground truth."),
    mission: str = typer.Option(..., "--mission", help="Mission id: the prefix of every key (cavex/<mission>/...)."),
    connect: list[str] = typer.Option(..., "--connect", help="Hub endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)."),
    time_scale: float = typer.Option(1.0, help="Wall seconds per simulated second (0: moves are instant)."),
    faults: Optional[Path] = typer.Option(None, help="Radio fault injection file (RadioFaults JSON)."),
    log_dir: Optional[Path] = typer.Option(None, help="Write the radio's decision log (radio.jsonl) here."),
    robot: Optional[list[str]] = typer.Option(None, "--robot", help="Place this robot at the base now (repeatable)."),
    zenoh_file: Optional[Path] = typer.Option(None, "--zenoh-config", help="JSON5 Zenoh config to start from."),
) -> None:
    """Run the simulated world and its radio medium until Ctrl-C / SIGTERM.

    The radio lives inside this process, so positions have one authority and
    each message is judged at the step it was sent.
    """
    from executive.zenoh_config import open_session, zenoh_config
    from sim.radio import load_faults
    from sim.world import load_world
    from sim.world_service import WorldService

    world = load_world(world_file)
    fault_model = load_faults(faults) if faults is not None else None
    if time_scale < 0:
        raise CavexError(f"--time-scale must be >= 0, got {time_scale}")
    session = open_session(zenoh_config("client", connect=connect, config_file=zenoh_file), "world session")
    try:
        service = WorldService(
            session, world, mission, time_scale=time_scale, faults=fault_model, log_dir=log_dir, robots=robot or ()
        )
        try:
            where = f", radio log {service.log_path}" if service.log_path else ""
            console.print(
                f"world {world.name or world_file.name} for mission {mission} on {', '.join(connect)} "
                f"(move {service.move_seconds:g} s{where}); Ctrl-C to stop",
                highlight=False,
                soft_wrap=True,
            )
            _wait_for_signal()
        finally:
            service.close()
            s = service.radio.stats
            err_console.print(
                f"world stopped: radio received {s.received}, forwarded {s.forwarded}, dropped {s.dropped} "
                f"{dict(s.reasons)}",
                highlight=False,
                soft_wrap=True,
            )
    finally:
        session.close()


@app.command("radio")
def radio_cmd() -> None:
    """The radio medium runs inside the world process: use `cavex world`."""
    console.print(
        "the radio medium runs inside the world process (one authority for positions): "
        "start it with `cavex world WORLD.json --mission ID --connect ENDPOINT [--faults FILE] [--log-dir DIR]`",
        highlight=False,
        soft_wrap=True,
    )


@app.command("hub")
@user_errors
def hub_cmd(
    port: Optional[int] = typer.Option(None, help="TCP port on 127.0.0.1 (default: a free one)."),
) -> None:
    """Run the Zenoh router every cavex process connects to, until Ctrl-C / SIGTERM; prints its endpoint."""
    from sim.hub import start_router

    session, endpoint = start_router(port)
    try:
        print(endpoint, flush=True)
        _wait_for_signal()
    finally:
        session.close()
    err_console.print(f"hub {endpoint} stopped", highlight=False)


def main() -> None:
    """Entry point for ``python -m cavex``."""
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
