"""The documented example: a user-written skill (the package docs/examples/geff_face_target)
tested with the `geff` pytest plugin's fixtures, exactly as a user's own project would."""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
from py_trees.common import Status

from skills.registry import make_skill

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "docs" / "examples" / "geff_face_target"))
face_target = importlib.import_module("geff_face_target")


def test_face_target_turns_until_the_base_faces_it(geff_robot, tick_until):
    skill = face_target.FaceTarget(geff_robot.ctx, "workbench")
    assert tick_until(skill, geff_robot, timeout=30.0) == Status.SUCCESS
    x, y, yaw = geff_robot.truth.base_pose()
    target = skill.target_xy
    assert abs(math.remainder(math.atan2(target[1] - y, target[0] - x) - yaw, math.tau)) <= 0.15
    # the workbench (centre 4.55, 1.6 in the lab) is where the skill turned to
    assert abs(math.remainder(math.atan2(1.6 - y, 4.55 - x) - yaw, math.tau)) <= 0.35
    geff_robot.step(0.5)
    assert np.allclose(geff_robot.harness.base.state.wz, 0.0, atol=0.02)


def test_face_target_is_a_mission_step(geff_robot):
    assert isinstance(make_skill("face_target", {"text": "workbench"}, geff_robot.ctx), face_target.FaceTarget)


def test_face_target_fails_with_the_fault_when_the_base_stops_answering(geff_robot, geff_faults, tick_until):
    skill = face_target.FaceTarget(geff_robot.ctx, "workbench")
    tick_until(skill, geff_robot, timeout=0.3)
    geff_faults.base_state_stale()
    assert tick_until(skill, geff_robot, timeout=5.0) == Status.FAILURE
    assert skill.failure_reason.startswith("base fault: ")
    assert "state_timeout" in skill.failure_reason
