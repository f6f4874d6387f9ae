"""OpenPushCloseGrasp: the paper's open, push, close grasp, with success checked from the arm
and the wrist camera.

open the gripper → plan (OMPL) and move to the pre-grasp pose → push along the approach to the
grasp pose → close → lift. Held only if all of these pass (skills/hold_check.py has the
geometry and why each tolerance is what it is):

- after closing and again after lifting (`grasp_check` events, with the figures): the gripper
  stopped short of fully closed (something between the jaws: `q <= -held_min_opening`) and its
  load is at least `held_min_torque` (the Z1 reports the gripper motor's torque; the
  simulator's report of the jaws' contact comes through the same reading), else "grasp slipped
  ..."; and the gap that angle leaves between the jaws agrees with the part's measured width
  (between its points' span where the fingers close and the plan's `part_thickness` across the
  whole part): the finger tips' gap at most 12 mm narrower than the lesser, the TCP's at most
  10 mm wider than the greater, else "grasp check after ...: jaws at 14 mm (12 at the palm to
  14 at the tips), the part measured 40 mm: narrower than it by ...";
- after the lift and `LOOK_SETTLE` s (a `grasp_look` event): a wrist frame shows at least
  `MIN_VIEW_AREA` of points near the jaws, past the gripper's own boxes and above where the
  support would be had it come up with them, else "grasp check after lift: the wrist camera
  sees 0 mm^2 near the jaws ...: nothing came up with them". The camera under the fixed jaw
  cannot see between the finger faces (the jaw's plate is in the way, and most of the fingers
  are inside its 7 cm minimum range): what it sees is the held thing sticking out beside and
  beyond them. Where that is too little (a tool held across its grip by a side approach: the
  grip's ends lie within the camera's minimum range or behind the jaw), the head camera's
  frame of the same instant is the second witness: at least `HEAD_MIN_POINTS` of its pixels
  near the lifted jaws (`HEAD_VIEW_MARGIN` off the gripper's boxes) above the risen support.

The frames are captured when the look starts and counted in a job (`Perceive`), not in a tick.
A failure of any check fails the attempt; the step's recoveries regrasp.

`Regrasp` (a recovery): open the gripper and back off along the approach to the pre-grasp pose,
so that the retried grasp starts clear of the object.

Reads: GRASP_PLAN. Writes: GRASP_HELD.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable, Literal

import numpy as np
import py_trees
from py_trees.common import Status
from pydantic import Field

from motion.grasp import SUPPORT_CLEARANCE, z1_jaws
from skills import keys
from skills.actions import ArmTo, Gripper, Perceive, Pose, Stand
from skills.actions.flow import only_if
from skills.base import Do, SkillFailure, SkillTree
from skills.context import RobotContext
from skills.hold_check import (
    HEAD_MIN_POINTS,
    HEAD_VIEW_MARGIN,
    MIN_VIEW_AREA,
    JawsView,
    jaw_gaps,
    jaws_view,
    risen_support_z,
    support_below_tcp,
    support_depth,
    width_between_fingers,
    width_disagreement,
)
from skills.registry import register
from skills.spec import SkillSpec, StepParams

#: Fractions of the plan's lift tried in order when the arm cannot go straight up that far.
LIFT_FRACTIONS = (1.0, 0.5, 0.4)
MIN_LIFT = 0.04
"""Least rise (m) of the TCP above the grasp pose that counts as a lift: clear of the support
by more than its surface's bumps and the part's settling in the jaws. A quarter of the 12 cm
`lift_height` (3 cm, the last fallback before) brought a banana up 2.2 cm (it turned in the
jaws), and the robot called that a fetch."""
#: s: wait after the lift before the wrist look (an arm that just stopped still swings, and so
#: does what hangs from the jaws).
LOOK_SETTLE = 0.3


@lru_cache(maxsize=1)
def _kinematics() -> Any:
    """The Z1's kinematics (the TCP in `link00`), loaded once."""
    from motion.z1_kinematics import Z1Kinematics

    return Z1Kinematics()


def held(gripper_q: float, gripper_load: float, min_opening: float, min_load: float) -> bool:
    """True if the jaws stopped on something (not fully closed) and push against it."""
    return gripper_q <= -min_opening and abs(gripper_load) >= min_load


class OpenPushCloseGrasp(SkillTree):
    """Grasp the planned part; success only when the gripper and the wrist camera show it held.

    Stand (the plan's stance) -> open (Gripper) -> pre-grasp (ArmTo, planned) -> push (ArmTo,
    straight) -> close (Gripper) -> held at the part's width? -> lift (ArmTo, straight, by less
    if need be, else back along the push) -> held at the part's width? -> settle -> look at the
    jaws (Perceive: a wrist frame). Every lift tried raises the jaws at least `MIN_LIFT`. The
    moves carry the *commanded* opening: the measured angle reads a hair outside the limits at
    a stop, and a jaw held off by a touch must not be commanded to stay there; the lift keeps
    commanding the closed gripper (commanding where the jaws stalled would end the squeeze).
    """

    def __init__(self, ctx: RobotContext, name: str = "OpenPushCloseGrasp") -> None:
        children = [
            Do("HavePlan", ctx, self._have_plan),
            Stand(ctx, self._stance, name="StandForObject"),
            Gripper(ctx, lambda: self._opening(open_=True), name="Open"),
            ArmTo(
                ctx, lambda: Pose(self._plan().T_map_pregrasp, self._opening(True)), what="pre-grasp", name="PreGrasp"
            ),
            ArmTo(
                ctx, lambda: Pose(self._plan().T_map_grasp, self._opening(True), line=True), what="push", name="Push"
            ),
            Gripper(ctx, lambda: self._opening(open_=False), name="Close"),
            Do("HeldAfterClosing", ctx, lambda: self._verify("after closing")),
            ArmTo(ctx, self._lift_goals, what="lift", prefix="cannot lift: ", name="Lift"),
            Do("HeldAfterLift", ctx, lambda: self._verify("after lift")),
            Do("Settle", ctx, self._settled, start=self._start_settle),
            Perceive(ctx, self._look_at_jaws, on_result=self._judge_look, name="LookAtJaws"),
        ]
        sequence = py_trees.composites.Sequence("OpenPushClose", memory=True, children=children)
        super().__init__(
            name,
            ctx,
            sequence,
            reads=(keys.GRASP_PLAN, keys.PART_CLUSTER),
            writes=(keys.GRASP_HELD,),
            uses_arm=True,
            on_start=self._start,
        )

    def _start(self) -> None:
        self.write(keys.GRASP_HELD, False)
        self._width: tuple[float, float | None] | None = None

    def _plan(self) -> Any:
        plan = self.read(keys.GRASP_PLAN)
        if plan is None:
            raise SkillFailure("no grasp plan on the blackboard: run part_query first")
        return plan

    def _stance(self) -> float:
        """The stance PartQuery found the plan reachable from (m from nominal)."""
        return float(self._plan().body_height)

    def _have_plan(self) -> Status:
        self._plan()
        return Status.SUCCESS

    def _opening(self, open_: bool) -> float:
        """The plan's opening or closing command (rad; motion.grasp sizes both to the part)."""
        plan = self._plan()
        return plan.gripper_open if open_ else plan.gripper_close

    def _lift_goals(self) -> list[Pose]:
        """Straight up by the plan's lift, else by half or 40 % of it, else back out along the
        push to the pre-grasp pose, if that is `MIN_LIFT` higher.

        Why the last: near the edge of the arm's workspace (a tilted approach over a far table)
        no straight vertical line may exist while the push's own line, just followed, does;
        retracing it raises the part by the push's drop (`push_distance` times the approach's
        downward share). Without it a part held fast was let go again (Regrasp opens the jaws),
        often knocked aside for the next attempt."""
        plan = self._plan()
        T_lift = np.asarray(plan.T_map_lift, dtype=np.float64)
        closed = self._opening(open_=False)
        candidates = []
        for fraction in LIFT_FRACTIONS:
            T = T_lift.copy()
            T[2, 3] = T_lift[2, 3] - (1.0 - fraction) * self.ctx.config.lift_height
            candidates.append(T)
        candidates.append(np.asarray(plan.T_map_pregrasp, dtype=np.float64))
        lowest = float(plan.T_map_grasp[2, 3]) + MIN_LIFT - 1e-9
        return [Pose(T, closed, line=True) for T in candidates if T[2, 3] >= lowest]

    def _part_width(self) -> tuple[float, float | None]:
        """(the plan's width across the part, its width between the fingers or None), m: the
        second from the part's points (PART_CLUSTER, what the plan was made from) where the
        fingers close at the grasp pose, above the support (bounded by the plan's clearance).
        The jaws must agree with some width between the two (`width_disagreement`)."""
        if self._width is None:
            plan, cluster, jaws = self._plan(), self.read(keys.PART_CLUSTER), z1_jaws()
            between = None
            if cluster is not None:
                T = np.asarray(plan.T_map_grasp, dtype=np.float64)
                floor = float(T[2, 3]) - support_below_tcp(jaws, T, plan.gripper_open) + SUPPORT_CLEARANCE
                between = width_between_fingers(cluster.points, T, jaws, floor)
            self._width = (float(plan.part_thickness), between)
        return self._width

    def _verify(self, when: str) -> Status:
        """The gripper's reading: stopped on something with load, at a gap that fits the part."""
        cfg = self.ctx.config
        q, load = self.ctx.arm.gripper()
        gaps = jaw_gaps(z1_jaws(), float(q))
        across, between = self._part_width()
        self.log(
            "grasp_check",
            when=when,
            gripper_q=float(q),
            gripper_load=float(load),
            gap_palm_mm=round(gaps.palm * 1000, 1),
            gap_tcp_mm=round(gaps.tcp * 1000, 1),
            gap_tip_mm=round(gaps.tip * 1000, 1),
            part_mm=round(across * 1000, 1),
            between_fingers_mm=None if between is None else round(between * 1000, 1),
        )
        if not held(q, load, cfg.held_min_opening, cfg.held_min_torque):
            raise SkillFailure(f"grasp slipped {when}: gripper at {q:.3f} rad, load {load:.2f} N m")
        widths = (across, across) if between is None else (min(across, between), max(across, between))
        why = width_disagreement(gaps, *widths)
        if why is not None:
            measured = f"{across * 1000:.0f} mm" + (
                "" if between is None else f" across it, {between * 1000:.0f} mm between the fingers"
            )
            raise SkillFailure(
                f"grasp check {when}: jaws at {gaps.tcp * 1000:.0f} mm ({gaps.palm * 1000:.0f} at the palm to "
                f"{gaps.tip * 1000:.0f} at the tips), the part measured {measured}: {why}"
            )
        return Status.SUCCESS

    def _start_settle(self) -> None:
        self._look_at = self.ctx.clock.now() + LOOK_SETTLE

    def _settled(self) -> Status:
        return Status.SUCCESS if self.ctx.clock.now() >= self._look_at else Status.RUNNING

    def _look_at_jaws(self) -> Callable[[Any], JawsLook]:
        """The wrist and head frames and the poses they were taken at, now; the job counts
        what each shows near the jaws (the head's only if the wrist's is too little)."""
        camera = self.ctx.wrist_camera
        if camera is None:
            raise SkillFailure("grasp check after lift: no wrist camera to look at the jaws")
        jaws, plan = z1_jaws(), self._plan()
        q, _ = self.ctx.arm.gripper()
        T_map_tcp = self.ctx.T_map_base() @ self.ctx.T_base_arm @ _kinematics().fk(self.ctx.arm.q())
        wrist, head = camera.capture(), self.ctx.head_camera.capture()
        below = support_depth(jaws, plan.T_map_grasp, plan.gripper_open, plan.support_z)
        min_z = risen_support_z(float(T_map_tcp[2, 3]), below)

        def count(cancel: Any) -> JawsLook:
            seen = jaws_view(wrist, T_map_tcp, jaws, float(q), min_z)
            if seen.area >= MIN_VIEW_AREA:
                return JawsLook(seen, None)
            return JawsLook(seen, jaws_view(head, T_map_tcp, jaws, float(q), min_z, margin=HEAD_VIEW_MARGIN))

        return count

    def _judge_look(self, look: JawsLook) -> Status:
        """Held only if enough of what the wrist camera sees near the jaws came up with them,
        or, where it sees too little, enough of what the head camera sees."""
        view, head = look.wrist, look.head
        self.log(
            "grasp_look",
            points=view.points,
            area_mm2=round(view.area * 1e6, 1),
            min_area_mm2=round(MIN_VIEW_AREA * 1e6, 1),
            hidden=view.hidden,
            low=view.low,
            head_points=None if head is None else head.points,
            head_low=None if head is None else head.low,
            head_min_points=HEAD_MIN_POINTS,
        )
        if view.area < MIN_VIEW_AREA and (head is None or head.points < HEAD_MIN_POINTS):
            raise SkillFailure(
                f"grasp check after lift: the wrist camera sees {view.area * 1e6:.0f} mm^2 near the jaws above the "
                f"support (needs {MIN_VIEW_AREA * 1e6:.0f}; {view.points} points, {view.low} lower) and the head "
                f"camera {0 if head is None else head.points} pixels (needs {HEAD_MIN_POINTS}): nothing came up "
                "with them"
            )
        self.write(keys.GRASP_HELD, True)
        return Status.SUCCESS


@dataclass(frozen=True)
class JawsLook:
    """What the look after the lift counted: the wrist frame's view, and the head frame's
    (None when the wrist's was enough)."""

    wrist: JawsView
    head: JawsView | None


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
        summary="open, push onto the planned part, close, lift; held only if the gripper's reading, its width "
        "and a wrist look agree",
    )
)
