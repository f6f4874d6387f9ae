"""`RobotContext`: everything a skill touches, bundled once per run.

The runner (from the simulation harness or from hardware config) or the test kit builds one and
hands it to every skill. Skills never see where it came from: the base and arm are drivers that
speak wire protocols, the cameras produce `RGBDFrame`s, the perception service is local or remote.

Frames: the base's odometry frame is taken as `map` (the simulator's odometry is exact; on
hardware a localiser would supply `T_map_odom`, see `RobotContext.T_map_odom`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from drivers.camera import Camera
from drivers.clock import Clock
from motion.z1_kinematics import DEFAULT_T_BASE_ARM
from perception.types import PerceptionService
from skills.robot import ArmHandle, BaseHandle
from skills.worker import Worker

#: Run-log callback: `log(event, fields)`; the runner writes JSON lines, tests collect them.
RunLog = Callable[[str, Mapping[str, Any]], None]


def discard_log(event: str, fields: Mapping[str, Any]) -> None:
    """A run log that keeps nothing."""


@dataclass
class SkillConfig:
    """Tunables shared by the skills. SI units; angles in rad.

    The defaults suit the B1 + Z1 and the built-in worlds; a mission's or robot's config may
    override any of them by name.
    """

    #: Tick period of the tree, s (the runner's rate; skills integrate time with it).
    tick_period: float = 0.1
    #: Base goal tolerances: position (m) and heading towards the target (rad).
    goal_tolerance_xy: float = 0.25
    goal_tolerance_yaw: float = 0.35
    #: Standoff distance from a receptacle's edge for the base, m.
    standoff: float = 0.7
    #: Re-query perception and re-plan the base path every this many seconds while moving.
    replan_period: float = 1.0
    #: A pose that only faces the receptacle (none within the arm's reach is free) is accepted
    #: up to this far from its point, m (a tall shelf beside the base). Farther, the way near it
    #: is blocked (a person standing there): NavigateTo waits up to `blocked_patience` s for a
    #: nearer pose, re-planning every `replan_period`, then fails rather than stop far away.
    facing_max_distance: float = 1.2
    blocked_patience: float = 20.0
    #: Preferred base standoff from an object to be grasped, m (when it is out of reach): the
    #: Z1's mount is 0.2 m ahead of the base centre and it reaches about 0.7 m, so at 0.7 the
    #: object is ~0.5 m from the mount, leaving room for a tilted approach and the lift.
    object_standoff: float = 0.7
    #: Capture and integrate a head frame every this many seconds while a skill runs.
    head_frame_period: float = 0.5
    #: A located cluster counts as "seen" at this score or higher (perception's own locate
    #: threshold, 0.6, as calibrated on its scores: a stricter one here dropped real, far views).
    min_cluster_score: float = 0.6
    #: Search radius around the receptacle for its objects, m.
    search_radius: float = 0.6
    #: Turn angles tried when the object is not seen at first (rad, relative to current yaw).
    look_around_yaws: tuple[float, ...] = (0.6, -1.2)
    #: Grid cost of ground the mission says to avoid (a lawn): a metre on it is priced like
    #: 1 + avoid_cost metres of free floor (finite, so narrow gaps beside it stay usable).
    avoid_cost: float = 100.0
    #: A re-located object's cluster is the same object if its centroid is within this, m: a
    #: mug's size plus how far a few coarse far-away points can put its centroid (0.19 m seen at
    #: 160x120), less than the gap to a neighbouring false positive (0.34 m seen).
    same_object_radius: float = 0.25
    #: Wrist views: distance from the object, m, and elevation above it, rad.
    view_distance: float = 0.28
    view_elevation: float = 0.8
    #: Wrist-frame depth closer than this is the gripper's own jaws, m (dropped before integrating).
    wrist_self_depth: float = 0.10
    #: The arm's folded pose for driving, rad (joints 1..6).
    arm_stow_q: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    #: OMPL time budget per plan, s (wall).
    arm_plan_budget: float = 2.0
    #: Gripper: open and closed command, rad ([-pi/2, 0], negative is open).
    gripper_open: float = -1.2
    gripper_closed: float = 0.0
    #: Held if, after closing, the gripper stops at least this far from fully closed (rad) ...
    held_min_opening: float = 0.02
    #: ... and its load is at least this (N m).
    held_min_torque: float = 0.3
    #: Lift after closing, m.
    lift_height: float = 0.12
    #: Battery state of charge below which the guard fails the mission, %.
    battery_low_soc: float = 15.0
    #: Settle time after a gripper command, s.
    gripper_settle: float = 0.6


@dataclass
class Health:
    """Facts the guards check, set by drivers' wrappers and skills as they find them."""

    estop: threading.Event = field(default_factory=threading.Event)
    perception_error: str | None = None

    def trigger_estop(self) -> None:
        self.estop.set()


@dataclass
class RobotContext:
    """What skills need. Built by the runner or the test kit; shared by all skills of a run."""

    base: BaseHandle
    arm: ArmHandle
    head_camera: Camera
    perception: PerceptionService
    clock: Clock
    wrist_camera: Camera | None = None
    log: RunLog = discard_log
    config: SkillConfig = field(default_factory=SkillConfig)
    worker: Worker = field(default_factory=Worker)
    health: Health = field(default_factory=Health)
    #: Where the arm's base (link00) sits on the robot: 4x4 `T_base_arm`.
    T_base_arm: NDArray[np.float64] = field(default_factory=lambda: DEFAULT_T_BASE_ARM.copy())
    #: Odometry to map (identity in simulation).
    T_map_odom: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    #: The motion planners (motion.planners.Planners), built on first use if left None.
    planners: Any = None

    def stop_motion(self, reason: str) -> None:
        """Zero the base's velocity and hold the arm where it is, at once; log why."""
        self.base.stop()
        self.arm.hold()
        self.log("stop_motion", {"reason": reason, "t": self.clock.now()})

    def T_map_base(self) -> NDArray[np.float64]:
        """The base's pose in `map`, 4x4."""
        return self.T_map_odom @ self.base.T_odom_base()


def planners_for(ctx: RobotContext) -> Any:
    """The context's planners (motion.planners.Planners), building `MotionPlanners` on first use."""
    if ctx.planners is None:
        from motion.planners import MotionPlanners

        ctx.planners = MotionPlanners(T_base_arm=ctx.T_base_arm, perception=ctx.perception, config=ctx.config)
    return ctx.planners


def mission_config(rate_hz: float, battery_min: float) -> SkillConfig:
    """The skills' settings for a mission: its tick period (s) and battery floor (fraction)."""
    return SkillConfig(tick_period=1.0 / rate_hz, battery_low_soc=100.0 * battery_min)


def build_context(
    base: Any,
    arm: Any,
    head_camera: Camera,
    wrist_camera: Camera | None,
    perception: PerceptionService,
    clock: Clock,
    T_base_arm: NDArray[np.float64],
    config: SkillConfig | None = None,
    log: RunLog | None = None,
    deterministic: bool = True,
) -> RobotContext:
    """The one place a `RobotContext` is assembled: the project's `B1Base` and `Z1Arm` drivers
    (started) in the skills' handles, the cameras, perception and clock. `deterministic` runs
    long work inside the tick (lock-step simulation); hardware runs it in threads."""
    from skills.hardware import B1Handle, Z1Handle

    return RobotContext(
        base=B1Handle(base),
        arm=Z1Handle(arm),
        head_camera=head_camera,
        wrist_camera=wrist_camera,
        perception=perception,
        clock=clock,
        log=log if log is not None else discard_log,
        config=config if config is not None else SkillConfig(),
        worker=Worker(deterministic=deterministic),
        T_base_arm=np.asarray(T_base_arm, dtype=np.float64),
    )
