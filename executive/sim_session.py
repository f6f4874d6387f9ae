"""A `Session` in simulation: the mission's world in MuJoCo, in lock-step on a `SimClock`.

The simulation harness (`sim.harness.SimHarness`) steps physics, the B1/Z1 controller stand-ins
and the drivers' cycles over in-memory transports; the skills see only the real drivers
(`B1Base`, `Z1Arm` through `skills.hardware` adapters), the simulated cameras and the perception
service. Ground truth (what is held, which part, where the robot went, what it touched) is read
here for the report and the tests; it never reaches the skills.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from executive.mission import Mission, step_name

#: Ground truth: an object counts as lifted this far above where it rested, m.
LIFT_MIN = 0.03
#: Ground truth: navigation reached a receptacle within this distance of its footprint, m.
REACH_MAX = 1.0


def _receptacle_footprint(receptacle: Any) -> tuple[np.ndarray, float, np.ndarray]:
    x, y, yaw_deg = receptacle.pose
    return np.array([x, y]), math.radians(yaw_deg), np.asarray(receptacle.size[:2], dtype=float) / 2.0


def distance_to_receptacle(receptacle: Any, xy: np.ndarray) -> float:
    """Distance (m) from a point to a receptacle's footprint rectangle (0 inside)."""
    centre, yaw, half = _receptacle_footprint(receptacle)
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(xy, dtype=float) - centre
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    outside = np.maximum(np.abs(local) - half, 0.0)
    return float(np.linalg.norm(outside))


def regions_at(spec: Any, x: float, y: float) -> list[str]:
    """Labels of the world's ground regions under a point (rectangles min/max)."""
    out = []
    for region in spec.regions:
        (x0, y0), (x1, y1) = region.min, region.max
        if x0 <= x <= x1 and y0 <= y <= y1:
            out.append(region.label)
    return out


def _goal_texts(mission: Mission) -> dict[str, Any]:
    goal: dict[str, Any] = {"target": None, "object": None, "part": None, "within": None, "grasp": False,
                            "avoid": []}
    for step in mission.steps:
        name = step_name(step)
        if name == "navigate_to":
            goal["target"] = step.navigate_to.target
            goal["avoid"] += [a for a in step.navigate_to.avoid if a not in goal["avoid"]]
        elif name == "search_object":
            goal["object"], goal["within"] = step.search_object.object, step.search_object.within
        elif name == "part_query":
            goal["part"] = step.part_query.part
        elif name == "grasp":
            goal["grasp"] = True
    return goal


def _label_matches(text: str | None, label: str) -> bool:
    """'red apple' matches an object labelled 'apple'; 'mug' matches 'mug'."""
    if not text:
        return False
    text, label = text.lower(), label.lower()
    return text == label or text.endswith(" " + label) or label.endswith(" " + text) or label == text.split()[-1]


class SimSession:
    """The simulated robot for one run. Build with `SimSession.open(mission, log)`."""

    def __init__(self, mission: Mission, harness: Any, ctx: Any) -> None:
        self.mission = mission
        self.harness = harness
        self.ctx = ctx
        self.world = harness.world
        self.spec = self.world.spec
        self.goal = _goal_texts(mission)
        self.description = f"simulation: {mission.world}, seed {mission.seed or 0}"
        self._rest_z = {name: float(self.world.object_pose(name)[2, 3]) for name in self.world.built.object_body}
        self._region_time: dict[str, float] = {}
        self._region_path: dict[str, float] = {}
        self._path_length = 0.0
        self._last_xy = np.array(self.world.base_pose()[:2])
        self._closest_person = math.inf  # m, base centre to a person's centre

    @classmethod
    def open(cls, mission: Mission, log: Callable[[str, Mapping[str, Any]], None] | None = None,
             image_size: tuple[int, int] | None = None, world: Any | None = None) -> "SimSession":
        """`world` (a `sim.world_spec.WorldSpec`) replaces `mission.world` (benchmarks pass
        randomised variants of a world this way)."""
        from perception.service import make_perception
        from sim.harness import SimHarness
        from skills.context import RobotContext, SkillConfig
        from skills.hardware import B1Handle, Z1Handle
        from skills.worker import Worker

        kwargs: dict[str, Any] = {"seed": mission.seed or 0}
        if image_size is not None:
            kwargs["image_size"] = image_size
        if world is None and mission.start is not None:
            world = _with_start(mission)
        harness = SimHarness(world if world is not None else mission.world, **kwargs)
        try:
            ctx = RobotContext(
                base=B1Handle(harness.base),
                arm=Z1Handle(harness.arm),
                head_camera=harness.head_camera,
                wrist_camera=harness.wrist_camera,
                perception=make_perception(mission.perception),
                clock=harness.clock,
                config=SkillConfig(tick_period=1.0 / mission.rate_hz,
                                   battery_low_soc=100.0 * mission.battery_min),
                worker=Worker(deterministic=True),
                T_base_arm=harness.T_base_arm,
            )
            if log is not None:
                ctx.log = log
        except BaseException:
            _close(harness)
            raise
        return cls(mission, harness, ctx)

    # -- Session ---------------------------------------------------------------------------

    def advance(self, dt: float) -> None:
        self.harness.step(dt)
        x, y, _ = self.world.base_pose()
        xy = np.array([x, y])
        step = float(np.linalg.norm(xy - self._last_xy))
        self._path_length += step
        self._last_xy = xy
        label = self.harness.ground_truth.ground_under_robot()
        self._region_time[label] = self._region_time.get(label, 0.0) + dt
        self._region_path[label] = self._region_path.get(label, 0.0) + step
        for px, py in self.harness.ground_truth.people().values():
            self._closest_person = min(self._closest_person, math.hypot(px - x, py - y))

    def safe_stop(self, reason: str) -> dict[str, Any]:
        """Zero the base, hold the arm, and let simulated time run until the base is at rest."""
        self.ctx.stop_motion(reason)
        settle = 0.0
        while settle < 3.0:
            speed = float(np.linalg.norm(self.world.base_velocity()[:2]))
            turn = abs(self.world.base_velocity()[2])
            if speed < 0.01 and turn < 0.02 and settle >= 0.1:
                break
            self.advance(0.05)
            settle += 0.05
        vx, vy, wz = self.world.base_velocity()
        return {
            "base_velocity": [round(vx, 4), round(vy, 4), round(wz, 4)],
            "base_velocity_command": [round(float(v), 4) for v in self.ctx.base.commanded_velocity()],
            "arm_moving": bool(self.ctx.arm.is_moving()),
            "settle_s": round(settle, 3),
        }

    def facts(self) -> dict[str, Any]:
        x, y, yaw = self.world.base_pose()
        grasp = self.world.grasp
        facts = {"base": f"x {x:.2f} m  y {y:.2f} m  yaw {math.degrees(yaw):.0f}°",
                 "under": self.harness.ground_truth.ground_under_robot()}
        if grasp is not None:
            facts["gripper"] = f"holding {grasp.object_label} by {', '.join(grasp.parts)}"
        calls = getattr(self.ctx.perception, "calls", None)
        if calls:
            facts["perception"] = ", ".join(f"{k} {v}" for k, v in sorted(calls.items()))
        return facts

    def ground_truth(self) -> dict[str, Any]:
        """What really happened, with the mission's goal checked against it."""
        world, goal = self.world, self.goal
        x, y, yaw = world.base_pose()
        grasp = world.grasp
        held = None
        if grasp is not None:
            lifted = float(world.object_pose(grasp.instance)[2, 3]) - self._rest_z.get(grasp.instance, 0.0)
            held = {"instance": grasp.instance, "object": grasp.object_label, "parts": list(grasp.parts),
                    "lifted_m": round(lifted, 4)}
        checks: dict[str, bool] = {}
        target_distance = None
        if goal["target"] is not None:
            matches = [r for r in self.spec.receptacles if r.label == goal["target"] or r.name == goal["target"]]
            if matches:
                target_distance = min(distance_to_receptacle(r, np.array([x, y])) for r in matches)
                checks["reached_target"] = target_distance <= REACH_MAX
        if goal["grasp"]:
            checks["object_held"] = bool(held and _label_matches(goal["object"], held["object"])
                                         and held["lifted_m"] >= LIFT_MIN)
            if goal["part"]:
                checks["part_held"] = bool(held and checks["object_held"] and goal["part"] in held["parts"])
        run_time = max(self.ctx.clock.now(), 1e-9)
        avoid_fraction = {area: round(self._region_time.get(area, 0.0) / run_time, 4) for area in goal["avoid"]
                          if area != "person"}
        path = max(self._path_length, 1e-9)
        avoid_path = {area: round(self._region_path.get(area, 0.0) / path, 4) for area in goal["avoid"]
                      if area != "person"}
        people = [c for c in world.contacts if c.object_label == "person" or c.instance in
                  {p.name for p in self.spec.people}]
        return {
            "base_pose": [round(x, 4), round(y, 4), round(yaw, 4)],
            "path_length_m": round(self._path_length, 3),
            "held": held,
            "target_distance_m": None if target_distance is None else round(target_distance, 3),
            "region_time_s": {k: round(v, 3) for k, v in sorted(self._region_time.items())},
            "avoid_time_fraction": avoid_fraction,
            "avoid_path_fraction": avoid_path,
            "region_path_m": {k: round(v, 3) for k, v in sorted(self._region_path.items())},
            "closest_person_m": None if math.isinf(self._closest_person) else round(self._closest_person, 3),
            "contacts": [{"t": round(c.time, 3), "robot": c.robot_part, "with": c.instance, "label": c.object_label}
                         for c in world.contacts[:50]],
            "person_collisions": len(people),
            "checks": checks,
            "task_success": bool(checks) and all(checks.values()),
        }

    def close(self) -> None:
        try:
            self.ctx.worker.shutdown()
        finally:
            _close(self.harness)


def _with_start(mission: Mission) -> Any:
    """The mission's world with the robot starting at `mission.start`."""
    from sim.catalog import load_world
    from sim.world_spec import check_world

    assert mission.start is not None
    spec = load_world(mission.world)
    start = (mission.start.x, mission.start.y, mission.start.yaw)  # degrees, as world files
    return check_world(spec.model_copy(update={"robot_start": start}), source=f"{mission.world} (start from the mission)")


def _close(harness: Any) -> None:
    close = getattr(harness, "close", None)
    if callable(close):
        close()
