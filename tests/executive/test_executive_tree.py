"""The tree builder: skills in order, each in its one retry layer and timeout, the guard above.

Skills here are placeholder behaviours defined in this test (the real ones are the skills
layer's); the structure and its semantics are what is under test.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import py_trees
import pytest
from py_trees.common import Status

from drivers.clock import SimClock
from executive.missions.loader import parse_mission
from executive.run.tree import build_tree, skill_params
from skills.recoveries import RecoveryNode

MISSION = """\
name: tree-test
retries: 1
timeouts: {search_object: 5}
steps:
  - explore: {until: table, timeout: 20}
  - navigate_to: {target: table, avoid: lawn}
  - search_object: {object: mug, within: table}
  - grasp:
"""


@dataclass
class Script:
    """How each placeholder step behaves: ticks to finish, failures before success, reasons."""

    ticks: dict[str, int] = field(default_factory=dict)
    failures: dict[str, list[str]] = field(default_factory=dict)
    never_ends: set[str] = field(default_factory=set)
    log: list[tuple[str, str]] = field(default_factory=list)
    params: dict[str, Mapping[str, Any]] = field(default_factory=dict)


class Placeholder(py_trees.behaviour.Behaviour):
    def __init__(self, step: str, script: Script) -> None:
        super().__init__(f"Fake{step}")
        self.step, self.script = step, script
        self.failure_reason: str | None = None

    def initialise(self) -> None:
        self.count = 0
        self.failure_reason = None
        self.script.log.append(("start", self.step))

    def update(self) -> Status:
        self.count += 1
        if self.step in self.script.never_ends:
            return Status.RUNNING
        if self.count < self.script.ticks.get(self.step, 1):
            return Status.RUNNING
        pending = self.script.failures.get(self.step, [])
        if pending:
            self.failure_reason = pending.pop(0)
            return Status.FAILURE
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        self.script.log.append(("stop:" + new_status.name, self.step))


class FlagGuard(py_trees.behaviour.Behaviour):
    def __init__(self) -> None:
        super().__init__("Guard")
        self.tripped: str | None = None

    def update(self) -> Status:
        if self.tripped:
            self.feedback_message = self.tripped
            return Status.FAILURE
        return Status.SUCCESS


@dataclass
class Ctx:
    clock: SimClock


def build(script: Script, text: str = MISSION, recoveries: dict[str, int] | None = None):  # type: ignore[no-untyped-def]
    """The tree with placeholder steps; `recoveries`: how many placeholder recoveries
    (`Recover:STEP:k`, succeeding at once) a step gets."""
    mission = parse_mission(text, "t.yaml")
    clock = SimClock()

    def make_step(name: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
        script.params[name] = params
        return Placeholder(name, script)

    def make_recoveries(name: str, params: Mapping[str, Any], ctx: Any) -> list[py_trees.behaviour.Behaviour]:
        return [Placeholder(f"Recover:{name}:{k}", script) for k in range((recoveries or {}).get(name, 0))]

    guard = FlagGuard()
    tree = build_tree(
        mission, Ctx(clock), make_step=make_step, guard=lambda ctx: guard, make_recoveries=make_recoveries
    )
    return tree, clock, guard


def run(tree, clock: SimClock, limit: int = 500, dt: float = 0.1) -> Status:  # type: ignore[no-untyped-def]
    for _ in range(limit):
        tree.root.tick_once()
        if tree.root.status != Status.RUNNING:
            return tree.root.status
        clock.advance(dt)
    return tree.root.status


def test_steps_are_in_mission_order_under_the_guard_each_in_retry_and_timeout() -> None:
    tree, _, guard = build(Script())
    root = tree.root
    assert isinstance(root, py_trees.composites.Sequence) and not root.memory
    assert root.children[0] is guard
    steps = root.children[1].children[0]
    assert [c.name for c in steps.children] == ["1 explore", "2 navigate_to", "3 search_object", "4 grasp"]
    for child in steps.children:
        assert isinstance(child, RecoveryNode)
    # Explore spends its budget itself: one timeout, its own, not a second one above it.
    assert isinstance(steps.children[0].children[0], Placeholder)
    for child in steps.children[1:]:
        assert child.children[0].name.startswith("Timeout(")
    assert all(isinstance(c.children[0].children[0], Placeholder) for c in steps.children[1:3])


def test_an_object_level_grasp_plans_at_the_object_before_grasping() -> None:
    script = Script()
    tree, clock, _ = build(script)
    grasp = tree.steps[3].node.children[0].children[0]
    assert grasp.name == "ObjectLevelGrasp"
    assert [c.name for c in grasp.children] == ["ObjectViews", "ObjectGraspPlan", "Fakegrasp"]
    assert run(tree, clock) == Status.SUCCESS
    assert [s for e, s in script.log if e == "start"][-3:] == ["wrist_multiview", "part_query", "grasp"]
    assert script.params["part_query"] == {}  # no part: the object's centroid


def test_an_object_level_grasp_after_the_missions_own_wrist_views_does_not_view_again() -> None:
    script = Script()
    tree, clock, _ = build(script, MISSION.replace("  - grasp:\n", "  - wrist_multiview:\n  - grasp:\n"))
    grasp = tree.steps[4].node.children[0].children[0]
    assert [c.name for c in grasp.children] == ["ObjectGraspPlan", "Fakegrasp"]
    assert run(tree, clock) == Status.SUCCESS
    assert [s for e, s in script.log if e == "start"].count("wrist_multiview") == 1


def test_a_part_level_grasp_uses_the_missions_own_part_query() -> None:
    text = MISSION.replace("  - grasp:\n", "  - part_query: {part: handle}\n  - grasp:\n")
    tree, _, _ = build(Script(), text)
    assert isinstance(tree.steps[4].node.children[0].children[0], Placeholder)


def test_the_skills_get_their_own_keys_and_nothing_of_the_executives() -> None:
    script = Script()
    build(script)
    assert script.params["navigate_to"]["target"] == "table"
    assert script.params["navigate_to"]["avoid"] == ["lawn"]
    assert script.params["navigate_to"]["negatives"] == []
    assert script.params["explore"]["timeout"] == 20  # explore's own budget
    assert "retries" not in script.params["grasp"] and "timeout" not in script.params["grasp"]


def test_skills_run_one_after_the_other_to_success() -> None:
    script = Script(ticks={"explore": 3, "navigate_to": 5})
    tree, clock, _ = build(script)
    assert run(tree, clock) == Status.SUCCESS
    starts = [step for event, step in script.log if event == "start"]
    assert starts == ["explore", "navigate_to", "search_object", "wrist_multiview", "part_query", "grasp"]


def test_a_failing_skill_is_retried_up_to_its_retries_then_the_mission_fails_with_its_reason() -> None:
    script = Script(failures={"navigate_to": ["path blocked", "path blocked"]})
    tree, clock, _ = build(script)  # retries: 1 -> two attempts
    assert run(tree, clock) == Status.FAILURE
    starts = [step for event, step in script.log if event == "start"]
    assert starts == ["explore", "navigate_to", "navigate_to"]
    node = tree.steps[1].node
    assert node.failure_reason == "path blocked" and node.status == Status.FAILURE


def test_a_retry_that_succeeds_lets_the_mission_go_on() -> None:
    script = Script(failures={"search_object": ["not seen"]})
    tree, clock, _ = build(script)
    assert run(tree, clock) == Status.SUCCESS


def test_safety_failures_are_not_retried() -> None:
    script = Script(failures={"navigate_to": ["base fault: stale state"]})
    tree, clock, _ = build(script)
    assert run(tree, clock) == Status.FAILURE
    assert [s for e, s in script.log if e == "start"].count("navigate_to") == 1


def test_a_step_that_runs_past_its_timeout_on_the_clock_fails_and_is_stopped() -> None:
    script = Script(never_ends={"search_object"})
    tree, clock, _ = build(script, MISSION.replace("retries: 1", "retries: 0"))
    assert run(tree, clock) == Status.FAILURE
    assert 5.0 <= clock.now() <= 5.5  # timeouts.search_object on simulated time
    assert ("stop:INVALID", "search_object") in script.log
    assert "timed out after 5 s" in tree.steps[2].node.failure_reason


def test_the_guard_failing_stops_the_running_skill_in_the_same_tick() -> None:
    script = Script(never_ends={"navigate_to"})
    tree, clock, guard = build(script)
    for _ in range(5):
        tree.root.tick_once()
        clock.advance(0.1)
    assert tree.steps[1].node.status == Status.RUNNING
    guard.tripped = "emergency stop"
    tree.root.tick_once()
    assert tree.root.status == Status.FAILURE
    assert script.log[-1] == ("stop:INVALID", "navigate_to")
    assert tree.current_step() is None


def test_the_mission_timeout_bounds_the_whole_run() -> None:
    script = Script(never_ends={"explore"})
    text = MISSION.replace("timeouts: {search_object: 5}", "timeouts: {mission: 7}")
    tree, clock, _ = build(script, text)
    assert run(tree, clock) == Status.FAILURE
    assert 7.0 <= clock.now() <= 7.5


@pytest.mark.parametrize("retries", [0, 1, 3])
def test_the_step_node_runs_the_child_exactly_retries_plus_one_times(retries: int) -> None:
    script = Script(failures={"x": ["nope"] * 10})
    node = RecoveryNode("r", Placeholder("x", script), [], retries=retries)
    for _ in range(20):
        node.tick_once()
        if node.status != Status.RUNNING:
            break
    assert node.status == Status.FAILURE
    assert [e for e, _ in script.log].count("start") == retries + 1
    assert node.attempt == retries + 1 and node.failure_reason == "nope"


def _starts(script: Script) -> list[str]:
    return [step for event, step in script.log if event == "start"]


def test_one_retry_layer_the_recoveries_run_between_the_attempts_and_retries_bound_them() -> None:
    script = Script(failures={"navigate_to": ["path blocked"] * 10})
    tree, clock, _ = build(script, MISSION.replace("retries: 1", "retries: 2"), recoveries={"navigate_to": 3})
    step = tree.steps[1].node
    assert step.children[0].name == "Timeout(180s)"
    assert not any(isinstance(n, RecoveryNode) for n in step.children[0].iterate())  # no second retry layer
    assert run(tree, clock) == Status.FAILURE
    assert _starts(script)[1:] == [
        "navigate_to",
        "Recover:navigate_to:0",
        "navigate_to",
        "Recover:navigate_to:1",
        "navigate_to",
    ]  # retries: 2 -> three attempts, the third recovery never needed
    assert step.attempt == 3 and step.failure_reason == "path blocked"
    assert step.recovered_with == ["FakeRecover:navigate_to:0", "FakeRecover:navigate_to:1"]


def test_without_retries_given_a_step_gets_one_attempt_after_each_recovery() -> None:
    script = Script(failures={"navigate_to": ["path blocked"] * 10, "search_object": ["not seen"] * 10})
    text = MISSION.replace("retries: 1\n", "")
    tree, clock, _ = build(script, text, recoveries={"navigate_to": 3})
    assert run(tree, clock) == Status.FAILURE
    assert _starts(script).count("navigate_to") == 4  # the first try and one after each recovery
    script = Script(failures={"search_object": ["not seen"] * 10})
    tree, clock, _ = build(script, text)
    assert run(tree, clock) == Status.FAILURE
    assert _starts(script).count("search_object") == 2  # no recoveries: one retry


def test_a_failed_recovery_escalates_and_the_last_one_failing_ends_the_step() -> None:
    script = Script(failures={"navigate_to": ["path blocked"] * 10, "Recover:navigate_to:1": ["no room"]})
    tree, clock, _ = build(script, MISSION.replace("retries: 1", "retries: 5"), recoveries={"navigate_to": 3})
    assert run(tree, clock) == Status.FAILURE
    assert _starts(script)[1:] == [
        "navigate_to",
        "Recover:navigate_to:0",
        "navigate_to",
        "Recover:navigate_to:1",
        "Recover:navigate_to:2",
        "navigate_to",
        *["navigate_to"] * 3,
    ]  # the failed second recovery escalates to the third; past the recoveries, retries run directly
    script = Script(failures={"navigate_to": ["path blocked"] * 10, "Recover:navigate_to:1": ["no room"]})
    tree, clock, _ = build(script, MISSION.replace("retries: 1", "retries: 5"), recoveries={"navigate_to": 2})
    assert run(tree, clock) == Status.FAILURE
    step = tree.steps[1].node
    assert step.feedback_message == (
        "recoveries exhausted (FakeRecover:navigate_to:0, FakeRecover:navigate_to:1) after: path blocked"
    )


def test_a_safety_failure_runs_no_recovery() -> None:
    script = Script(failures={"navigate_to": ["emergency stop: pressed"]})
    tree, clock, _ = build(script, recoveries={"navigate_to": 2})
    assert run(tree, clock) == Status.FAILURE
    assert _starts(script) == ["explore", "navigate_to"]


def test_skill_params_leave_out_the_executives_wrappers() -> None:
    mission = parse_mission(MISSION, "t.yaml")
    assert skill_params(mission, mission.steps[3]) == {"method": "open_push_close"}
