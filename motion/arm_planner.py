"""Joint-space motion planning for the Z1 with OMPL.

Validity of a configuration = inside the joint limits (the state space's bounds) + no
self-collision + no scene collision (`motion.collision.ArmCollision`). Motions are checked
at `motion_resolution` rad along each straight joint-space segment; with the default 0.015 rad a
link point moves at most about 0.04 m between checks (lever arms sum to < 2.8 m), so every pose in
between lies within about 0.02 m of a checked one: the 0.02 m `scene_margin` covers it. The planner (RRTConnect by
default, any of `PLANNERS` by name) runs until it solves, until its budget of validity checks
is spent (see Determinism), or until a `threading.Event` is set: the event is polled by OMPL's
PlannerTerminationCondition, so a pre-empted skill that sets it stops the planner at once. Solutions are shortened by OMPL's
PathSimplifier (vertex reduction, rope shortcut, vertex reduction) and then re-checked segment by segment before they are returned.

A start that touches the scene (the arm left against a counter by a push, or resting within
`scene_margin` of a perceived surface) is not refused: with `escape_start` (default) the
configurations within `escape_radius` rad (L-inf) of it count as valid when they are inside the
limits, free of self-collision, and no nearer the scene than the start (`scene_clearance`), so
the plan's first stretch can only move out of contact, never deeper; beyond that radius the full
check applies. A start more than `escape_depth` m inside the scene (a model that is wrong, not a
touch), outside the limits or in self-collision is still "invalid_start".

Determinism: a plan depends on the request, the scene and `seed` alone, never on the machine's
load (the simulator promises the same log for the same seed). With `seed` set (default 1) each
plan re-seeds OMPL before building its planner. The search stops after a budget of validity
checks, `time_budget * check_rate` (what `time_budget` seconds give on a quiet core), not after
wall seconds, and the simplification's steps are bounded (they need no budget). A wall-clock cap of
`wall_cap_factor` times the budget is only a safety net: when it fires the plan says so in its detail and a warning is logged, since that
plan may then differ from run to run.

An `ArmPlanner` owns its own kinematics and collision data, so it may be used from a worker
thread; one `plan()` at a time per instance (a lock enforces it).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from drivers.transforms import Matrix4
from motion.collision import ArmCollision, CollisionScene
from motion.ik import IKOptions, IKResult, solve_position
from motion.z1_kinematics import Z1Kinematics

ou.setLogLevel(ou.LOG_WARN)
_log = logging.getLogger(__name__)

PLANNERS: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    "RRTConnect": og.RRTConnect,
    "RRT": og.RRT,
    "RRTstar": og.RRTstar,
    "InformedRRTstar": og.InformedRRTstar,
    "KPIECE1": og.KPIECE1,
    "BKPIECE1": og.BKPIECE1,
    "LBKPIECE1": og.LBKPIECE1,
    "BITstar": og.BITstar,
    "FMT": og.FMT,
    "AORRTC": og.AORRTC,
}
"""OMPL geometric planners selectable by name. PRM and PRM* are left out on purpose: they grow
their roadmap in a second C++ thread that calls the Python validity checker while `solve`
holds the GIL, which deadlocks with these bindings."""


def _reseed(seed: int) -> None:
    """Re-seed OMPL's seed generator. Every RNG created afterwards (a new planner's, its
    samplers', the simplifier's) draws its seed from it, so a plan built right after this is
    reproducible. OMPL logs an error when re-seeding after first use; that is expected here."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


class _Budget:
    """OMPL termination condition: the cancel event, a budget of validity checks (counted by
    `planner.checks`) and a wall-clock safety cap (s)."""

    def __init__(self, cancel: threading.Event, planner: "ArmPlanner", checks: int, wall_cap: float) -> None:
        self.cancel, self.planner = cancel, planner
        self.limit = planner.checks + checks
        self.deadline = time.perf_counter() + wall_cap
        self.wall_cap = wall_cap
        self.exhausted = False
        self.capped = False

    def __call__(self) -> bool:
        if self.cancel.is_set():
            return True
        if self.planner.checks >= self.limit:
            self.exhausted = True
            return True
        if time.perf_counter() > self.deadline:
            self.capped = True
            return True
        return False

    def wall_note(self) -> str:
        """'' unless the wall-clock cap stopped the search (then also logged as a warning)."""
        if not self.capped:
            return ""
        note = f"search stopped by the {self.wall_cap:.1f} s wall-clock safety cap (a load-dependent result)"
        _log.warning("ArmPlanner: %s", note)
        return note


class ArmPlanningError(ValueError):
    """Bad planning request (shape, non-finite values, unknown planner)."""


@dataclass(frozen=True)
class ArmPlan:
    """Outcome of a planning request.

    status: "solved", "cancelled", "timeout", "invalid_start", "invalid_goal", "no_ik" or
    "failed". path: (K, 6) joint waypoints (rad), start and goal included, only when solved.
    """

    status: str
    path: NDArray[np.float64] | None
    planning_time: float
    planner: str
    detail: str = ""

    @property
    def solved(self) -> bool:
        return self.status == "solved"


def _as_q(q: NDArray[np.floating], where: str) -> NDArray[np.float64]:
    a = np.asarray(q, dtype=np.float64)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise ArmPlanningError(f"{where}: need 6 finite joint angles (rad), got {q!r}")
    return a


@dataclass
class ArmPlanner:
    """OMPL joint-space planner for the Z1 against a `CollisionScene`.

    `check_rate`: validity checks granted per second of `time_budget` (a plan's search stops
    after `time_budget * check_rate` of them; about what a quiet core does in that time).
    `wall_cap_factor`: the search's wall-clock safety net, in multiples of `time_budget`."""

    kinematics: Z1Kinematics = field(default_factory=Z1Kinematics)
    planner: str = "RRTConnect"
    motion_resolution: float = 0.015
    scene_margin: float = 0.02
    seed: int | None = 1
    check_rate: float = 25_000.0
    wall_cap_factor: float = 10.0
    escape_start: bool = True
    escape_radius: float = 0.3
    escape_depth: float = 0.03

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ArmPlanningError(f"ArmPlanner.planner: unknown '{self.planner}', choose from {sorted(PLANNERS)}")
        self.kinematics = self.kinematics.copy()
        self.collision = ArmCollision(self.kinematics, scene_margin=self.scene_margin)
        self._lock = threading.Lock()
        self._escape: tuple[NDArray[np.float64], float] = (np.zeros(6), 0.0)
        # (start, least clearance m, radius rad): the escape from a start touching the scene
        self._clearance_floor: tuple[NDArray[np.float64], float, float] = (np.zeros(6), 0.0, 0.0)
        if not self.escape_radius >= 0:
            raise ArmPlanningError(f"ArmPlanner.escape_radius: need >= 0 rad, got {self.escape_radius}")
        self.space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for i in range(6):
            bounds.setLow(i, float(self.kinematics.lower[i]))
            bounds.setHigh(i, float(self.kinematics.upper[i]))
        self.space.setBounds(bounds)
        self.space.setup()
        self.checks = 0
        if not self.check_rate > 0 or not self.wall_cap_factor > 0:
            raise ArmPlanningError(
                f"ArmPlanner.check_rate, .wall_cap_factor: need > 0, got {self.check_rate}, {self.wall_cap_factor}"
            )

    def set_scene(self, scene: CollisionScene, T_map_arm: Matrix4 | None = None) -> None:
        """Plan against `scene` (in `map`) with the arm at `T_map_arm` (default: map = arm)."""
        with self._lock:
            self.collision.set_scene(scene, np.eye(4) if T_map_arm is None else T_map_arm)

    def is_valid(self, q: NDArray[np.floating]) -> bool:
        """Limits + self-collision + scene collision at `q` (rad)."""
        if not self.kinematics.within_limits(q):
            self.checks += 1
            return False
        return self._free(np.asarray(q, dtype=np.float64))

    def _free(self, q: NDArray[np.float64]) -> bool:
        """`is_valid` for a `q` known to be inside the limits (counts as one check)."""
        self.checks += 1
        start, radius = self._escape
        if radius > 0 and np.max(np.abs(q - start)) < radius:
            return not self.collision.self_collision(q)
        start, floor, radius = self._clearance_floor
        if radius > 0 and np.max(np.abs(q - start)) < radius:
            return not self.collision.self_collision(q) and self.collision.scene_clearance(q) >= floor
        full = np.empty(7)
        full[:6], full[6] = q, self.kinematics.gripper
        return not self.collision.in_collision_full(full)

    def _state_valid(self, s: ob.State) -> bool:
        """`is_valid` for an OMPL state (the planner's callback, once per state it checks)."""
        if not self.space.satisfiesBounds(s):
            self.checks += 1
            return False
        return self._free(np.array([s[0], s[1], s[2], s[3], s[4], s[5]]))

    def segment_valid(self, q0: NDArray[np.floating], q1: NDArray[np.floating]) -> bool:
        """Every configuration along the straight segment q0 -> q1, at `motion_resolution`.
        (The limits are a box: a segment between two configurations inside is inside.)"""
        a, b = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
        if not (self.kinematics.within_limits(a) and self.kinematics.within_limits(b)):
            self.checks += 1
            return False
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / self.motion_resolution)))
        return all(self._free(a + (b - a) * (k / n)) for k in range(n + 1))

    def _state(self, q: NDArray[np.float64]) -> ob.State:
        s = self.space.allocState()
        for i in range(6):
            s[i] = float(q[i])
        return s

    def plan(
        self,
        q_start: NDArray[np.floating],
        q_goal: NDArray[np.floating],
        time_budget: float = 1.0,
        cancel: threading.Event | None = None,
        escape_radius: float = 0.0,
    ) -> ArmPlan:
        """A collision-free joint path from `q_start` to `q_goal` within `time_budget` s,
        stopping early (status "cancelled") as soon as `cancel` is set.

        `escape_radius` (rad, L-inf): configurations that close to the start skip the scene
        check (limits and self-collision still apply), so an arm that starts touching the scene
        (just after a grasp, holding the object) can plan its way out. 0 = strict."""
        q0, q1 = _as_q(q_start, "ArmPlanner.plan.q_start"), _as_q(q_goal, "ArmPlanner.plan.q_goal")
        if not time_budget > 0:
            raise ArmPlanningError(f"ArmPlanner.plan.time_budget: need > 0 s, got {time_budget}")
        if not escape_radius >= 0:
            raise ArmPlanningError(f"ArmPlanner.plan.escape_radius: need >= 0 rad, got {escape_radius}")
        cancel = cancel if cancel is not None else threading.Event()
        with self._lock:
            self._escape = (q0, float(escape_radius))
            try:
                return self._plan(q0, q1, float(time_budget), cancel)
            finally:
                self._escape = (q0, 0.0)
                self._clearance_floor = (q0, 0.0, 0.0)

    def _plan(
        self, q0: NDArray[np.float64], q1: NDArray[np.float64], budget: float, cancel: threading.Event
    ) -> ArmPlan:
        t0 = time.perf_counter()

        def done(status: str, path: NDArray[np.float64] | None = None, detail: str = "") -> ArmPlan:
            return ArmPlan(status, path, time.perf_counter() - t0, self.planner, detail)

        if cancel.is_set():
            return done("cancelled")
        escaping = ""
        if not self.is_valid(q0):
            if not self._may_escape(q0):
                return done("invalid_start", detail=self._why(q0))
            clearance = self.collision.scene_clearance(q0)
            if clearance < -self.escape_depth:
                return done("invalid_start", detail=f"{clearance:.3f} m deep {self._why(q0)}")
            self._clearance_floor = (q0, clearance - 1e-6, float(self.escape_radius))
            escaping = f"escaped a start {clearance:.3f} m from the scene: {self._why(q0)}"
        if not self.is_valid(q1):
            return done("invalid_goal", detail=self._why(q1))
        if self.segment_valid(q0, q1):
            return done("solved", np.stack([q0, q1]), escaping or "straight segment is free")

        if self.seed is not None:
            _reseed(self.seed)
        setup = og.SimpleSetup(self.space)
        setup.setStateValidityChecker(self._state_valid)
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(self.motion_resolution / self.space.getMaximumExtent())
        setup.setStartAndGoalStates(self._state(q0), self._state(q1))
        setup.setPlanner(PLANNERS[self.planner](si))
        setup.setup()
        search = _Budget(cancel, self, int(np.ceil(budget * self.check_rate)), self.wall_cap_factor * budget)
        status = setup.solve(ob.PlannerTerminationCondition(search))
        if cancel.is_set():
            return done("cancelled")
        capped = search.wall_note()
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not setup.haveExactSolutionPath():
            timed_out = search.exhausted or bool(capped)
            return done("timeout" if timed_out else "failed", detail=capped or status.asString())
        path = setup.getSolutionPath()
        raw = self._waypoints(path, q0, q1)
        simplifier = og.PathSimplifier(si)
        # Drop waypoints, pull the path taut, drop the waypoints that made redundant: measured
        # on `geff bench planning`, a fifth of the checks of OMPL's full `simplify` (which adds
        # B-spline smoothing and repeats every step) for shorter paths (L-inf length 2.18
        # against 2.44 rad) with as few waypoints. Each step is bounded, so no budget is needed.
        for step in (simplifier.reduceVertices, simplifier.ropeShortcutPath, simplifier.reduceVertices):
            if cancel.is_set():
                return done("cancelled")
            step(path)
        notes = "; ".join(n for n in (escaping, capped) if n)
        # OMPL checks its own interpolation points; ours may fall between them. A simplified
        # path that fails ours gives way to the planner's raw path, if that passes.
        for waypoints in (self._waypoints(path, q0, q1), raw):
            if all(self.segment_valid(a, b) for a, b in zip(waypoints[:-1], waypoints[1:])):
                return done("solved", waypoints, notes)
        return done("failed", detail="the path failed the re-check")

    @staticmethod
    def _waypoints(path: og.PathGeometric, q0: NDArray[np.float64], q1: NDArray[np.float64]) -> NDArray[np.float64]:
        waypoints = np.array([[s[i] for i in range(6)] for s in path.getStates()])
        waypoints[0], waypoints[-1] = q0, q1
        return waypoints

    def _may_escape(self, q: NDArray[np.float64]) -> bool:
        """A start that fails only the scene check (inside the limits, no self-collision)."""
        return (
            self.escape_start
            and self.escape_radius > 0
            and self.kinematics.within_limits(q)
            and not self.collision.self_collision(q)
        )

    def _why(self, q: NDArray[np.float64]) -> str:
        if not self.kinematics.within_limits(q):
            return f"outside joint limits: {np.round(q, 3).tolist()}"
        return f"in collision: {self.collision.colliding_pairs(q)}"

    def plan_to_position(
        self,
        q_start: NDArray[np.floating],
        p_arm: NDArray[np.floating],
        approach: NDArray[np.floating] | None = None,
        time_budget: float = 1.0,
        cancel: threading.Event | None = None,
        ik_options: IKOptions = IKOptions(),
    ) -> tuple[ArmPlan, IKResult]:
        """IK for a valid goal at TCP position `p_arm` (arm frame, approaching along
        `approach`), then `plan` to it. The IK result tells what was aimed for."""
        q0 = _as_q(q_start, "ArmPlanner.plan_to_position.q_start")
        with self._lock:
            ik = solve_position(self.kinematics, p_arm, approach, q0, ik_options, is_valid=self.is_valid)
        if not ik.success or ik.q is None:
            return ArmPlan("no_ik", None, 0.0, self.planner, ik.reason), ik
        return self.plan(q0, ik.q, time_budget, cancel), ik
