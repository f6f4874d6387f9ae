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

from executive.missions.model import Mission, step_name, step_params
from sim.judge import Goal, Judge


def mission_goal(mission: Mission) -> Goal:
    """What the mission's steps ask, for the simulator's judge: each step's spec says which goal
    fields it sets (`SkillSpec.goal`); later steps override, `avoid` accumulates."""
    from skills.registry import spec_of

    fields: dict[str, Any] = {}
    avoid: list[str] = []
    for step in mission.steps:
        spec = spec_of(step_name(step))
        if spec.goal is None:
            continue
        for key, value in spec.goal(step_params(step)).items():
            if key == "avoid":
                avoid += [a for a in value if a not in avoid]
            else:
                fields[key] = value
    return Goal(**fields, avoid=tuple(avoid))


def _teacher_seeded(perception: Any, seed: int) -> Any:
    """The mission's perception config with the simulated teacher's noise seeded from the run's
    seed, unless the mission sets the teacher's seed itself."""
    from perception.config import parse_config

    config = parse_config(perception)
    if "seed" in config.teacher.model_fields_set:
        return config
    return config.model_copy(update={"teacher": config.teacher.model_copy(update={"seed": seed})})


class SimSession:
    """The simulated robot for one run. Build with `SimSession.open(mission, log)`."""

    def __init__(self, mission: Mission, harness: Any, ctx: Any) -> None:
        self.mission = mission
        self.harness = harness
        self.ctx = ctx
        self.world = harness.world
        self.spec = self.world.spec
        self.goal = mission_goal(mission)
        self.description = f"simulation: {mission.world}, seed {mission.seed or 0}"
        built = self.world.built
        self._rest_z = {name: float(self.world.object_pose(name)[2, 3]) for name in built.object_body}
        self.judge = Judge(self.spec, built.objects, {n: np.asarray(pos) for n, (pos, _) in built.object_home.items()})
        self._region_time: dict[str, float] = {}
        self._region_path: dict[str, float] = {}
        self._path_length = 0.0
        self._last_xy = np.array(self.world.base_pose()[:2])
        self._closest_person = math.inf  # m, base centre to a person's centre

    @classmethod
    def open(
        cls,
        mission: Mission,
        log: Callable[[str, Mapping[str, Any]], None] | None = None,
        image_size: tuple[int, int] | None = None,
        world: Any | None = None,
        faults: Any | None = None,
    ) -> "SimSession":
        """`world` (a `sim.world_spec.WorldSpec`) replaces `mission.world` (benchmarks pass
        randomised variants of a world this way). `faults`: an `executive.run.faults.FaultSpec`
        (or its text) applied to both driver links."""
        from perception.service import make_perception
        from sim.harness import SimHarness
        from skills.context import build_context, mission_config

        kwargs: dict[str, Any] = {"seed": mission.seed or 0}
        if image_size is not None:
            kwargs["image_size"] = image_size
        if world is None and mission.start is not None:
            world = _with_start(mission)
        harness = SimHarness(world if world is not None else mission.world, **kwargs)
        try:
            if faults:
                from executive.run.faults import apply_faults, parse_faults

                apply_faults(harness, parse_faults(faults) if isinstance(faults, str) else faults, mission.seed or 0)
            ctx = build_context(
                harness.base,
                harness.arm,
                harness.head_camera,
                harness.wrist_camera,
                make_perception(_teacher_seeded(mission.perception, mission.seed or 0)),
                harness.clock,
                harness.T_base_arm,
                config=mission_config(mission.rate_hz, mission.battery_min),
                log=log,
            )
        except BaseException:
            _close(harness)
            raise
        session = cls(mission, harness, ctx)
        if faults:
            session.description += f", faults {getattr(faults, 'text', faults)}"
        return session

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
        facts = {
            "base": f"x {x:.2f} m  y {y:.2f} m  yaw {math.degrees(yaw):.0f}°",
            "under": self.harness.ground_truth.ground_under_robot(),
        }
        if grasp is not None:
            facts["gripper"] = f"holding {grasp.object_label} by {', '.join(grasp.parts) or 'no single part'}"
        calls = getattr(self.ctx.perception, "calls", None)
        if calls:
            facts["perception"] = ", ".join(f"{k} {v}" for k, v in sorted(calls.items()))
        return facts

    def ground_truth(self) -> dict[str, Any]:
        """What really happened, with the mission's goal checked against it by `sim.judge`."""
        world, goal = self.world, self.goal
        x, y, yaw = world.base_pose()
        grasp = world.grasp
        lifted = 0.0
        if grasp is not None:
            lifted = float(world.object_pose(grasp.instance)[2, 3]) - self._rest_z.get(grasp.instance, 0.0)
        verdict = self.judge.verdict(goal, (x, y), grasp, lifted, self._region_path, self._path_length, yaw)
        run_time = max(self.ctx.clock.now(), 1e-9)
        avoid_fraction = {
            area: round(self._region_time.get(area, 0.0) / run_time, 4) for area in goal.avoid if area != "person"
        }
        path = max(self._path_length, 1e-9)
        avoid_path = {
            area: round(self._region_path.get(area, 0.0) / path, 4) for area in goal.avoid if area != "person"
        }
        people = [
            c for c in world.contacts if c.object_label == "person" or c.instance in {p.name for p in self.spec.people}
        ]
        target = verdict.target_distance_m
        return {
            "base_pose": [round(x, 4), round(y, 4), round(yaw, 4)],
            "path_length_m": round(self._path_length, 3),
            "held": verdict.held,
            "target_distance_m": None if target is None else round(target, 3),
            "region_time_s": {k: round(v, 3) for k, v in sorted(self._region_time.items())},
            "avoid_time_fraction": avoid_fraction,
            "avoid_path_fraction": avoid_path,
            "region_path_m": {k: round(v, 3) for k, v in sorted(self._region_path.items())},
            "closest_person_m": None if math.isinf(self._closest_person) else round(self._closest_person, 3),
            "contacts": [
                {"t": round(c.time, 3), "robot": c.robot_part, "with": c.instance, "label": c.object_label}
                for c in world.contacts[:50]
            ],
            "person_collisions": len(people),
            "checks": verdict.checks,
            "task_success": verdict.task_success,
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
    return check_world(
        spec.model_copy(update={"robot_start": start}), source=f"{mission.world} (start from the mission)"
    )


def _close(harness: Any) -> None:
    close = getattr(harness, "close", None)
    if callable(close):
        close()
