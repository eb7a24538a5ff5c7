"""The robot mission executive: the real engine on the real diagram, with small scripted handlers.

The scripted robot is tests/engine_mission.py; diagrams, the registry and loading are tests/test_engine_binding.py.
"""

from __future__ import annotations

import itertools
import json
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest

from cavex.errors import ExecutiveError, InvalidInput
from executive.workflow.engine import (
    MISSION_OPERATIONS,
    RobotEngine,
)
from executive.workflow.registry import BpmnError, Pending, Registry
from tests.engine_mission import Robot, cycle_ops, drive, kinds, mission_registry, new_engine, step_ops


def test_leader_runs_two_cycles_then_the_terminate_end_event_ends_the_mission() -> None:
    robot = Robot(leader=True, steps=2, cycles=2)
    engine = new_engine(robot)
    engine.start({})
    events = drive(engine)

    assert engine.is_completed()
    assert robot.ops() == cycle_ops(2) + cycle_ops(2)
    assert [c for op, c in robot.calls if op == "plan_cycle"] == [{"cycle": 0}, {"cycle": 1}]
    assert kinds(events, "Task_leader") == ["started", "finished/ok"] * 2
    assert kinds(events, "Task_finished_q").count("finished/error") == 2  # PLAN_NOT_FINISHED once per cycle
    assert kinds(events, "End_mission") == ["started", "finished/ok"]
    # the background Information Storage task ran the whole mission and was ended by the terminate event
    assert kinds(events, "Task_store_information") == ["started", "pending", "cancelled"]
    assert events[-1]["kind"] == "completed"
    assert engine.data["mission_over"] is True and engine.data["cycle"] == 2


def test_non_leader_takes_the_error_boundary_and_waits_for_the_plan() -> None:
    robot = Robot(leader=False, steps=1, cycles=1, pending={"wait_for_plan"})
    engine = new_engine(robot)
    engine.start({})
    events = engine.pump()

    assert robot.ops() == ["is_leader", "wait_for_plan"]
    (waiting,) = engine.pending("wait_for_plan")
    assert waiting.element == "Task_wait_plan" and waiting.info == {"waiting_for": "plan", "cycle": 0}
    leader = [e for e in events if e.get("element") == "Task_leader" and e["kind"] == "finished"]
    assert leader[0]["outcome"] == "error" and leader[0]["code"] == "NOT_LEADER"
    assert engine.data["not_leader"] == {"code": "NOT_LEADER", "message": "another robot leads", "leader": "r0"}

    assert engine.complete(waiting.task_id, {"cycle": 1, "step": 0, "mission_over": True}) is True
    assert engine.complete(waiting.task_id, {}) is False  # not pending any more
    drive(engine)
    assert engine.is_completed()
    assert robot.ops() == cycle_ops(1, leader=False)
    assert "plan_cycle" not in robot.ops()


def test_exploring_robot_explores_then_returns_and_asks_explore_again() -> None:
    robot = Robot(steps=2, explore_at={1})
    engine = new_engine(robot)
    engine.start({"exploration_timer": "PT0.03S"})  # with PT0S the timer would end exploration before it began
    events = drive(engine)

    assert robot.ops() == [
        "is_leader", "plan_cycle",
        *step_ops(0),
        "should_explore", "explore", "return_to_frontier",  # Explore? OK at step 1
        *step_ops(1),  # back at Explore?, which now says no
    ]
    assert kinds(events, "Timer_exploration") == ["started", "finished/ok"]
    assert kinds(events, "Task_explore") == ["started", "finished/ok"]
    assert engine.data["explored_at"] == 1


def test_finished_plan_ebe_loops_back_to_explore_until_the_plan_is_done() -> None:
    robot = Robot(steps=4)
    engine = new_engine(robot)
    engine.start({})
    events = drive(engine)
    finished = [e for e in events if e.get("element") == "Task_finished_q" and e["kind"] == "finished"]
    assert [e["outcome"] for e in finished] == ["error", "error", "error", "ok"]
    assert [c["step"] for op, c in robot.calls if op == "plan_finished"] == [1, 2, 3, 4]
    assert [c["step"] for op, c in robot.calls if op == "should_explore"] == [0, 1, 2, 3]


def test_bpmn_error_without_a_catching_boundary_fails_the_pump_naming_the_task() -> None:
    ops = mission_registry()

    def communicate(ctx: Robot, step: int) -> None:
        raise BpmnError("RADIO_DOWN", "no link")

    ops.register("communicate", communicate, replace=True)
    engine = RobotEngine(ops, Robot())
    engine.start({})
    with pytest.raises(ExecutiveError) as info:
        engine.pump()
    msg = str(info.value)
    assert "Task_communicate" in msg and "RADIO_DOWN" in msg and "no error boundary" in msg


def test_a_failing_handler_is_reported_as_an_executive_error_event() -> None:
    ops = mission_registry()
    ops.register("plan_cycle", lambda ctx, cycle: 1 / 0, replace=True)
    seen: list[dict[str, Any]] = []
    engine = RobotEngine(ops, Robot(), on_event=seen.append)
    engine.start({})
    with pytest.raises(ExecutiveError, match=r"plan_cycle.*ZeroDivisionError"):
        engine.pump()
    assert [e["kind"] for e in seen if e.get("element") == "Task_cops"] == ["started", "error"]


def test_pending_task_can_be_failed_into_its_error_boundary() -> None:
    robot = Robot(leader=True, steps=1, pending={"is_leader"})
    engine = new_engine(robot)
    engine.start({})
    engine.pump()
    (question,) = engine.pending("is_leader")
    assert engine.fail(question.task_id, "NOT_LEADER", "decided by the base") is True
    drive(engine)
    assert robot.ops() == cycle_ops(1, leader=False)
    assert engine.fail(question.task_id, "NOT_LEADER") is False  # no longer pending

    other = new_engine(Robot(pending={"is_leader"}))
    other.start({})
    other.pump()
    with pytest.raises(ExecutiveError, match=r"NO_SUCH_CODE.*catching here: NOT_LEADER"):
        other.fail(other.pending("is_leader")[0].task_id, "NO_SUCH_CODE")


def test_pending_exploration_is_cancelled_by_the_exploration_over_signal() -> None:
    robot = Robot(steps=1, explore_at={0}, pending={"explore"})
    engine = new_engine(robot)
    engine.start({"exploration_timer": "PT0.05S"})
    events = engine.pump()
    (exploring,) = engine.pending("explore")
    assert exploring.info == {"frontier": "f0"}
    events += drive(engine)

    assert engine.is_completed()
    assert kinds(events, "Task_explore") == ["started", "pending", "cancelled"]
    assert kinds(events, "Boundary_exploration_over") == ["started", "finished/ok"]
    assert kinds(events, "Throw_exploration_over") == ["started", "finished/ok"]
    assert engine.complete(exploring.task_id, {"late": True}) is False  # ignored: cancelled meanwhile
    assert robot.ops()[2:6] == ["should_explore", "explore", "return_to_frontier", "should_explore"]


def test_exploration_completed_early_still_lasts_the_exploration_timer() -> None:
    robot = Robot(steps=1, explore_at={0}, pending={"explore"})
    engine = new_engine(robot)
    engine.start({"exploration_timer": "PT0.15S"})
    engine.pump()
    (exploring,) = engine.pending("explore")
    t0 = time.monotonic()
    assert engine.complete(exploring.task_id, {"found": 3}) is True
    events = drive(engine)
    assert robot.stamps["return_to_frontier"][0] - t0 >= 0.12
    assert kinds(events, "Task_explore") == ["finished/ok"]
    # nothing waits for the timer's signal any more: it is reported for the host to relay or ignore
    assert any(e["kind"] == "signal" and e["name"] == "exploration_over" for e in events)
    assert engine.data["found"] == 3


def test_a_signal_sent_before_anyone_waits_is_kept_until_the_boundary_waits() -> None:
    robot = Robot(steps=1, explore_at={0}, pending={"explore"})
    engine = new_engine(robot)
    assert engine.send_signal("exploration_over", {"by": "base"}) is False  # not started: kept in the mailbox
    engine.start({"exploration_timer": "PT0.3S"})
    t0 = time.monotonic()
    events = engine.pump()
    assert engine.mailbox == []
    assert any(e["kind"] == "delivered" and e["name"] == "exploration_over" for e in events)
    cancelled = [e for e in events if e.get("element") == "Task_explore" and e["kind"] == "cancelled"]
    assert cancelled and time.monotonic() - t0 < 0.25  # interrupted at once, not by the timer
    drive(engine)
    assert engine.is_completed()


def test_timers_make_each_step_last_at_least_the_action_time() -> None:
    robot = Robot(steps=3)
    engine = new_engine(robot)
    engine.start({"action_timer": "PT0.06S"})
    t0 = time.monotonic()
    engine.pump()
    due = engine.next_due()
    assert due is not None and 0 < (due - datetime.now(UTC)).total_seconds() <= 0.06
    drive(engine)
    moves, checks = robot.stamps["transition"], robot.stamps["plan_finished"]
    assert len(moves) == len(checks) == 3
    # Finished Plan? waits for the Action Timer, which starts with the step, after the last step's check (the
    # first after t0): so each check comes at least the action time after the one before, however late the
    # move's own stamp is taken (CI, under load: a move stamped 10 ms into its step)
    assert all(b - a >= 0.055 for a, b in itertools.pairwise([t0, *checks]))
    assert all(m <= c for m, c in zip(moves, checks)) and all(c <= m for c, m in zip(checks, moves[1:]))
    assert time.monotonic() - t0 >= 3 * 0.055
    assert engine.next_due() is None


def test_save_and_restore_mid_mission_resume_where_they_stopped() -> None:
    reference = Robot(leader=False, steps=2, cycles=2, pending={"wait_for_plan"})
    ref_engine = new_engine(reference)
    ref_engine.start({"action_timer": "PT0.02S"})
    drive(ref_engine, on_pending=lambda e, p: e.complete(p.task_id, reference.plan(p.info["cycle"])))

    first = Robot(leader=False, steps=2, cycles=2, pending={"wait_for_plan"})
    engine = new_engine(first)
    engine.start({"action_timer": "PT0.02S"})
    drive(engine, on_pending=lambda e, p: e.complete(p.task_id, first.plan(p.info["cycle"])),
          until=lambda e: len(first.ops()) >= 5)
    engine.pump()
    saved = engine.serialize()
    assert json.loads(saved)["format"] == "cavex-engine/1"

    second = Robot(leader=False, steps=2, cycles=2, pending={"wait_for_plan"})
    restored = RobotEngine.restore(saved, mission_registry(), second, required=MISSION_OPERATIONS)
    assert [p.element for p in restored.pending()] == [p.element for p in engine.pending()]
    drive(restored, on_pending=lambda e, p: e.complete(p.task_id, second.plan(p.info["cycle"])))

    assert restored.is_completed()
    assert first.ops() + second.ops() == reference.ops()
    assert restored.data["cycle"] == 2


def test_restore_keeps_a_waiting_timer_and_its_due_time() -> None:
    robot = Robot(steps=1)
    engine = new_engine(robot)
    engine.start({"action_timer": "PT0.2S"})
    engine.pump()
    due = engine.next_due()
    restored = RobotEngine.restore(engine.serialize(), mission_registry(), robot)
    assert restored.next_due() == due
    drive(restored)
    assert restored.is_completed()
    assert datetime.now(UTC) >= due


def test_restore_after_many_compactions_continues_the_loop() -> None:
    robot = Robot(steps=300)
    engine = new_engine(robot)
    engine.start({})
    engine.pump(max_tasks=2500)  # about 140 plan steps: the tree has been compacted many times
    done = robot.ops().count("transition")
    assert 50 < done < 300 and engine.compactions > 10
    again = Robot(steps=300)
    restored = RobotEngine.restore(engine.serialize(), mission_registry(), again)
    drive(restored)
    assert restored.is_completed()
    assert done + again.ops().count("transition") == 300
    assert restored.data["step"] == 300


def test_restore_rejects_text_that_is_not_a_saved_engine() -> None:
    with pytest.raises(InvalidInput, match="saved engine"):
        RobotEngine.restore('{"format": "cavex-plan/1"}', mission_registry())


def test_events_carry_kind_time_and_element_and_are_json() -> None:
    lines: list[str] = []
    engine = new_engine(Robot(steps=1, explore_at={0}), on_event=lambda e: lines.append(json.dumps(e)))
    engine.start({"exploration_timer": "PT0.01S"})
    drive(engine)
    events = [json.loads(line) for line in lines]
    assert events and all("kind" in e and "time" in e for e in events)
    task_events = [e for e in events if "task" in e]
    assert all({"element", "name", "type"} <= e.keys() for e in task_events)
    names = {e["name"] for e in task_events}
    assert {"Leader?", "COPS", "Explore?", "Exploration Action", "Transit to Return Node", "Exploration Timer",
            "Communication Action", "Transition Action", "Action Timer", "Finished Plan?"} <= names
    assert {e["type"] for e in task_events} >= {"ServiceTask", "ParallelGateway", "IntermediateCatchEvent"}


# ---------------------------------------------------------------- subprocesses (user diagrams)

SUBPROCESS_DIAGRAM = """<?xml version="1.0" encoding="UTF-8"?>
<bpmn:definitions xmlns:bpmn="http://www.omg.org/spec/BPMN/20100524/MODEL"
    xmlns:spiffworkflow="http://spiffworkflow.org/bpmn/schema/1.0/core" id="D" targetNamespace="t">
  <bpmn:error id="Error_work" errorCode="WORK_FAILED">
    <bpmn:extensionElements><spiffworkflow:variableName>work_error</spiffworkflow:variableName></bpmn:extensionElements>
  </bpmn:error>
  <bpmn:signal id="Signal_abort" name="abort" />
  <bpmn:process id="phase" isExecutable="true">
    <bpmn:startEvent id="S"><bpmn:outgoing>f1</bpmn:outgoing></bpmn:startEvent>
    <bpmn:sequenceFlow id="f1" sourceRef="S" targetRef="Sub" />
    <bpmn:subProcess id="Sub" name="Phase">
      <bpmn:incoming>f1</bpmn:incoming><bpmn:outgoing>f2</bpmn:outgoing>
      <bpmn:startEvent id="S2"><bpmn:outgoing>g1</bpmn:outgoing></bpmn:startEvent>
      <bpmn:sequenceFlow id="g1" sourceRef="S2" targetRef="Work" />
      <bpmn:serviceTask id="Work" name="Work">
        <bpmn:extensionElements><spiffworkflow:serviceTaskOperator id="work"><spiffworkflow:parameters />
        </spiffworkflow:serviceTaskOperator></bpmn:extensionElements>
        <bpmn:incoming>g1</bpmn:incoming><bpmn:outgoing>g2</bpmn:outgoing>
      </bpmn:serviceTask>
      <bpmn:sequenceFlow id="g2" sourceRef="Work" targetRef="E2" />
      <bpmn:endEvent id="E2"><bpmn:incoming>g2</bpmn:incoming></bpmn:endEvent>
    </bpmn:subProcess>
    <bpmn:boundaryEvent id="B_abort" attachedToRef="Sub"><bpmn:outgoing>f3</bpmn:outgoing>
      <bpmn:signalEventDefinition signalRef="Signal_abort" /></bpmn:boundaryEvent>
    <bpmn:boundaryEvent id="B_error" attachedToRef="Sub"><bpmn:outgoing>f4</bpmn:outgoing>
      <bpmn:errorEventDefinition errorRef="Error_work" /></bpmn:boundaryEvent>
    <bpmn:sequenceFlow id="f2" sourceRef="Sub" targetRef="E_done" />
    <bpmn:sequenceFlow id="f3" sourceRef="B_abort" targetRef="E_aborted" />
    <bpmn:sequenceFlow id="f4" sourceRef="B_error" targetRef="E_failed" />
    <bpmn:endEvent id="E_done"><bpmn:incoming>f2</bpmn:incoming></bpmn:endEvent>
    <bpmn:endEvent id="E_aborted"><bpmn:incoming>f3</bpmn:incoming></bpmn:endEvent>
    <bpmn:endEvent id="E_failed"><bpmn:incoming>f4</bpmn:incoming></bpmn:endEvent>
  </bpmn:process>
</bpmn:definitions>
"""


@pytest.mark.parametrize("how, end", [("complete", "E_done"), ("signal", "E_aborted"), ("fail", "E_failed")])
def test_pending_task_inside_an_embedded_subprocess(tmp_path: Path, how: str, end: str) -> None:
    path = tmp_path / "phase.bpmn"
    path.write_text(SUBPROCESS_DIAGRAM)
    ops = Registry({"work": lambda ctx: Pending()})
    engine = RobotEngine(ops, None, path, defaults={})
    engine.start({})
    events = engine.pump()
    (work,) = engine.pending()
    if how == "complete":
        assert engine.complete(work.task_id, {"done": 1})
    elif how == "signal":
        assert engine.send_signal("abort")
    else:
        assert engine.fail(work.task_id, "WORK_FAILED", "jammed")
    events += engine.pump()
    assert engine.is_completed()
    assert kinds(events, end) == ["started", "finished/ok"]
    assert engine.complete(work.task_id, {}) is False
    if how == "fail":
        assert engine.data["work_error"]["message"] == "jammed"
    assert engine.task_count() < 40  # finished subprocesses are dropped


# ---------------------------------------------------------------- long missions


def test_a_long_mission_runs_without_stall_and_with_a_bounded_task_tree() -> None:
    steps = 2000
    robot = Robot(steps=steps, explore_at={500, 1500})
    sizes: list[int] = []
    engine: RobotEngine | None = None

    def sample(event: dict[str, Any]) -> None:
        if event.get("element") == "Task_finished_q" and event["kind"] == "started" and engine is not None:
            sizes.append(engine.task_count())

    engine = new_engine(robot, on_event=sample)
    # 0.5 s: long enough that the Exploration Action is handed out before its timer interrupts it, even under
    # CI's load (at 10 ms one exploration of the two was cut before it began)
    engine.start({"exploration_timer": "PT0.5S"})
    # a stall fails drive's deadline (generous: CI's load); how fast the loop runs is bench/engine_loop.py's to say
    drive(engine, timeout=180.0)

    assert engine.is_completed()
    assert sum(1 for op in robot.ops() if op == "transition") == steps
    assert robot.ops().count("explore") == 2
    assert len(sizes) == steps and max(sizes) < 150  # SpiffWorkflow alone would hold ~40000 tasks
