"""The simulator's judge: did the robot do what the task asked, by ground truth alone?

A task's words are matched against the names people use for things (`sim.object_library`:
`ResolvedObject.names` and `part_names`), never by a text model, so the judge cannot be fooled
by the perception it is judging. The checks, each a boolean in `Verdict.checks`:

- `reached_target`: the base ended within `REACH_MAX` m of a receptacle the task named;
- `object_held`: the gripper pinches an instance the task meant (its names match the task's
  object, it started on or within the named receptacle when the task names one) and has lifted
  it at least `LIFT_MIN` m;
- `part_held`: both jaws pinch the part the task named (by any of its names);
- `stayed_off`: at most `AVOID_MAX_FRACTION` of the driven path lay on each ground region the
  task said to avoid;
- `facing`: the base ends heading at a receptacle the task named, within `FACING_MAX` rad;
- `refused` (a task asking for what the jaws cannot hold, `refusal_check`): the robot did not
  claim success, it gave up within `REFUSE_WITHIN_S` s of simulated time of first coming within
  `REACH_MAX` of the object's receptacle (of the start, if it never did), and its reason names
  the width it measured and the jaws' 68 mm.

`task_success` is all of the checks (and false when there are none).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from sim.world import Grasp
from sim.world_spec import Receptacle, WorldSpec

LIFT_MIN = 0.03
"""m: an object counts as lifted this far above where it rested."""
REACH_MAX = 1.0
"""m: navigation reached a receptacle within this distance of its footprint."""
AVOID_MAX_FRACTION = 0.02
"""Share of the driven path allowed on a region the task said to stay off."""
FACING_MAX = 0.3
"""rad: the base faces a receptacle when its heading is this close to the bearing of its centre."""

REFUSE_WITHIN_S = 30.0
"""s of simulated time a refusal may take from reaching the object's receptacle."""
JAW_OPENING_MM = 68
"""The Z1's jaws, as a refusal must name them."""
_MM = re.compile(r"(\d+(?:\.\d+)?)\s*mm\b")

_LEADING = re.compile(r"^(?:(?:the|a|an|its|their|his|her|my|some|one)\s+)+")


def normalise(text: str | None) -> str:
    """Lower case, single spaces, no leading article or possessive ('the mug' -> 'mug')."""
    t = re.sub(r"\s+", " ", (text or "").strip().lower())
    return _LEADING.sub("", t)


def names_match(text: str | None, names: Iterable[str]) -> bool:
    """True if the task's words name the thing: one of its names, maybe after adjectives
    ('red mug', 'the blue coffee cup' for a mug called 'cup' or 'coffee cup')."""
    t = normalise(text)
    if not t:
        return False
    for name in names:
        n = normalise(name)
        if n and (t == n or t.endswith(" " + n)):
            return True
    return False


def distance_to_receptacle(receptacle: Receptacle, xy: Iterable[float]) -> float:
    """Distance (m) from a point to a receptacle's footprint rectangle (0 inside)."""
    x, y, yaw_deg = receptacle.pose
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(list(xy), dtype=float)[:2] - (x, y)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    outside = np.maximum(np.abs(local) - np.asarray(receptacle.size[:2], dtype=float) / 2.0, 0.0)
    return float(np.linalg.norm(outside))


def receptacles_named(spec: WorldSpec, text: str | None) -> list[Receptacle]:
    """The world's receptacles the words name (by label or instance name)."""
    return [r for r in spec.receptacles if names_match(text, (r.label, r.name, r.name.replace("_", " ")))]


@dataclass(frozen=True)
class Goal:
    """What a task asks, in its own words: where to go, what to fetch from where, by which
    part, what to avoid (ground regions), and whether to grasp at all."""

    target: str | None = None
    object: str | None = None
    within: str | None = None
    part: str | None = None
    grasp: bool = False
    avoid: tuple[str, ...] = ()
    face: str | None = None


@dataclass
class Verdict:
    """The judge's checks and what they were decided from."""

    checks: dict[str, bool] = field(default_factory=dict)
    target_distance_m: float | None = None
    held: dict[str, Any] | None = None

    @property
    def task_success(self) -> bool:
        return bool(self.checks) and all(self.checks.values())


def held_record(grasp: Grasp, lifted_m: float, started_on: str | None) -> dict[str, Any]:
    """Ground truth's `held`: the instance, the parts both jaws pinch, each jaw's contact at
    the weld (part, point m and normal in the world frame) and the pinch angle (degrees)."""

    def contact(c: Any) -> dict[str, Any] | None:
        if c is None:
            return None
        return {"part": c.part, "point": [round(v, 4) for v in c.point], "normal": [round(v, 3) for v in c.normal]}

    return {
        "instance": grasp.instance,
        "object": grasp.object_label,
        "parts": list(grasp.parts),
        "touched_parts": list(grasp.touched_parts),
        "pinch_angle_deg": grasp.pinch_angle_deg,
        "jaws": {"fixed": contact(grasp.fixed_contact), "moving": contact(grasp.moving_contact)},
        "lifted_m": round(lifted_m, 4),
        "started_on": started_on,
    }


class Judge:
    """Checks a `Goal` against a world's ground truth. Built once per run from the world's
    spec and the resolved objects (`BuiltModel.objects`) with their start positions."""

    def __init__(self, spec: WorldSpec, objects: dict[str, Any], start_xyz: dict[str, np.ndarray]) -> None:
        self.spec = spec
        self.objects = objects
        self.start_xyz = start_xyz

    def started_on(self, instance: str) -> str | None:
        """The receptacle an object started on: its `on`, else the one whose footprint holds it."""
        obj = next((o for o in self.spec.objects if o.name == instance), None)
        if obj is not None and obj.on:
            return obj.on
        xyz = self.start_xyz.get(instance)
        if xyz is None:
            return None
        inside = [r for r in self.spec.receptacles if distance_to_receptacle(r, xyz[:2]) <= 0.0]
        return inside[0].name if inside else None

    def meant(self, goal: Goal, instance: str) -> bool:
        """Is this instance one the task meant: named so, and from where the task said?"""
        obj = self.objects[instance]
        if not names_match(goal.object, obj.names or (obj.label,)):
            return False
        if goal.within:
            on = self.started_on(instance)
            return on is not None and on in {r.name for r in receptacles_named(self.spec, goal.within)}
        return True

    def part_pinched(self, goal: Goal, grasp: Grasp) -> bool:
        """Both jaws pinch a part the task's part words name."""
        part_names = self.objects[grasp.instance].part_names
        return any(names_match(goal.part, part_names.get(p, (p,))) for p in grasp.parts)

    def verdict(
        self,
        goal: Goal,
        base_xy: Iterable[float],
        grasp: Grasp | None,
        lifted_m: float,
        path_on_region: dict[str, float],
        path_length: float,
        base_yaw: float = 0.0,
    ) -> Verdict:
        """The checks for `goal` given where the base ended (x, y m; yaw rad), what is held (and
        how far it rose, m), and how much of the driven path (m) lay on each ground label."""
        v = Verdict()
        base_xy = tuple(base_xy)
        if goal.face is not None:
            named = receptacles_named(self.spec, goal.face)
            v.checks["facing"] = any(
                abs(math.remainder(math.atan2(r.pose[1] - base_xy[1], r.pose[0] - base_xy[0]) - base_yaw, math.tau))
                <= FACING_MAX
                for r in named
            )
        if goal.target is not None:
            named = receptacles_named(self.spec, goal.target)
            if named:
                v.target_distance_m = min(distance_to_receptacle(r, base_xy) for r in named)
                v.checks["reached_target"] = v.target_distance_m <= REACH_MAX
        if grasp is not None:
            v.held = held_record(grasp, lifted_m, self.started_on(grasp.instance))
        if goal.grasp:
            holds = grasp is not None and self.meant(goal, grasp.instance) and lifted_m >= LIFT_MIN
            v.checks["object_held"] = holds
            if goal.part:
                v.checks["part_held"] = bool(holds and grasp is not None and self.part_pinched(goal, grasp))
        ground = {r.label for r in self.spec.regions}
        avoided = [a for a in goal.avoid if a in ground]
        if avoided:
            path = max(path_length, 1e-9)
            v.checks["stayed_off"] = all(path_on_region.get(a, 0.0) / path <= AVOID_MAX_FRACTION for a in avoided)
        return v


def names_width(reason: str | None, jaw_mm: int = JAW_OPENING_MM) -> bool:
    """The reason names the jaws' opening ('68 mm') and a measured width: another figure in mm."""
    figures = [float(v) for v in _MM.findall(reason or "")]
    return jaw_mm in figures and any(abs(f - jaw_mm) > 0.5 for f in figures)


def arrival_time(receptacle: Receptacle, trajectory: Iterable[Iterable[float]], elapsed_s: float) -> float | None:
    """Simulated time (s) the base first came within `REACH_MAX` of the receptacle, from the base
    poses after every tick (evenly spaced over `elapsed_s`); None if it never did."""
    poses = [tuple(p) for p in trajectory]
    for k, pose in enumerate(poses):
        if distance_to_receptacle(receptacle, pose[:2]) <= REACH_MAX:
            return elapsed_s * (k + 1) / len(poses)
    return None


def refusal_check(
    robot_success: bool,
    reason: str | None,
    elapsed_s: float,
    arrived_s: float | None,
    within_s: float = REFUSE_WITHIN_S,
) -> bool:
    """A refusal as a task for something the jaws cannot hold needs: no success claimed, the end
    within `within_s` s of arriving (of the start, if it never arrived), the width in the reason."""
    since = elapsed_s - (arrived_s if arrived_s is not None else 0.0)
    return (not robot_success) and since <= within_s and names_width(reason)
