"""The one cycle schedule (planner.schedule) on real cycle plans, clustered and not."""

from __future__ import annotations

import pytest

from cavex.errors import InvalidPlan
from executive.robot.trace import executed_phases
from planner.check import check_plan
from planner.schedule import CycleSchedule
from sim.cave import generate_cave
from sim.mission import Mission


@pytest.fixture(scope="module", params=[("off", "paper"), (2, "paper"), ("off", "cavex"), (2, "cavex")],
                ids=["off-timed", "2-timed", "off-homeward", "2-homeward"])
def cycles(request):
    clusters, policy = request.param
    world = generate_cave(locations=30, seed=2)
    sim = Mission(world, 4, clusters=clusters, time_limit=5, policy=policy)
    sim.run()
    assert all(c.homeward == (policy == "cavex") for c in sim.station.cycles)
    return sim.station.cycles


def test_each_robot_follows_pre_then_explores_then_post(cycles) -> None:
    for cyc in cycles:
        s = CycleSchedule(cyc)
        assert s.last <= (cyc.timing.post_end if cyc.post.plan is not None else cyc.timing.pre_end)
        assert s.last == (cyc.timing.post_end if cyc.post.plan is not None else cyc.timing.pre_end) or s.homeward
        for r in s.robots:
            for k in range(s.last + 1):
                doing = s.activity(r, k)
                if doing == "pre":
                    assert s.position(r, k) == cyc.pre.plan.trajectories[r][min(k, cyc.pre.plan.horizon)]
                elif doing == "post":
                    post = cyc.post.plan.trajectories[r]
                    assert k >= s.rejoin(r) and s.position(r, k) == post[min(k - s.post_offset(r), len(post) - 1)]
                else:
                    assert s.position(r, k) == s.stand(r)
                    a = s.exploration(r)
                    assert doing == "wait" or (a is not None and a.start <= k <= a.start + a.steps)
                to = s.move(r, k)
                assert to is None or (k < s.last and to == s.position(r, k + 1) != s.position(r, k))


def test_messages_of_a_step_are_those_of_both_plans_retimed(cycles) -> None:
    for cyc in cycles:
        s = CycleSchedule(cyc)
        got = sorted((c.t, c.sender, c.receiver, c.info) for k in range(s.last + 1) for c in s.messages(k).communications)
        want = sorted((c.t, c.sender, c.receiver, c.info) for c in cyc.pre.plan.communications)
        if cyc.post.plan is not None:
            want = sorted(want + [(s.post_offset(c.sender) + c.t, c.sender, c.receiver, c.info)
                                  for c in cyc.post.plan.communications])
        assert got == want


def test_a_robots_next_exchange_is_the_first_step_from_k_with_a_message_of_its(cycles) -> None:
    for cyc in cycles:
        s = CycleSchedule(cyc)
        for r in s.robots:
            steps = sorted({k for k in range(s.last + 1) for c in s.messages(k).communications if r in (c.sender, c.receiver)})
            for k in range(s.last + 2):
                assert s.next_exchange(r, k) == next((j for j in steps if j >= k), None)


def test_a_trace_that_follows_the_schedule_is_the_plan_again(cycles) -> None:
    """Records made from the schedule's own positions and messages rebuild both plans exactly."""
    for cyc in cycles:
        s = CycleSchedule(cyc)
        walks = {a.robot: [a.frontier] * (a.steps + 1) for a in cyc.exploration}
        paths = s.paths(walks)
        records = []
        for r in s.robots:
            trace = [{"cycle": cyc.cycle, "k": k, "at": at} for k, at in enumerate(paths[r])
                     if s.activity(r, k) != "exploration"]  # a robot records no step while it walks
            sent = [{"cycle": cyc.cycle, "k": k, "to": c.receiver, "info": c.info}
                    for k in range(s.last + 1) for c in s.messages(k).communications if c.sender == r]
            records.append((r, trace, sent))
        for phase, executed in zip((cyc.pre, cyc.post), executed_phases(cyc, records)):
            if phase.plan is None:
                continue
            assert check_plan(phase.problem, executed).valid
            assert executed.trajectories == phase.plan.trajectories


def test_a_walk_that_does_not_end_at_its_frontier_is_refused(cycles) -> None:
    cyc = next(c for c in cycles if c.exploration)
    a = cyc.exploration[0]
    walks = {x.robot: [x.frontier] * (x.steps + 1) for x in cyc.exploration}
    walks[a.robot] = [a.frontier] * a.steps + ["elsewhere"]
    with pytest.raises(InvalidPlan, match=f"robot '{a.robot}' ends its exploration at 'elsewhere'"):
        CycleSchedule(cyc).paths(walks)


def test_plans_that_contradict_the_cycle_are_an_invalid_plan_naming_the_robot(cycles) -> None:
    """A planner's error (the cycle's own rules broken), not an executive's."""
    cyc = next(c for c in cycles if c.exploration and c.post.plan is not None)
    a = cyc.exploration[0]
    elsewhere = next(v for v in cyc.pre.problem.network.ids if v != a.frontier)
    moved = cyc.model_copy(update={"exploration": [a.model_copy(update={"frontier": elsewhere}), *cyc.exploration[1:]]})
    with pytest.raises(InvalidPlan, match=f"robot '{a.robot}' explores from '{elsewhere}'") as err:
        CycleSchedule(moved)
    assert err.value.violations[0].robots == (a.robot,)
    post = cyc.post.plan
    starts = dict(post.trajectories, **{a.robot: [elsewhere, *post.trajectories[a.robot][1:]]})
    post_phase = cyc.post.model_copy(update={"plan": post.model_copy(update={"trajectories": starts})})
    jumped = cyc.model_copy(update={"post": post_phase})
    with pytest.raises(InvalidPlan, match=f"robot '{a.robot}' ends the pre plan at '{a.frontier}' but starts the post plan at"):
        CycleSchedule(jumped)
