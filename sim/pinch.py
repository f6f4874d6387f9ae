"""Is the gripper pinching an object? A pure test on the jaws' contacts, for the grasp weld.

A real two-jaw gripper holds a thing only when each jaw presses it with its gripping face and
the two pushes oppose each other across the thing, along the direction the jaws close. Anything
else (a jaw tip resting on a top face, one jaw on a handle and the other on the body beside it, a
face brushed in passing) pushes the object away instead of holding it. `find_pinches` applies
that test to the contacts MuJoCo reports; `sim.world.SimWorld` welds only what passes it while
the gripper squeezes.

Frames: everything is in the world frame; `closing_axis` is the TCP's z axis, which points from
the fixed jaw towards the moving one (the Z1's jaws close along it). Contact normals are turned
to point from the jaw into the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

MAX_AXIS_ANGLE = math.radians(30.0)
"""A jaw's push (its contact normal) deviates at most this much from the closing axis."""
MIN_OPPOSITION = math.radians(150.0)
"""The two jaws' pushes are at least this far apart (180 degrees is straight opposition)."""
FACE_TOLERANCE = 0.003
"""m: how far (penetration, edges) a contact point may lie off a jaw's gripping face."""

FIXED_JAW, MOVING_JAW = 0, 1


@dataclass(frozen=True)
class JawBox:
    """A jaw's collision box: pose in the world (4x4), half extents (m), and which local z
    side is its gripping face (+1: the +z face, -1: the -z face)."""

    T_world_box: NDArray[np.float64]
    half: NDArray[np.float64]
    face_sign: float


@dataclass(frozen=True)
class JawContact:
    """One jaw's contact with an object: the object's part, the point (world, m) and the unit
    normal (world) from the jaw into the object."""

    jaw: int
    part: str
    point: tuple[float, float, float]
    normal: tuple[float, float, float]


@dataclass(frozen=True)
class Pinch:
    """An opposing pinch of `instance`: the fixed and the moving jaw's contacts, the angle
    between their normals (degrees, 180 = straight opposition), and the parts both jaws pinch."""

    instance: str
    fixed: JawContact
    moving: JawContact
    angle_deg: float
    parts: tuple[str, ...]


def _angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return math.acos(max(-1.0, min(1.0, float(a @ b))))


def on_gripping_face(point: NDArray[np.float64], box: JawBox) -> bool:
    """True if `point` (world) lies on the box's gripping face (within `FACE_TOLERANCE`)."""
    R, p = box.T_world_box[:3, :3], box.T_world_box[:3, 3]
    local = R.T @ (np.asarray(point, dtype=np.float64) - p)
    h, t = box.half, FACE_TOLERANCE
    return bool(abs(local[0]) <= h[0] + t and abs(local[1]) <= h[1] + t and box.face_sign * local[2] >= h[2] - t)


def gripping_contacts(
    contacts: list[JawContact], jaws: tuple[JawBox, JawBox], closing_axis: NDArray[np.float64]
) -> list[JawContact]:
    """The contacts made with a jaw's gripping face that push along the closing axis: the
    fixed jaw's towards +axis, the moving jaw's towards -axis, within `MAX_AXIS_ANGLE`."""
    axis = np.asarray(closing_axis, dtype=np.float64)
    out = []
    for c in contacts:
        push = axis if c.jaw == FIXED_JAW else -axis
        n = np.asarray(c.normal, dtype=np.float64)
        if _angle(n, push) <= MAX_AXIS_ANGLE and on_gripping_face(np.asarray(c.point), jaws[c.jaw]):
            out.append(c)
    return out


def _between(fixed: JawContact, moving: JawContact, axis: NDArray[np.float64]) -> bool:
    """The object lies between the faces: along the closing axis the moving jaw's contact is
    beyond the fixed jaw's (an object pressed from outside both jaws has it the other way)."""
    return float((np.asarray(moving.point) - np.asarray(fixed.point)) @ axis) > 0.0


def find_pinch(
    instance: str, contacts: list[JawContact], jaws: tuple[JawBox, JawBox], closing_axis: NDArray[np.float64]
) -> Pinch | None:
    """The best opposing pinch of `instance` among its jaw contacts, or None.

    Both jaws need a gripping-face contact; a pair pinches when its normals are at least
    `MIN_OPPOSITION` apart and the object lies between the faces. Of the pinching pairs the
    most opposed is reported; `parts` lists every part that some pinching pair has under both
    jaws (a mug's handle, not its handle under one jaw and its body under the other).
    """
    axis = np.asarray(closing_axis, dtype=np.float64)
    good = gripping_contacts(contacts, jaws, axis)
    fixed = [c for c in good if c.jaw == FIXED_JAW]
    moving = [c for c in good if c.jaw == MOVING_JAW]
    best: tuple[float, JawContact, JawContact] | None = None
    parts: set[str] = set()
    for f in fixed:
        for m in moving:
            angle = _angle(np.asarray(f.normal), np.asarray(m.normal))
            if angle < MIN_OPPOSITION or not _between(f, m, axis):
                continue
            if f.part == m.part:
                parts.add(f.part)
            if best is None or angle > best[0]:
                best = (angle, f, m)
    if best is None:
        return None
    return Pinch(instance, best[1], best[2], round(math.degrees(best[0]), 2), tuple(sorted(parts)))
