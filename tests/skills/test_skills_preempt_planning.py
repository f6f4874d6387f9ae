"""Pre-emption in the middle of real OMPL planning: the skill's terminate sets the job's cancel
event, which is OMPL's termination condition, so the planner returns "cancelled" and the arm is
never commanded."""

from __future__ import annotations

import threading

import numpy as np
import py_trees
from py_trees.common import Status
from skills_fakes import MovingArm, fake_context

from drivers.transforms import from_rotation_translation
from motion.collision import Box, CollisionScene
from motion.planners import MotionPlanners
from motion.z1_kinematics import DEFAULT_T_BASE_ARM
from skills.actions import ArmTo, Joints
from skills.worker import Cancelled, Worker

START = np.array([-1.2, 2.5, -1.2, -0.3, 0.0, 0.0])
GOAL = START * [-1, 1, 1, 1, 1, 1]  # on the far side of a wall with no way through


def _wall() -> CollisionScene:
    def box(center, size):
        return Box(np.array(size, dtype=float), from_rotation_translation(np.eye(3), np.array(center, dtype=float)))

    return CollisionScene(
        boxes=[
            box([1.08, 0, 0], [2.0, 0.02, 4.0]),
            box([-1.08, 0, 0], [2.0, 0.02, 4.0]),
            box([0, 0, 1.2], [0.2, 0.02, 2.0]),
        ]
    )


def test_preemption_mid_planning_cancels_ompl_and_never_moves_the_arm():
    py_trees.blackboard.Blackboard.clear()
    ctx, _, _ = fake_context()
    ctx.worker = Worker(deterministic=False)
    ctx.arm = MovingArm()
    ctx.arm._q = START.copy()
    ctx.config.arm_plan_budget = 120.0
    planners = MotionPlanners(DEFAULT_T_BASE_ARM, ctx.perception, ctx.config)
    planners.arm.set_scene(_wall())
    planners._scene = lambda T_map_base: None  # keep the wall instead of the perception scene
    ctx.planners = planners

    skill = ArmTo(ctx, Joints(GOAL), what="to goal")
    checks_before = planners.arm.checks
    skill.tick_once()
    assert skill.status == Status.RUNNING, skill.failure_reason
    job = skill.motion._job
    while planners.arm.checks < checks_before + 200 and not job.done:  # OMPL is searching
        threading.Event().wait(0.005)
    assert not job.done
    skill.stop(Status.INVALID)
    assert job.wait(timeout=60.0)  # a guard against hanging, not a timing assertion
    assert isinstance(job.outcome().error, Cancelled)
    assert ctx.arm.trajectory is None and ctx.arm.holds >= 1
    ctx.worker.shutdown()
