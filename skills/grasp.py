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

from typing import Any, Literal

import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import Field

from skills import keys
from skills.actions import ArmTo, Gripper, Pose
from skills.actions.flow import only_if
from skills.base import Do, SkillFailure, SkillTree
from skills.context import RobotContext
from skills.registry import register
from skills.spec import SkillSpec, StepParams

#: Fractions of the plan's lift tried in order when the arm cannot go straight up that far.
LIFT_FRACTIONS = (1.0, 0.5, 0.25)
#: Least rise (m) of the pre-grasp over the grasp for backing out along the push to count as a lift.
RETRACE_MIN_RISE = 0.03


def held(gripper_q: float, gripper_load: float, min_opening: float, min_load: float) -> bool:
    """True if the jaws stopped on something (not fully closed) and push against it."""
    return gripper_q <= -min_opening and abs(gripper_load) >= min_load


class OpenPushCloseGrasp(SkillTree):
    """Grasp the planned part; success only when the gripper reading shows it held.

    Open (Gripper) -> pre-grasp (ArmTo, planned) -> push (ArmTo, straight) -> close (Gripper)
    -> held? -> lift (ArmTo, straight, by less if need be, else back along the push) -> held? The moves carry the
    *commanded* opening: the measured angle reads a hair outside the limits at a stop, and a
    jaw held off by a touch must not be commanded to stay there; the lift keeps commanding the
    closed gripper (commanding where the jaws stalled would end the squeeze).
    """

    def __init__(self, ctx: RobotContext, name: str = "OpenPushCloseGrasp") -> None:
        children = [
            Do("HavePlan", ctx, self._have_plan),
            Gripper(ctx, lambda: self._opening(open_=True), name="Open"),
            ArmTo(
                ctx, lambda: Pose(self._plan().T_map_pregrasp, self._opening(True)), what="pre-grasp", name="PreGrasp"
            ),
            ArmTo(
                ctx, lambda: Pose(self._plan().T_map_grasp, self._opening(True), line=True), what="push", name="Push"
            ),
            Gripper(ctx, lambda: self._opening(open_=False), name="Close"),
            Do("HeldAfterClosing", ctx, lambda: self._verify("after closing", final=False)),
            ArmTo(ctx, self._lift_goals, what="lift", prefix="cannot lift: ", name="Lift"),
            Do("HeldAfterLift", ctx, lambda: self._verify("after lift", final=True)),
        ]
        sequence = py_trees.composites.Sequence("OpenPushClose", memory=True, children=children)
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.GRASP_PLAN,),
            writes=(keys.GRASP_HELD,),
            uses_arm=True,
            on_start=lambda: self.write(keys.GRASP_HELD, False),
        )

    def _plan(self) -> Any:
        plan = self.read(keys.GRASP_PLAN)
        if plan is None:
            raise SkillFailure("no grasp plan on the blackboard: run part_query first")
        return plan

    def _have_plan(self) -> Status:
        self._plan()
        return Status.SUCCESS

    def _opening(self, open_: bool) -> float:
        """The plan's opening or closing command (rad; motion.grasp sizes both to the part)."""
        plan = self._plan()
        return plan.gripper_open if open_ else plan.gripper_close

    def _lift_goals(self) -> list[Pose]:
        """Straight up by the plan's lift, else by half or a quarter of it, else back out along
        the push to the pre-grasp pose, if that is higher.

        Why the last: near the edge of the arm's workspace (a tilted approach over a far table)
        no straight vertical line may exist while the push's own line, just followed, does;
        retracing it raises the part by the push's drop (`push_distance` times the approach's
        downward share). Without it a part held fast was let go again (Regrasp opens the jaws),
        often knocked aside for the next attempt."""
        plan = self._plan()
        T_lift = np.asarray(plan.T_map_lift, dtype=np.float64)
        closed = self._opening(open_=False)
        goals = []
        for fraction in LIFT_FRACTIONS:
            T = T_lift.copy()
            T[2, 3] = T_lift[2, 3] - (1.0 - fraction) * self.ctx.config.lift_height
            goals.append(Pose(T, closed, line=True))
        T_pre = np.asarray(plan.T_map_pregrasp, dtype=np.float64)
        if T_pre[2, 3] > float(plan.T_map_grasp[2, 3]) + RETRACE_MIN_RISE:
            goals.append(Pose(T_pre, closed, line=True))
        return goals

    def _verify(self, when: str, final: bool) -> Status:
        cfg = self.ctx.config
        q, load = self.ctx.arm.gripper()
        self.log("grasp_check", when=when, gripper_q=float(q), gripper_load=float(load))
        if not held(q, load, cfg.held_min_opening, cfg.held_min_torque):
            raise SkillFailure(f"grasp slipped {when}: gripper at {q:.3f} rad, load {load:.2f} N m")
        if final:
            self.write(keys.GRASP_HELD, True)
        return Status.SUCCESS


class Regrasp(SkillTree):
    """Recovery: open the gripper, back off straight to the pre-grasp pose (if there is a plan)."""

    def __init__(self, ctx: RobotContext, name: str = "Regrasp") -> None:
        def plan() -> Any:
            return self.read(keys.GRASP_PLAN)

        back_off = ArmTo(
            ctx,
            lambda: Pose(plan().T_map_pregrasp, ctx.config.gripper_open, line=True),
            what="back off",
            name="BackOff",
        )
        sequence = py_trees.composites.Sequence(
            "OpenAndBackOff",
            memory=True,
            children=[
                Gripper(ctx, lambda: ctx.config.gripper_open, name="Open"),
                only_if(lambda: plan() is not None, back_off, name="IfPlanned"),
            ],
        )
        super().__init__(name, ctx, sequence, reads=(keys.GRASP_PLAN,), uses_arm=True)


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
        prepare=("wrist_multiview", "part_query"),
        writes=(keys.GRASP_HELD,),
        clears=(keys.OBJECT_CLUSTER, keys.PART_CLUSTER, keys.GRASP_PLAN),
        goal=lambda p: {"grasp": True},
        from_task=lambda task: {} if task.intent == "grasp" else None,
        summary="open, push onto the planned part, close, lift; held only if the gripper says so",
    )
)
