"""OpenPushCloseGrasp: the paper's open, push, close grasp, with success checked from the arm.

open the gripper → plan (OMPL) and move to the pre-grasp pose → push along the approach to the
grasp pose → close → lift. Held only if, after closing and again after lifting, the gripper
stopped short of fully closed (something between the jaws: `q <= -held_min_opening`) and its
load is at least `held_min_torque` (the Z1 reports the gripper motor's torque; the simulator's
report of the jaws' contact comes through the same reading). Anything else is "grasp slipped".

`Regrasp` (a recovery): open the gripper and back off along the approach to the pre-grasp pose,
so that the retried grasp starts clear of the object.

Reads: GRASP_PLAN. Writes: GRASP_HELD.
"""

from __future__ import annotations

import threading
from typing import Any, Literal

import numpy as np
from py_trees.common import Status
from pydantic import Field

from skills import keys
from skills.arm_moves import ArmMove
from skills.base import Skill, SkillFailure
from skills.base_moves import ctx_planners
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams


def held(gripper_q: float, gripper_load: float, min_opening: float, min_load: float) -> bool:
    """True if the jaws stopped on something (not fully closed) and push against it."""
    return gripper_q <= -min_opening and abs(gripper_load) >= min_load


class OpenPushCloseGrasp(Skill):
    """Grasp the planned part; success only when the gripper reading shows it held."""

    reads = (keys.GRASP_PLAN,)
    writes = (keys.GRASP_HELD,)
    uses_arm = True

    def __init__(self, ctx: RobotContext, name: str = "OpenPushCloseGrasp") -> None:
        super().__init__(name, ctx)

    def on_start(self) -> None:
        self.phase = "open"
        self._move: ArmMove | None = None
        self._wait_until: float | None = None
        self.write(keys.GRASP_HELD, False)

    def step(self) -> Status:
        plan = self.read(keys.GRASP_PLAN)
        if plan is None:
            return self.fail("no grasp plan on the blackboard: run part_query first")
        cfg = self.ctx.config
        opened = plan.gripper_open if plan.gripper_open is not None else cfg.gripper_open
        closed = plan.gripper_close if plan.gripper_close is not None else cfg.gripper_closed
        if self.phase == "open":
            if self._gripper_wait(opened):
                self.phase = "pregrasp"
                self._move = self._plan_to(plan.T_map_pregrasp, "pre-grasp", opened, line=False)
            return Status.RUNNING
        if self.phase in ("pregrasp", "push", "lift"):
            assert self._move is not None
            if not self._move.poll():
                return Status.RUNNING
            if self.phase == "pregrasp":
                self.phase, self._move = "push", self._plan_to(plan.T_map_grasp, "push", opened, line=True)
            elif self.phase == "push":
                self.phase, self._move = "close", None
            else:
                return self._verify("after lift", final=True)
            return Status.RUNNING
        if self.phase == "close":
            if self._gripper_wait(closed):
                status = self._verify("after closing", final=False)
                if status == Status.FAILURE:
                    return status
                self.phase, self._move = "lift", self._plan_lift(plan.T_map_lift, closed)
            return Status.RUNNING
        return self.fail(f"unknown phase {self.phase!r}")

    def _gripper_wait(self, target: float) -> bool:
        """Command the gripper and wait `gripper_settle` s; True once settled."""
        now = self.ctx.clock.now()
        if self._wait_until is None:
            self.ctx.arm.set_gripper(target)
            self._wait_until = now + self.ctx.config.gripper_settle
            return False
        if now < self._wait_until:
            return False
        self._wait_until = None
        return True

    def _plan_to(self, T_map_target: Any, what: str, gripper: float, line: bool) -> ArmMove:
        """Plan the move keeping the gripper at the commanded `gripper` (rad): the measured
        angle reads a hair outside the limits at a stop, and a jaw held off by a touch must
        not be commanded to stay there."""
        planners = ctx_planners(self.ctx)
        T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()

        def plan(cancel: threading.Event):
            if line:
                return planners.arm_line(T_map_base, q0, T_map_target, gripper, cancel)
            return planners.arm_to_pose(T_map_base, q0, T_map_target, gripper, cancel)

        return ArmMove(self, what, plan)

    def _plan_lift(self, T_map_lift: Any, gripper: float) -> ArmMove:
        """Straight up by the plan's lift; if the arm cannot go that far straight, by less.
        The trajectory keeps commanding the closed gripper `gripper` (rad): commanding where the
        jaws stalled would stop the squeeze and let the part slip out on the way up."""
        planners = ctx_planners(self.ctx)
        T_map_base, q0 = self.ctx.T_map_base(), self.ctx.arm.q()
        T_now = np.asarray(T_map_lift, dtype=np.float64).copy()

        def plan(cancel: threading.Event):
            reasons = []
            for fraction in (1.0, 0.5, 0.25):
                T = T_now.copy()
                T[2, 3] = T_now[2, 3] - (1.0 - fraction) * self.ctx.config.lift_height
                try:
                    return planners.arm_line(T_map_base, q0, T, gripper, cancel)
                except SkillFailure as error:
                    reasons.append(str(error))
            raise SkillFailure(f"cannot lift: {reasons[0]}")

        return ArmMove(self, "lift", plan)

    def _verify(self, when: str, final: bool) -> Status:
        cfg = self.ctx.config
        q, load = self.ctx.arm.gripper()
        self.log("grasp_check", when=when, gripper_q=float(q), gripper_load=float(load))
        if not held(q, load, cfg.held_min_opening, cfg.held_min_torque):
            return self.fail(f"grasp slipped {when}: gripper at {q:.3f} rad, load {load:.2f} N m")
        if final:
            self.write(keys.GRASP_HELD, True)
            return Status.SUCCESS
        return Status.RUNNING


class Regrasp(Skill):
    """Recovery: open the gripper, back off to the pre-grasp pose."""

    reads = (keys.GRASP_PLAN,)
    uses_arm = True

    def __init__(self, ctx: RobotContext, name: str = "Regrasp") -> None:
        super().__init__(name, ctx)

    def on_start(self) -> None:
        self._move: ArmMove | None = None
        self._wait_until: float | None = None

    def step(self) -> Status:
        plan = self.read(keys.GRASP_PLAN)
        now = self.ctx.clock.now()
        if self._wait_until is None:
            self.ctx.arm.set_gripper(self.ctx.config.gripper_open)
            self._wait_until = now + self.ctx.config.gripper_settle
        if now < self._wait_until:
            return Status.RUNNING
        if plan is None:
            return Status.SUCCESS
        if self._move is None:
            planners = ctx_planners(self.ctx)
            T_map_base, q0, gripper = self.ctx.T_map_base(), self.ctx.arm.q(), self.ctx.config.gripper_open

            def back_off(cancel: threading.Event):
                return planners.arm_line(T_map_base, q0, plan.T_map_pregrasp, gripper, cancel)

            self._move = ArmMove(self, "back off", back_off)
        return Status.SUCCESS if self._move.poll() else Status.RUNNING


# -- the mission step ---------------------------------------------------------------------------


class GraspParams(StepParams):
    """Grasp what the previous steps located (the part if any, else the object)."""

    method: Literal["open_push_close"] = Field("open_push_close")


GRASP = register(
    SkillSpec(
        name="grasp",
        params=GraspParams,
        build=lambda p, ctx: OpenPushCloseGrasp(ctx),
        timeout=90.0,
        recoveries=lambda p, ctx: [Regrasp(ctx, name="Regrasp1"), Regrasp(ctx, name="Regrasp2")],
        reads=(keys.GRASP_PLAN,),
        prepare="part_query",
        writes=(keys.GRASP_HELD,),
        clears=(keys.OBJECT_CLUSTER, keys.PART_CLUSTER, keys.GRASP_PLAN),
        goal=lambda p: {"grasp": True},
        from_task=lambda task: {} if task.intent == "grasp" else None,
        summary="open, push onto the planned part, close, lift; held only if the gripper says so",
    )
)
