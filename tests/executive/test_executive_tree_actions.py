"""`geff tree` draws the actions each skill is composed of, and the run log names them."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import py_trees
from executive_fakes import FakeSession
from py_trees.common import Status

from executive.missions.loader import parse_mission
from executive.reports.tree_picture import kind_of
from executive.run.runlog import read_log
from executive.run.runner import RunConfig, run_mission
from executive.run.tree import build_tree, display_context, render_tree, tree_to_dot
from skills.base import Action, Do, SkillTree

MISSION = """\
name: actions-drawn
steps:
  - explore: {until: table, timeout: 20}
  - navigate_to: {target: table}
  - search_object: {object: mug, within: table}
  - wrist_multiview:
  - part_query: {part: handle}
  - grasp:
"""

#: An action of each skill that the drawing must show under it.
EXPECTED = {
    "Explore": {"WatchForTargets", "PickFrontier", "SpinInPlace", "DriveToFrontier"},
    "NavigateTo": {"LookHead", "LocateTarget", "ChooseStandoff", "DriveToStandoff", "FaceReceptacle"},
    "SearchObject": {"LookHead", "DecideAfterLook", "TurnToViewpoint", "RaiseCamera", "DriveToObject", "Creep"},
    "WristMultiview": {"ArmToView1", "LookWrist1", "RefineObject"},
    "PartQuery": {"PlanGrasp", "GraspStandoff", "DriveToGraspStandoff"},
    "OpenPushCloseGrasp": {"Open", "PreGrasp", "Push", "Close", "Lift"},
}


def _skills(root: py_trees.behaviour.Behaviour) -> dict[str, SkillTree]:
    return {node.name: node for node in root.iterate() if isinstance(node, SkillTree)}


def test_each_skill_of_the_tree_is_a_subtree_of_its_actions() -> None:
    tree = build_tree(parse_mission(MISSION, "m.yaml"), display_context())
    skills = _skills(tree.root)
    for skill, actions in EXPECTED.items():
        names = {a.name for a in skills[skill].actions()}
        assert actions <= names, (skill, sorted(names))
        assert all(a.skill_name == skill for a in skills[skill].actions())


def test_geff_tree_ascii_and_dot_show_the_actions_under_their_skill() -> None:
    text, _ = render_tree(parse_mission(MISSION, "m.yaml"), "ascii")
    assert text is not None
    lines = text.splitlines()
    nav = next(i for i, line in enumerate(lines) if line.strip().endswith(" NavigateTo"))
    depth = len(lines[nav]) - len(lines[nav].lstrip())
    below = []
    for line in lines[nav + 1 :]:
        if len(line) - len(line.lstrip()) <= depth:
            break
        below.append(line.strip().split(" ", 1)[-1])
    assert EXPECTED["NavigateTo"] <= set(below)
    tree = build_tree(parse_mission(MISSION, "m.yaml"), display_context())
    dot = tree_to_dot(tree.root)
    for actions in EXPECTED.values():
        for action in actions:
            assert f'[label="{action}", shape=ellipse' in dot, action
    assert '[label="▣ NavigateTo", shape=component' in dot


def test_the_picture_marks_skills_and_actions_apart() -> None:
    tree = build_tree(parse_mission(MISSION, "m.yaml"), display_context())
    skill = _skills(tree.root)["NavigateTo"]
    action = next(a for a in skill.actions() if isinstance(a, Action))
    assert kind_of(skill) != kind_of(action)
    assert kind_of(skill)[1] == "component"


class _TwoActionSteps:
    """make_step: every step a SkillTree of two actions, Face (3 ticks) then Reach (2 ticks)."""

    def __call__(self, step: str, params: Mapping[str, Any], ctx: Any) -> py_trees.behaviour.Behaviour:
        def ticks(n: int) -> Callable[[], Status]:
            count = {"n": 0}

            def work() -> Status:
                count["n"] += 1
                return Status.SUCCESS if count["n"] % n == 0 else Status.RUNNING

            return work

        actions = [Do("Face", ctx, ticks(3)), Do("Reach", ctx, ticks(2))]
        subtree = py_trees.composites.Sequence(f"{step} actions", memory=True, children=actions)
        return SkillTree(f"Skill:{step}", ctx, subtree)


def test_the_run_log_names_the_running_action_and_its_skill(tmp_path: Path) -> None:
    text = "name: logged\nsteps:\n  - navigate_to: {target: table}\n  - search_object: {object: mug}\n"
    result = run_mission(
        parse_mission(text, "m.yaml"),
        RunConfig(report_dir=tmp_path, progress=False),
        session=FakeSession(),
        make_step=_TwoActionSteps(),
    )
    assert result.success
    events = read_log(tmp_path / "run.jsonl")
    running = [
        (e["skill"], e["node"]) for e in events if e["event"] == "status" and e["to"] == "RUNNING" and "skill" in e
    ]
    assert running == [
        ("Skill:navigate_to", "Face"),
        ("Skill:navigate_to", "Reach"),
        ("Skill:search_object", "Face"),
        ("Skill:search_object", "Reach"),
    ]
    started = [(e["skill"], e["action"]) for e in events if e["event"] == "action_start"]
    assert started == running


def test_explore_has_one_timeout_its_own_and_each_step_one_retry_layer() -> None:
    from skills.explore import Explore
    from skills.recoveries import RecoveryNode
    from skills.timing import ClockTimeout

    tree = build_tree(parse_mission(MISSION, "m.yaml"), display_context())
    explore_step = tree.steps[0].node
    assert isinstance(explore_step, RecoveryNode)
    explore = explore_step.main
    assert isinstance(explore, Explore) and explore.timeout == 20
    assert [c.name for c in explore_step.recoveries] == ["explore:LookLeft", "explore:LookRight"]
    assert explore_step.retries == 2  # none given: one attempt after each recovery
    for step in tree.steps:
        below = [n for n in step.node.iterate() if n is not step.node]
        assert not any(isinstance(n, RecoveryNode) for n in below), step.name  # no second retry layer
        timeouts = [n for n in below if isinstance(n, ClockTimeout)]
        assert len(timeouts) == (0 if step.name == "explore" else 1), step.name
