"""Pictures of plans and networks (planner.draw): real PNG and GIF files, the right number of frames."""

from __future__ import annotations

import random
import subprocess
import sys
import time
from pathlib import Path

import pytest
from PIL import Image

from bench.cases import pre_exploration_case
from cavex.errors import InvalidInput
from planner.draw import network_png, plan_gif, plan_png
from planner.files import load_plan, load_problem
from planner.plan import Plan
from planner.problem import Problem
from sim import generate_cave, tunnel_frontiers

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GIF_MAGIC = (b"GIF87a", b"GIF89a")
EXAMPLES = ("fork-pre", "fork-post")


def example(folder: Path, name: str) -> tuple[Problem, Plan]:
    return load_problem(folder / f"{name}.problem.json"), load_plan(folder / f"{name}.plan.json")


def waiting_plan(problem: Problem, horizon: int, walk: random.Random | None = None) -> Plan:
    """Every robot waits (or, with ``walk``, wanders along mobility edges); the base hands out m at t = 0."""
    mob = problem.network.mobility
    trajectories = {}
    for r in problem.robots:
        path = [r.start]
        for _ in range(horizon):
            here = path[-1]
            options = sorted(mob.successors(here)) if walk and not r.static else []
            path.append(walk.choice(options) if options else here)
        trajectories[r.id] = path
    masters = set(problem.masters)
    comms = [
        {"t": 0, "from": sorted(masters)[0], "to": r, "info": "m"} for r in problem.robot_ids if masters and r not in masters
    ]
    return Plan.model_validate(
        {
            "format": "cavex-plan/1",
            "problem": problem.name,
            "horizon": horizon,
            "trajectories": trajectories,
            "communications": comms,
            "cost": {"mobility": 0.0, "communication": 0.0, "total": 0.0},
            "reward": 0.0,
            "objective": 0.0,
        }
    )


# ------------------------------------------------------------------ PNG
@pytest.mark.parametrize("name", EXAMPLES)
def test_plan_png_writes_a_png(examples: Path, tmp_path: Path, name: str) -> None:
    problem, plan = example(examples, name)
    out = plan_png(problem, plan, tmp_path / "sub" / f"{name}.png")
    assert out == tmp_path / "sub" / f"{name}.png"
    assert out.read_bytes()[:8] == PNG_MAGIC
    with Image.open(out) as im:
        assert im.format == "PNG"
        width, height = im.size
    assert width >= 400 and height >= 150


def test_network_png_of_a_cave_with_highlights(tmp_path: Path) -> None:
    world = generate_cave(100, seed=0)
    marks = {tip: "orange" for tip in tunnel_frontiers(world)} | {"0": "red"}
    out = network_png(world.network, tmp_path / "cave.png", title=world.name, highlight=marks)
    assert out.read_bytes()[:8] == PNG_MAGIC
    with Image.open(out) as im:
        assert min(im.size) >= 300


def test_network_png_rejects_unknown_highlight(tmp_path: Path) -> None:
    world = generate_cave(10, seed=0)
    with pytest.raises(InvalidInput) as exc:
        network_png(world.network, tmp_path / "x.png", highlight={"nowhere": "red"})
    assert [e.path for e in exc.value.errors] == ["highlight"]
    assert not (tmp_path / "x.png").exists()


def test_a_plan_that_does_not_fit_the_problem_is_refused(examples: Path, tmp_path: Path) -> None:
    problem, plan = example(examples, "fork-pre")
    broken = plan.model_copy(update={"trajectories": {k: v for k, v in plan.trajectories.items() if k != "r2"}})
    with pytest.raises(InvalidInput) as exc:
        plan_png(problem, broken, tmp_path / "x.png")
    assert [e.path for e in exc.value.errors] == ["trajectories.r2"]


# ------------------------------------------------------------------ GIF
@pytest.mark.parametrize(("name", "frames_per_step"), [("fork-pre", 4), ("fork-post", 4), ("fork-pre", 1)])
def test_plan_gif_has_one_frame_per_substep(examples: Path, tmp_path: Path, name: str, frames_per_step: int) -> None:
    problem, plan = example(examples, name)
    out = plan_gif(problem, plan, tmp_path / f"{name}.gif", fps=3, frames_per_step=frames_per_step)
    assert out.read_bytes()[:6] in GIF_MAGIC
    with Image.open(out) as im:
        assert im.n_frames == plan.horizon * frames_per_step + 1
        first = im.convert("RGB").tobytes()
        im.seek(im.n_frames - 1)
        last = im.convert("RGB").tobytes()
        assert im.info.get("duration") == pytest.approx(1000 / 3, abs=10)  # GIF counts centiseconds
    assert first != last


def test_plan_gif_keeps_frames_when_nobody_moves(examples: Path, tmp_path: Path) -> None:
    problem, _ = example(examples, "fork-pre")
    plan = waiting_plan(problem, 3)
    with Image.open(plan_gif(problem, plan, tmp_path / "still.gif", frames_per_step=4)) as im:
        assert im.n_frames == 3 * 4 + 1  # identical frames would be merged by the GIF writer


def test_plan_gif_of_a_zero_horizon_plan_is_one_frame(examples: Path, tmp_path: Path) -> None:
    problem, _ = example(examples, "fork-pre")
    with Image.open(plan_gif(problem, waiting_plan(problem, 0), tmp_path / "t0.gif")) as im:
        assert im.n_frames == 1


@pytest.mark.parametrize("bad", [{"fps": 0}, {"frames_per_step": 0}, {"frames_per_step": 1.5}])
def test_plan_gif_rejects_bad_timing(examples: Path, tmp_path: Path, bad: dict) -> None:
    problem, plan = example(examples, "fork-pre")
    with pytest.raises(InvalidInput) as exc:
        plan_gif(problem, plan, tmp_path / "x.gif", **bad)
    assert [e.path for e in exc.value.errors] == list(bad)


def test_large_plan_gif_renders_in_seconds(tmp_path: Path) -> None:
    problem = pre_exploration_case(generate_cave(100, seed=0), robots=10, horizon=16)
    plan = waiting_plan(problem, 16, walk=random.Random(4))
    start = time.perf_counter()
    out = plan_gif(problem, plan, tmp_path / "big.gif")
    elapsed = time.perf_counter() - start
    with Image.open(out) as im:
        assert im.n_frames == 16 * 4 + 1
    assert elapsed < 20.0  # about 2 s alone on one core; generous for a shared machine


def test_drawing_leaves_pyplot_alone(tmp_path: Path, examples: Path) -> None:
    script = (
        "import sys\n"
        "from planner.files import load_plan, load_problem\n"
        "from planner.draw import plan_gif, plan_png\n"
        f"p = load_problem({str(examples / 'fork-post.problem.json')!r})\n"
        f"q = load_plan({str(examples / 'fork-post.plan.json')!r})\n"
        f"plan_png(p, q, {str(tmp_path / 'a.png')!r}); plan_gif(p, q, {str(tmp_path / 'a.gif')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
