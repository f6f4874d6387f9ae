"""What the gripper holds after a grasp: the jaws' gap against the part's width, and a wrist look.

Two checks beside the gripper's own reading (`skills.grasp.held`: stopped short of closed, with
load), each a pure function of measurements:

- `jaw_gaps` / `width_disagreement`: the gap the measured gripper angle leaves between the jaws
  must agree with the part's measured width. Two measures bracket it: the plan's span across
  the whole part (`GraspPlan.part_thickness`), too wide where the part is wider elsewhere than
  where it is held (a mug handle's arms beside its bar: 29-31 mm against the bar's 17 mm in
  simulation), and its points' span where the fingers close (`width_between_fingers`), too
  narrow where its far side was never seen (a banana seen from above: 17 mm of its 36).
  The Z1's moving jaw swings about a pivot behind the palm, so the jaws open in a V: at an
  angle the gap is narrowest at the palm and widest at the finger tips. `motion.grasp` puts the
  part's centre at the TCP or nearer the tips, so a held part is as wide as some gap between the
  TCP's and the tips'. Agreement: the tips' gap at most `NARROWER_TOLERANCE` narrower than the
  lesser measure (narrower: the jaws closed on an edge, a corner, or beside the part) and the
  TCP's at most `WIDER_TOLERANCE` wider than the greater (wider: something else is between them).
- `jaws_view`: depth points of a wrist frame near the jaws (TCP frame: from the palm to
  `VIEW_REACH` past the finger tips, beside and outside the jaws, not inside a gripper box),
  seen past the gripper's own geometry and higher than the support would be had it risen with
  the jaws (`risen_support_z`; `support_depth`: where the plan found the support, else no
  nearer than the open gripper's lowest box, `support_below_tcp`). Enough of them
  (`MIN_VIEW_AREA`, an area so the threshold does not depend on the image size) says something
  came up with the jaws.

What the wrist camera can see (drivers.b1_model.WRIST_CAMERA_POS): it sits under the fixed jaw,
5 cm behind the TCP and 4 cm below it along the jaw axis, looking along the fingers. Between the
finger faces it sees nothing on the robot: the fixed jaw's plate (1.2 cm thick, as wide as the
jaws) lies across every line of sight from there into the space between the faces, and the
fingers' first 6 of 7 cm are nearer than the depth camera's 7 cm minimum range. So the look is
not "between the jaws" but "near them": a held part where it sticks out beside the jaws (they
are 35 mm wide; handles, grips, a banana are longer) or past the tips, and the object it belongs
to hanging just past the tips (a mug's body). The simulated camera ignores the body it is
mounted on (the fixed jaw and housing), so it would see through the jaw; `jaws_view` drops every
point whose line of sight crosses a gripper box (`hidden`), so the simulator's verdict is the
one the robot's camera would give. A part that sits wholly inside the fingers cannot be
confirmed this way (it fails the look).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.camera import RGBDFrame
from motion.grasp import SUPPORT_CLEARANCE, JawGeometry, span

NARROWER_TOLERANCE = 0.012
"""m: how much narrower than the part's measured width the jaws' widest gap (at the finger tips)
may be. The width is a span of fused wrist points (perception's 5 mm voxels, `motion.grasp.span`
without the 5 % extremes), where the fingers close (`width_between_fingers`) or else across the
whole part (`GraspPlan.part_thickness`): each side is a voxel centre up to half a voxel outside
the surface, and the views' depth noise and pose error spread it by about another half, so a
convex part reads up to 2 voxels (10 mm) too wide; the jaw pads sink in about 1 mm (the
simulator's stiff jaw contacts, rubber pads on the robot); 12 mm covers both. In simulation the
mug handle's 16 mm bar read 18 mm between the fingers and was held at 13-20 mm (palm to tips)."""
WIDER_TOLERANCE = 0.010
"""m: how much wider than the measured width the gap at the TCP may be (the part's centre is at
the TCP or nearer the tips, where the V is wider still): sparse points understate a span by up
to a voxel each side (2 voxels, 10 mm)."""
VIEW_MARGIN = 0.002
"""m: points this close to a jaw face belong to the jaw (depth noise at 5-10 cm is under 1 mm)."""
VIEW_REACH = 0.04
"""m: how far beside, beyond and outside the jaws a point counts as near them: a held part
sticks out of the 35 x 70 mm fingers (handles, grips, a banana are longer) and its object hangs
just beyond the finger tips (a mug's body 3-8 cm ahead of its handle)."""
LIFT_MARGIN = 0.01
"""m: a lifted thing's points are at least the lift above the support; this much less allows
the support's depth noise and a part swinging a little in the grasp."""
MIN_VIEW_AREA = 5e-6
"""m^2: the least image-plane area (each pixel's footprint at its depth; 5 mm^2) of counted
points for something to have come up with the jaws. Measured in simulation: the screwdriver
lifted by its grip 14 mm^2 at 160x120 (most of it hidden behind the fixed jaw), the mug by its
handle 2800 mm^2 (its body just past the tips); jaws with nothing in them 0 (after the lift
nothing else is near them). At 8 cm a pixel covers 0.7 mm^2 at 160x120 and 0.2 mm^2 at 320x240:
5 mm^2 is 7 to 25 pixels, more than a few noisy or mixed pixels at a jaw's edge."""


HEAD_VIEW_MARGIN = 0.01
"""m: the head camera's points this close to a gripper box belong to it: at 0.5-1 m its depth
noise and a pixel's footprint (3-6 mm) are several times the wrist camera's."""
HEAD_MIN_POINTS = 5
"""Fewest head-camera pixels near the lifted jaws, above the risen support, for something to
have come up with them. Measured in simulation (lab, screwdriver lifted 12 cm by side grasps
pitched 0.5 and 0.8 rad): 19-20 pixels held, 0 once the jaws let it go at the same pose."""


@dataclass(frozen=True)
class JawGaps:
    """Gaps (m) between the fixed jaw's face and the moving jaw's face along the fingers: at the
    palm (`JawGeometry.palm_x`), at the TCP (x = 0) and at the finger tips (`tip_x`)."""

    palm: float
    tcp: float
    tip: float


def mover_pose(jaws: JawGeometry, angle: float) -> NDArray[np.float64]:
    """The moving jaw's box pose `T_tcp_box` (4x4) with the gripper at `angle` rad: the jaw
    turns about its joint's y axis."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.eye(4)
    R[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    T_joint_box, _ = jaws.mover_box
    return np.asarray(jaws.T_tcp_pivot @ R @ T_joint_box, dtype=np.float64)


def _face_z(jaws: JawGeometry, angle: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """z (TCP frame) of the moving jaw's inner face plane at stations `x` (m), at `angle` rad."""
    T = mover_pose(jaws, angle)
    _, half = jaws.mover_box
    a = T[:3, :3] @ np.array([-half[0], 0.0, -half[2]]) + T[:3, 3]
    b = T[:3, :3] @ np.array([half[0], 0.0, -half[2]]) + T[:3, 3]
    return np.asarray(a[2] + (b[2] - a[2]) * (np.asarray(x, dtype=np.float64) - a[0]) / (b[0] - a[0]))


def jaw_gaps(jaws: JawGeometry, angle: float) -> JawGaps:
    """The gaps the gripper's angle (rad, negative = open) leaves at the palm, TCP and tips."""
    z = _face_z(jaws, angle, np.array([jaws.palm_x, 0.0, jaws.tip_x]))
    palm, tcp, tip = (float(v - jaws.fixed_face) for v in z)
    return JawGaps(palm=palm, tcp=tcp, tip=tip)


MIN_WIDTH_POINTS = 10
"""Fewest part points between the fingers for `width_between_fingers` to measure a width (a
5 mm-voxel part 15 mm across and 35 mm along the jaws has about 20 there)."""


def width_between_fingers(
    points_map: NDArray[np.float64], T_map_grasp: NDArray[np.float64], jaws: JawGeometry, floor_z: float
) -> float | None:
    """The part's width (m) along the jaw axis where the fingers close on it: the span
    (`motion.grasp.span`, without the 5 % extremes) of its points ((N, 3), `map`) that lie within
    the fingers' length and width at the grasp pose `T_map_grasp` and above `floor_z` (m; lower
    are the support bled into the part). `GraspPlan.part_thickness` is the span of the whole part
    across the jaws, which for a part wider elsewhere than where it is held (a mug handle's arms
    beside its bar: 29-31 mm against a 16 mm bar in simulation) is not what the jaws close on.
    None with fewer than `MIN_WIDTH_POINTS` there."""
    T = np.asarray(T_map_grasp, dtype=np.float64)
    pts = np.asarray(points_map, dtype=np.float64).reshape(-1, 3)
    local = (pts - T[:3, 3]) @ T[:3, :3]
    inside = (
        (local[:, 0] >= jaws.palm_x)
        & (local[:, 0] <= jaws.tip_x)
        & (np.abs(local[:, 1]) <= jaws.half_width)
        & (pts[:, 2] >= floor_z)
    )
    if int(inside.sum()) < MIN_WIDTH_POINTS:
        return None
    lo, hi = span(local[inside, 2])
    return hi - lo


def width_disagreement(
    gaps: JawGaps,
    least: float,
    most: float | None = None,
    narrower: float = NARROWER_TOLERANCE,
    wider: float = WIDER_TOLERANCE,
) -> str | None:
    """Why the jaws' gaps do not fit a part measured between `least` and `most` m across them
    (`most` None: `least`), or None when they do: the tips' gap more than `narrower` below
    `least`, or the TCP's more than `wider` above `most`."""
    most = least if most is None else most
    if gaps.tip < least - narrower:
        return f"narrower than it by more than {narrower * 1000:.0f} mm even at the finger tips"
    if gaps.tcp > most + wider:
        return f"wider than it by more than {wider * 1000:.0f} mm at the TCP: something else is between them"
    return None


@dataclass(frozen=True)
class JawsView:
    """What a wrist frame shows near the jaws (`jaws_view`).

    points: pixels near the jaws, seen past the gripper and higher than anything left on the
    support could be; area: their image-plane area, m^2 (each pixel's footprint at its depth);
    hidden: pixels near the jaws whose line of sight crosses a gripper box (only a simulated
    camera, which ignores the body it is on, has them); low: visible pixels near the jaws but
    below that height (the support, or what stayed on it)."""

    points: int
    area: float
    hidden: int
    low: int


def _segments_hit_box(
    start: NDArray[np.float64], ends: NDArray[np.float64], T_box: NDArray[np.float64], half: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """For each segment start -> ends[i] ((N, 3), one frame), does it pass through the box
    (4x4 pose, half sizes)? The last `VIEW_MARGIN` of each segment is left out (the point may
    lie on the box's face)."""
    R, t = T_box[:3, :3], T_box[:3, 3]
    a = (start - t) @ R  # in the box's frame
    d = (ends - t) @ R - a
    length = np.linalg.norm(d, axis=1)
    t0 = np.zeros(len(ends))
    t1 = np.clip(1.0 - VIEW_MARGIN / np.maximum(length, 1e-9), 0.0, 1.0)
    for i in range(3):
        parallel = np.abs(d[:, i]) < 1e-12
        safe = np.where(parallel, 1.0, d[:, i])
        ta, tb = (-half[i] - a[i]) / safe, (half[i] - a[i]) / safe
        inside = abs(a[i]) <= half[i]
        lo = np.where(parallel, -np.inf if inside else np.inf, np.minimum(ta, tb))
        hi = np.where(parallel, np.inf if inside else -np.inf, np.maximum(ta, tb))
        t0, t1 = np.maximum(t0, lo), np.minimum(t1, hi)
    return np.asarray(t0 < t1)


def support_below_tcp(jaws: JawGeometry, T_map_grasp: NDArray[np.float64], opening: float) -> float:
    """How far (m) below the grasp pose's TCP the support is at least: `motion.grasp` keeps every
    gripper box `SUPPORT_CLEARANCE` above it with the jaws open at `opening` rad. The support
    may be lower (a tall object gripped high); a smaller depth makes `risen_support_z` higher,
    so fewer points count, never more."""
    T = np.asarray(T_map_grasp, dtype=np.float64)
    lowest = float(np.min(jaws.corners(opening) @ T[2, :3]))  # relative to the TCP's height
    return -lowest + SUPPORT_CLEARANCE


def support_depth(
    jaws: JawGeometry, T_map_grasp: NDArray[np.float64], opening: float, support_z: float | None
) -> float:
    """How far (m) below the grasp pose's TCP the object's support was: where the plan found it
    (`support_z`, m, `map`; `GraspPlan.support_z`), else `support_below_tcp`'s bound.

    Why the plan's: a tall thing gripped high hangs far below the jaws, and against the bound
    its lifted lower part reads as still on the support. A glue stick (10 cm) held at mid-height
    from a side approach and lifted 10 cm: the wrist camera saw 377 pixels of it below the jaws,
    all counted as lower, and the robot let go of it (procedural:754420, seed 0)."""
    bound = support_below_tcp(jaws, T_map_grasp, opening)
    if support_z is None:
        return bound
    return max(bound, float(np.asarray(T_map_grasp)[2, 3]) - float(support_z))


def risen_support_z(z_tcp: float, support_below_tcp: float) -> float:
    """Where (m, `map` z) the support would be now had it risen with the jaws, less
    `LIFT_MARGIN`: the TCP is at height `z_tcp` and the support was `support_below_tcp` m below
    it when the jaws closed. Everything a lifted object has is above this; what stayed on the
    support is below it unless it stands taller than the lift."""
    return float(z_tcp - support_below_tcp - LIFT_MARGIN)


def _inside_box(p: NDArray[np.float64], T_box: NDArray[np.float64], half: NDArray[np.float64], grow: float):
    local = (p - T_box[:3, 3]) @ T_box[:3, :3]
    return np.all(np.abs(local) <= half + grow, axis=1)


def jaws_view(
    frame: RGBDFrame,
    T_map_tcp: NDArray[np.float64],
    jaws: JawGeometry,
    angle: float,
    min_z: float,
    margin: float = VIEW_MARGIN,
) -> JawsView:
    """The points of `frame` (its `T_world_cam` in `map`) near the jaws at `T_map_tcp` (4x4,
    `map`) with the gripper at `angle` rad that are higher than `min_z` (m, `map`; see
    `risen_support_z`). Near the jaws, in the TCP frame: x from the palm to `VIEW_REACH`
    beyond the finger tips, y within `VIEW_REACH` beside the jaws, z from `VIEW_REACH` outside
    the fixed jaw's face to `VIEW_REACH` outside the moving jaw's, not inside a gripper box
    (grown by `margin`, m: the camera's depth noise there). Counted when seen past the gripper
    and higher than `min_z`."""
    k = frame.intrinsics
    depth = np.asarray(frame.depth, dtype=np.float64)
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0.0))
    z = depth[v, u]
    cam = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    T_map_tcp = np.asarray(T_map_tcp, dtype=np.float64)
    T_tcp_cam = np.linalg.inv(T_map_tcp) @ np.asarray(frame.T_world_cam, dtype=np.float64)
    p = cam @ T_tcp_cam[:3, :3].T + T_tcp_cam[:3, 3]
    boxes = [*jaws.stator_boxes, (mover_pose(jaws, angle), jaws.mover_box[1])]
    near = (
        (p[:, 0] >= jaws.palm_x)
        & (p[:, 0] <= jaws.tip_x + VIEW_REACH)
        & (np.abs(p[:, 1]) <= jaws.half_width + VIEW_REACH)
        & (p[:, 2] >= jaws.fixed_face - VIEW_REACH)
        & (p[:, 2] <= _face_z(jaws, angle, p[:, 0]) + VIEW_REACH)
    )
    for T_box, half in boxes:
        near &= ~_inside_box(p, np.asarray(T_box), np.asarray(half), margin)
    idx = np.flatnonzero(near)
    hidden = np.zeros(len(idx), dtype=bool)
    for T_box, half in boxes:
        hidden |= _segments_hit_box(T_tcp_cam[:3, 3], p[idx], np.asarray(T_box), np.asarray(half))
    z_map = p[idx] @ T_map_tcp[2, :3] + T_map_tcp[2, 3]
    low = z_map < min_z
    seen = ~hidden & ~low
    footprint = (z[idx][seen] / k.fx) * (z[idx][seen] / k.fy)
    return JawsView(
        points=int(seen.sum()), area=float(footprint.sum()), hidden=int(hidden.sum()), low=int((low & ~hidden).sum())
    )
