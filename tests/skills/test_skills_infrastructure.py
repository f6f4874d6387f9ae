"""The skills' machinery: worker, guards, recoveries, timeouts and the step registry."""

from __future__ import annotations

import threading

import py_trees
import pytest
from py_trees.common import Status
from skills_fakes import fake_context, run

from skills import keys
from skills.base import Skill
from skills.guards import guarded
from skills.recoveries import BackUp, LookAround, RecoveryNode, is_recoverable
from skills.registry import StepError, make_skill, make_step, step_names
from skills.timing import ClockTimeout
from skills.worker import Cancelled, Worker, check_cancelled


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


class Drive(Skill):
    """Drives forward for ever (until terminated), planning first in a job that can block."""

    uses_base = True

    def __init__(self, ctx, plan_blocks: threading.Event | None = None) -> None:
        super().__init__("Drive", ctx)
        self.plan_blocks = plan_blocks
        self.plan_saw_cancel = threading.Event()

    def on_start(self) -> None:
        def plan(cancel: threading.Event) -> str:
            if self.plan_blocks is not None:
                while not cancel.wait(0.01):
                    pass
                self.plan_saw_cancel.set()
                check_cancelled(cancel, "plan")
            return "path"

        self.job = self.start_job("plan", plan)
        self.path = None

    def step(self) -> Status:
        if self.path is None:
            outcome = self.job_result(self.job)
            if outcome is None:
                return Status.RUNNING
            self.path = outcome.value
        self.ctx.base.set_velocity(0.5, 0.0, 0.0)
        return Status.RUNNING


class FailsWith(Skill):
    def __init__(self, ctx, reasons: list[str]) -> None:
        super().__init__("FailsWith", ctx)
        self.reasons = reasons
        self.runs = 0

    def step(self) -> Status:
        self.runs += 1
        if self.reasons:
            return self.fail(self.reasons.pop(0))
        return Status.SUCCESS


def test_deterministic_worker_finishes_work_inside_submit():
    job = Worker(deterministic=True).submit("w", lambda cancel: 42)
    assert job.done and job.outcome().value == 42


def test_worker_reports_the_error_the_work_raised():
    def boom(cancel):
        raise RuntimeError("no path")

    job = Worker(deterministic=True).submit("w", boom)
    assert isinstance(job.outcome().error, RuntimeError)


def test_threaded_job_stops_when_cancelled():
    worker = Worker(deterministic=False)
    started = threading.Event()

    def work(cancel):
        started.set()
        while not cancel.wait(0.01):
            pass
        raise Cancelled("stopped")

    job = worker.submit("long", work)
    assert started.wait(5)
    assert worker.running() == ["long"]
    job.cancel()
    assert job.wait(5)
    worker.shutdown()


def test_preemption_mid_planning_cancels_the_planner_and_commands_no_motion():
    ctx, clock, _ = fake_context(deterministic=False)
    skill = Drive(ctx, plan_blocks=threading.Event())
    skill.tick_once()
    assert skill.status == Status.RUNNING and ctx.base.commands == []
    skill.stop(Status.INVALID)
    assert skill.plan_saw_cancel.wait(5)
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)
    ctx.worker.shutdown()


def test_preemption_mid_motion_zeroes_the_velocity_in_the_same_tick():
    ctx, clock, _ = fake_context()
    skill = Drive(ctx)
    run(skill, ctx, clock, 1.0)
    assert ctx.base.commanded_velocity() == (0.5, 0.0, 0.0)
    skill.stop(Status.INVALID)
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "inject, reason",
    [
        (lambda ctx: ctx.health.trigger_estop(), "emergency stop"),
        (lambda ctx: setattr(ctx.base, "fault_reason", "state stale"), "base fault: state stale"),
        (lambda ctx: setattr(ctx.arm, "fault_reason", "joint 3 over-heat"), "arm fault: joint 3 over-heat"),
        (lambda ctx: setattr(ctx.base, "soc", 5.0), "battery low"),
        (lambda ctx: setattr(ctx.health, "perception_error", "timeout"), "perception unreachable"),
    ],
)
def test_guard_stops_motion_and_fails_with_the_reason(inject, reason):
    ctx, clock, events = fake_context()
    skill = Drive(ctx)
    tree = guarded(skill, ctx)
    run(tree, ctx, clock, 0.5)
    assert ctx.base.commanded_velocity() != (0.0, 0.0, 0.0)
    inject(ctx)
    tree.tick_once()
    assert tree.status == Status.FAILURE
    assert skill.status == Status.INVALID
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)
    failure = py_trees.blackboard.Blackboard.get(keys.FAILURE)
    assert failure["reason"].startswith(reason)
    assert any(e == "guard_failure" for e, _ in events)


def test_recoveries_escalate_in_order_and_are_bounded():
    ctx, clock, _ = fake_context()
    main = FailsWith(ctx, ["blocked"] * 5)
    node = RecoveryNode("r", main, [BackUp(ctx, 0.2, name="B1"), LookAround(ctx, 0.5, name="L1")])
    assert run(node, ctx, clock, 30.0) == Status.FAILURE
    assert node.recovered_with == ["B1", "L1"]
    assert main.runs == 3  # first try + one retry per recovery
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_recovery_retries_main_until_it_succeeds():
    ctx, clock, _ = fake_context()
    main = FailsWith(ctx, ["not found"])
    node = RecoveryNode("r", main, [LookAround(ctx, 0.5), BackUp(ctx, 0.2)])
    assert run(node, ctx, clock, 30.0) == Status.SUCCESS
    assert node.recovered_with == ["LookAround"]
    assert ctx.base.yaw == pytest.approx(0.5, abs=0.06)


def test_safety_failures_are_not_recovered():
    ctx, clock, _ = fake_context()
    main = FailsWith(ctx, ["base fault: damping"])
    node = RecoveryNode("r", main, [BackUp(ctx, 0.2)])
    assert run(node, ctx, clock, 10.0) == Status.FAILURE
    assert node.recovered_with == [] and main.runs == 1
    assert not is_recoverable("emergency stop") and is_recoverable("target not found")


@pytest.mark.parametrize(
    "reason",
    [
        "explored everything reachable; not seen: unicorn",
        "no grasp on the handle: plan_grasp: part is 52 mm thick across the jaws at its narrowest; ...",
        "no reachable grasp on the object: plan_grasp: the part fits between the jaws only where a jaw would go "
        "below the surface it stands on (z 0.750 m); ... elsewhere it is 48 mm across the jaws or more",
    ],
)
def test_a_failure_no_retry_can_change_ends_the_step_at_once(reason: str) -> None:
    """Exploration that covered everything, or a part too wide for the jaws: no recovery, no
    second attempt (a retry would only repeat the search or the measurement)."""
    ctx, clock, _ = fake_context()
    main = FailsWith(ctx, [reason] * 3)
    node = RecoveryNode("r", main, [BackUp(ctx, 0.2), LookAround(ctx, 0.5)])
    assert run(node, ctx, clock, 30.0) == Status.FAILURE
    assert node.recovered_with == [] and main.runs == 1
    assert node.failure_reason == reason


def test_back_up_fails_when_blocked():
    ctx, clock, _ = fake_context()
    ctx.base.blocked = True
    backup = BackUp(ctx, distance=0.3, speed=0.15)
    assert run(backup, ctx, clock, 20.0) == Status.FAILURE
    assert "could not back up" in backup.failure_reason
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_clock_timeout_uses_the_run_clock_and_stops_the_child():
    ctx, clock, _ = fake_context()
    skill = Drive(ctx)
    timeout = ClockTimeout(skill, 2.0, clock)
    assert run(timeout, ctx, clock, 10.0) == Status.FAILURE
    assert clock.now() == pytest.approx(2.1, abs=0.11)
    assert "timed out" in timeout.failure_reason
    assert ctx.base.commanded_velocity() == (0.0, 0.0, 0.0)


def test_registry_knows_the_mission_steps():
    assert set(step_names()) >= {"explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp"}


def test_registry_lists_the_builtins_in_pipeline_order_whatever_the_import_order(monkeypatch):
    # A test module that imports skills.grasp before the registry is first asked registers
    # grasp first; the parser's steps follow specs()' order, so it must not depend on that.
    from skills import registry

    specs = registry.specs()
    monkeypatch.setattr(registry, "_REGISTRY", dict(reversed(list(specs.items()))))
    names = list(registry.specs())
    assert names[: len(registry.BUILTIN_STEPS)] == list(registry.BUILTIN_STEPS)
    assert set(names) == set(specs)


@pytest.mark.parametrize(
    "step, params, message",
    [
        ("fly", {}, "unknown step 'fly'"),
        ("navigate_to", {"target": "table", "speed": 3}, "unknown key 'speed'"),
        ("navigate_to", {}, "step 'navigate_to': key 'target': Field required"),
        (
            "navigate_to",
            {"target": "table", "avoid": [1]},
            "step 'navigate_to': key 'avoid.0': Input should be a valid string",
        ),
        ("explore", {"timeout": -1}, "step 'explore': key 'timeout': Input should be greater than or equal to 0.1"),
        (
            "wrist_multiview",
            {"views": 0},
            "step 'wrist_multiview': key 'views': Input should be greater than or equal to 1",
        ),
        ("grasp", {"method": "suction"}, "step 'grasp': key 'method': Input should be 'open_push_close'"),
    ],
)
def test_registry_rejects_bad_steps_with_the_step_and_key(step, params, message):
    ctx, _, _ = fake_context()
    with pytest.raises(StepError, match=message):
        make_step(step, params, ctx)


def test_make_skill_builds_a_behaviour_per_step():
    ctx, _, _ = fake_context()
    for step, params in [
        ("explore", {"until": ["table"], "timeout": 30}),
        ("navigate_to", {"target": "table", "avoid": ["lawn"]}),
        ("search_object", {"object": "mug", "within": "table"}),
        ("wrist_multiview", {"views": 3}),
        ("part_query", {"part": "handle"}),
        ("grasp", {"method": "open_push_close"}),
    ]:
        assert isinstance(make_skill(step, params, ctx), py_trees.behaviour.Behaviour)
