"""docs/ARCHITECTURE.md's "Adding a skill, in one file" works as written: the file's code,
copied out of the document into a module of its own, registers a mission step that validates,
is drawn with its actions, and runs on the mocked robot; a joint goal out of range is refused."""

from __future__ import annotations

import importlib
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from py_trees.common import Status
from skills_fakes import cluster_at, run_scene, scene_context

from drivers.transforms import yaw_of
from executive.missions.loader import parse_mission
from executive.run.tree import build_tree, display_context
from skills.actions import Joints

DOC = Path(__file__).resolve().parents[2] / "docs" / "ARCHITECTURE.md"


def _example_source() -> str:
    section = DOC.read_text().split("## Adding a skill, in one file", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "no python block under 'Adding a skill, in one file'"
    return match.group(1)


@pytest.fixture(scope="module")
def example(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    folder = tmp_path_factory.mktemp("user_skill")
    (folder / "face_and_raise_skill.py").write_text(_example_source())
    sys.path.insert(0, str(folder))
    try:
        yield importlib.import_module("face_and_raise_skill")
    finally:
        sys.path.remove(str(folder))


def test_the_documented_skill_is_a_mission_step_drawn_with_its_actions(example) -> None:  # type: ignore[no-untyped-def]
    mission = parse_mission(
        "name: doc\nplugins: [face_and_raise_skill]\nsteps:\n  - face_and_raise: {text: workbench}\n", "m.yaml"
    )
    tree = build_tree(mission, display_context())
    skill = next(n for n in tree.root.iterate() if isinstance(n, example.FaceAndRaise))
    assert [a.name for a in skill.actions()] == ["LookHead", "Locate", "Face", "Raise"]
    with pytest.raises(Exception, match=r"m.yaml:4.*txet"):
        parse_mission("name: doc\nplugins: [face_and_raise_skill]\nsteps:\n  - face_and_raise: {txet: x}\n", "m.yaml")


def test_the_documented_skill_faces_the_target_and_raises_the_arm(example) -> None:  # type: ignore[no-untyped-def]
    ctx, clock, events = scene_context()
    ctx.perception.add("workbench", cluster_at(1.0, 2.0, 0.8))
    skill = example.FaceAndRaise(ctx, "workbench")
    assert run_scene(skill, ctx, clock, 40.0) == Status.SUCCESS
    T = ctx.T_map_base()
    heading = math.atan2(2.0 - T[1, 3], 1.0 - T[0, 3])
    assert abs(math.remainder(heading - yaw_of(T), math.tau)) <= 0.1
    assert np.allclose(ctx.arm.q(), example.RAISED.q, atol=0.05)
    started = [f["action"] for e, f in events if e == "action_start"]
    assert started == ["LookHead", "Locate", "Face", "Raise"]


def test_a_raise_out_of_the_z1s_range_is_refused_naming_the_limit(example, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(example, "RAISED", Joints([0.0, 1.2, 0.5, -0.2, 0.0, 0.0]))
    ctx, clock, _ = scene_context()
    ctx.perception.add("workbench", cluster_at(1.0, 2.0, 0.8))
    skill = example.FaceAndRaise(ctx, "workbench")
    assert run_scene(skill, ctx, clock, 40.0) == Status.FAILURE
    assert skill.failure_reason.startswith("joint goal out of range: joint3 = 0.500 rad is above its upper limit")
