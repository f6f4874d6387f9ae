"""`geff tree` draws the actions each skill is composed of, and the run log names them."""

from __future__ import annotations

import py_trees

from executive.missions.loader import parse_mission
from executive.reports.tree_picture import kind_of
from executive.run.tree import build_tree, display_context, render_tree, tree_to_dot
from skills.base import Action, SkillTree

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
