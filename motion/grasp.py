"""Grasp geometry for GeFF's open-push-close grasp: open the gripper, push it onto the part
along an approach direction, close, lift.

From the part's points (e.g. a mug's handle from a part query) and the object's points (the
whole mug), all (N, 3) in `map`:
- approach: from outside the object towards the part, i.e. along (part centroid - object
  centroid) reversed, flattened to horizontal (handles and drawer knobs are pushed onto
  sideways) and tilted down by `approach_pitch` (the housing behind the jaws then clears the
  counter the object stands on); a part at the object's centre (no outward direction) is
  approached from the robot's side (`from_xy`), or from above when that is unknown;
- jaw axis: the Z1's moving jaw swings about the TCP y axis, so the jaws close along TCP z. The
  roll about the approach is searched (`ROLL_STEPS` angles): z goes across the part's narrowest
  cross-section (`span`: without the 5 % extremes at each end, robust to scattered points) among the rolls at which
  the gripper fits: the span plus `jaw_margin` within the jaws' opening, and no part of the
  gripper below the surface the object stands on (the object's lowest points) - a jaw cannot
  slide under an object lying on a table, so a flat thing is gripped across its width;
- grasp: the part between the jaw faces (the fixed jaw's face `jaw_margin`/2 short of the part's
  side), as deep as its centroid unless the palm would hit its near side, raised (within the
  jaws) where the finger tips would dip below the support;
- pre-grasp: the TCP `clearance` m (plus the finger tips' lead) short of the part's near side;
  `push_distance` = the straight push between the two;
- opening: the gripper angle whose gap at the TCP is the span plus up to twice `jaw_margin`;
- lift: straight up by `lift_height`.
The jaws' shape (faces, palm, tips, the moving jaw's pivot and length) is read from the URDF's
collision boxes (`z1_jaws`), so the opening is the model's, not a guessed constant.
`linear_joint_path` turns a straight TCP move (the push, the lift) into joint waypoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from drivers import z1_model
from drivers.transforms import Matrix4
from motion.ik import IKOptions, solve_pose
from motion.z1_kinematics import Z1Kinematics

GRIPPER_CLOSED = z1_model.GRIPPER_UPPER
ROLL_STEPS = 72
"""Roll angles about the approach tried for the jaw axis (5 degree steps over a full turn:
the jaws are not symmetric, the fixed one is on the -z side)."""
SUPPORT_CLEARANCE = 0.005
"""Least height (m) of any gripper box above the object's support at the grasp pose."""
PALM_CLEARANCE = 0.005
"""Least gap (m) between the palm (the housing's front face) and the part's near side."""
WRIST_ROLL_DOWN = 0.2
"""Jaw axes pointing down more steeply than this (z component below -WRIST_ROLL_DOWN) are
taken only when no other roll fits."""
MAX_SHORTFALL = 0.01
"""Furthest (m) the TCP stops short of the part's centroid to spare the palm."""
PINCH_TILT = math.radians(25.0)
"""Steepest (rad) the moving jaw's face may meet the part and still hold it. The Z1's moving
jaw swings about a pivot behind the TCP and its face is square to the closing axis only when
closed: at an opening of a rad it meets the part a rad off square, and beyond the pads'
friction cone the squeeze pushes the part out of the jaws instead of holding it (a 50 mm
block, met at 35-45 degrees, is squeezed out in simulation and would be on the robot). The
simulator's pinch test allows 30 degrees (sim/pinch.py, friction 1 would allow 45); 25 keeps 5
degrees for the part's measured width. With this the jaws hold parts up to about 45 mm thick
near the finger tips (`max_pinch_gap`) and about 36 mm at the TCP, though they open 68 mm."""
DEPTH_STEP = 0.004
"""m: steps by which the grasp is made shallower (the part nearer the finger tips, where the
swinging jaw meets it less steeply) when it meets the part too steeply at full depth."""


class GraspError(ValueError):
    """The part cannot be grasped this way (too few points, too thick); says why."""


@dataclass(frozen=True, eq=False)  # compared and hashed by identity: it holds arrays
class JawGeometry:
    """The Z1 gripper in the `gripper_tcp` frame (x approach, z towards the moving jaw), m.

    fixed_face: z of the fixed jaw's inner face; tip_x / palm_x: x of the finger tips and of
    the housing's front face; half_width: the jaws' half extent along y; stator_boxes: the
    housing and fixed jaw as (T_tcp_box, half sizes); mover_box: the moving jaw in its joint's
    frame (T_joint_box, half sizes); T_tcp_pivot: the moving jaw's joint (rotation about y)."""

    fixed_face: float
    tip_x: float
    palm_x: float
    half_width: float
    stator_boxes: tuple[tuple[Matrix4, NDArray[np.float64]], ...]
    mover_box: tuple[Matrix4, NDArray[np.float64]]
    T_tcp_pivot: Matrix4

    def _T_tcp_mover(self, angle: float) -> Matrix4:
        c, s = np.cos(angle), np.sin(angle)
        R = np.eye(4)
        R[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
        return self.T_tcp_pivot @ R

    def corners(self, angle: float) -> NDArray[np.float64]:
        """(K, 3) corners of every gripper box with the gripper at `angle` rad (TCP frame)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
        T_mover, half_m = self.mover_box
        boxes = [*self.stator_boxes, (self._T_tcp_mover(angle) @ T_mover, half_m)]
        return np.vstack([(signs * half) @ T[:3, :3].T + T[:3, 3] for T, half in boxes])

    def gap_at_tcp(self, angle: float) -> float | None:
        """Distance (m) along z from the fixed jaw's face to the moving jaw's face at the TCP
        station (x = 0), or None where the moving jaw no longer reaches over the TCP."""
        T_mover, half = self.mover_box
        T = self._T_tcp_mover(angle) @ T_mover
        a = T[:3, :3] @ np.array([-half[0], 0.0, -half[2]]) + T[:3, 3]  # inner face, back end
        b = T[:3, :3] @ np.array([half[0], 0.0, -half[2]]) + T[:3, 3]  # inner face, tip
        if not min(a[0], b[0]) <= 0.0 <= max(a[0], b[0]) or abs(b[0] - a[0]) < 1e-12:
            return None
        z = a[2] + (b[2] - a[2]) * (0.0 - a[0]) / (b[0] - a[0])
        return float(z - self.fixed_face)

    @property
    def opening_table(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(gaps, angles): the gap at the TCP rising with the opening, while the jaw covers it."""
        return _opening_table(self)

    @property
    def max_gap(self) -> float:
        """The widest gap (m) at the TCP with the moving jaw still over it."""
        return float(self.opening_table[0][-1])

    def angle_for_gap(self, gap: float) -> float:
        """Gripper angle (rad, negative = open) leaving `gap` m between the jaws at the TCP."""
        gaps, angles = self.opening_table
        return float(np.interp(gap, gaps, angles))

    @property
    def max_pinch_gap(self) -> float:
        """The widest part (m) the jaws pinch within `PINCH_TILT` of square: the gap at the
        moving jaw's finger tip at that opening (the face tilts by the opening angle, and the
        jaws open in a V, so a part is met squarest at the tips)."""
        T_mover, half = self.mover_box
        T = self._T_tcp_mover(-PINCH_TILT) @ T_mover
        tip = T[:3, :3] @ np.array([half[0], 0.0, -half[2]]) + T[:3, 3]
        return float(tip[2] - self.fixed_face)

    def contact_angle(self, points_tcp: NDArray[np.float64]) -> float | None:
        """The gripper angle (rad, <= 0) at which the closing moving jaw first meets any of
        `points_tcp` ((N, 3), TCP frame); None if its face sweeps past all of them. The jaw's
        face then meets the part |angle| rad off square."""
        angle = float(self.contact_angles(points_tcp, np.zeros(1))[0])
        return None if np.isnan(angle) else angle

    def contact_angles(self, points_tcp: NDArray[np.float64], shifts: NDArray[np.float64]) -> NDArray[np.float64]:
        """`contact_angle` (rad; NaN for none) with the points moved `shifts` m ((D,)) along
        the approach (+x: the TCP backed off by that much), for each shift."""
        angles, R, t = _mover_sweep(self)
        _, half = self.mover_box
        # each point in the moving jaw's box frame, at every opening of the sweep (open -> closed)
        local = np.einsum("kji,knj->kni", R, points_tcp[None, :, :] - t[:, None, :])
        step = R[:, 0, :]  # (K, 3): the approach axis in the box frame, at each opening
        out = np.full(len(shifts), np.nan)
        for i, shift in enumerate(shifts):
            moved = local + shift * step[:, None, :]
            reached = (
                (np.abs(moved[..., 0]) <= half[0]) & (np.abs(moved[..., 1]) <= half[1]) & (moved[..., 2] >= -half[2])
            )
            hit = np.flatnonzero(reached.any(axis=1))
            if len(hit):
                out[i] = angles[hit[0]]
        return out


@lru_cache(maxsize=4)
def _opening_table(jaws: JawGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    gaps, angles = [], []
    for angle in np.linspace(z1_model.GRIPPER_UPPER, z1_model.GRIPPER_LOWER, 1571):
        g = jaws.gap_at_tcp(float(angle))
        if g is None or (gaps and g <= gaps[-1]):
            break
        gaps.append(g)
        angles.append(float(angle))
    return np.array(gaps), np.array(angles)


@lru_cache(maxsize=4)
def _mover_sweep(jaws: JawGeometry) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(angles (K,), rotations (K, 3, 3), origins (K, 3)) of the moving jaw's box in the TCP
    frame, from fully open to closed in 0.5 degree steps."""
    T_mover, _ = jaws.mover_box
    angles = np.linspace(z1_model.GRIPPER_LOWER, z1_model.GRIPPER_UPPER, 181)
    Ts = np.stack([jaws._T_tcp_mover(float(a)) @ T_mover for a in angles])
    return angles, Ts[:, :3, :3].copy(), Ts[:, :3, 3].copy()


def _box_half(geometry) -> NDArray[np.float64]:  # type: ignore[no-untyped-def]
    return np.asarray(geometry.halfSide, dtype=np.float64).copy()


@lru_cache(maxsize=1)
def z1_jaws() -> JawGeometry:
    """The Z1 gripper's geometry from the URDF's collision boxes (gripperStator: housing and
    fixed jaw, gripperMover: the moving jaw) and the `gripper_tcp` frame."""
    kin = Z1Kinematics()
    model, geom = kin.model, kin.collision_model
    tcp = model.frames[kin.tcp_id]
    T_j6_tcp = tcp.placement.homogeneous
    T_tcp_j6 = np.linalg.inv(T_j6_tcp)
    mover_joint = model.getJointId(z1_model.GRIPPER_JOINT)
    stator = []
    mover = None
    for g in geom.geometryObjects:
        if g.name.startswith("gripperStator"):
            stator.append((T_tcp_j6 @ g.placement.homogeneous, _box_half(g.geometry)))
        elif g.name.startswith("gripperMover"):
            mover = (g.placement.homogeneous.copy(), _box_half(g.geometry))
    if len(stator) < 2 or mover is None:
        raise GraspError(f"{kin.urdf}: expected gripperStator housing + jaw and a gripperMover box")
    jaw = max(stator, key=lambda b: b[0][0, 3])  # the fixed jaw reaches furthest forward
    housing = min(stator, key=lambda b: b[0][0, 3])
    return JawGeometry(
        fixed_face=float(jaw[0][2, 3] + jaw[1][2]),
        tip_x=float(jaw[0][0, 3] + jaw[1][0]),
        palm_x=float(housing[0][0, 3] + housing[1][0]),
        half_width=float(min(jaw[1][1], mover[1][1])),
        stator_boxes=tuple(stator),
        mover_box=mover,
        T_tcp_pivot=T_tcp_j6 @ model.jointPlacements[mover_joint].homogeneous,
    )


@dataclass(frozen=True)
class GraspPlan:
    """TCP poses in `map` (4x4), approach (3,) unit, distances m, gripper angles rad;
    `support_z`: where the object stood (m, `map`); `body_height`: the stance (m from the
    B1's nominal standing height) the plan was found reachable from, which the grasp stands at
    (`motion.stance`)."""

    approach: NDArray[np.float64]
    T_map_pregrasp: Matrix4
    T_map_grasp: Matrix4
    T_map_lift: Matrix4
    push_distance: float
    gripper_open: float
    gripper_close: float
    part_thickness: float
    body_height: float = 0.0
    support_z: float | None = None
    """`map` z (m) of the surface the object stands on (its points' 2nd percentile height)."""


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64] | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


def _points(p: NDArray[np.floating], name: str, min_points: int = 3) -> NDArray[np.float64]:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < min_points or not np.all(np.isfinite(a)):
        raise GraspError(f"plan_grasp.{name}: need >= {min_points} finite (N, 3) points, got shape {a.shape}")
    return a


IN_LINE_ELONGATION = 2.0
"""A part at least this many times longer (its major axis) than wide (its second) is elongated."""
IN_LINE_COS = math.cos(math.radians(45.0))
"""An elongated part whose major axis is within 45 degrees of an approach lies in line with it
(a tool's grip approached end-on, or along the shank it continues into)."""


def _major_axis(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float]:
    """(unit major axis, its extent, the second axis's extent) of `points` (m): the principal
    axes of the centred points, extents as `span`s (without the 5 % extremes)."""
    centred = points - points.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    (lo0, hi0), (lo1, hi1) = (span(centred @ axis) for axis in axes[:2])
    return axes[0], hi0 - lo0, hi1 - lo1


def in_line_with(part: NDArray[np.float64], direction: NDArray[np.floating]) -> bool:
    """Whether `part` ((N, 3) points, m) is elongated within 45 degrees of `direction` (map):
    pushed onto along it, the jaws would slide over its end and close on a few centimetres of a
    long lever, the rest of it ahead of the fingers and behind the palm, where the wrist camera
    cannot see it past the fixed jaw (in simulation: a screwdriver held by its grip's end from a
    0.5 rad side approach, lifted, 1 pixel seen). Only a lying part (its length within 45
    degrees of horizontal) is: a standing one taken from above hangs below the finger tips, its
    weight along the fingers. Steep approaches along a lying one (1.0 rad and more below the
    horizontal) are not in line either: the part lies beside the upright jaws."""
    u = _unit(np.asarray(direction, dtype=np.float64))
    if u is None or len(part) < 3:
        return False
    axis, major, second = _major_axis(part)
    lying = abs(float(axis[2])) <= math.sin(math.radians(45.0))
    return lying and major >= IN_LINE_ELONGATION * max(second, 1e-6) and abs(float(axis @ u)) >= IN_LINE_COS


def approach_direction(
    part: NDArray[np.float64], obj: NDArray[np.float64], from_xy: NDArray[np.floating] | None = None
) -> NDArray[np.float64]:
    """Unit direction the TCP travels during the push (map): onto the part from outside the
    object; a part at the object's centre from the robot's side (`from_xy`), or from above when
    that is unknown; and from above, across its length, a part of an object that lies in line
    with the horizontal direction chosen (`in_line_with`: a tool's grip, which continues into
    its shank). A whole object keeps the direction chosen.

    Why not along a grip: the jaws would hold its end only, where in simulation a lifted
    screwdriver held that way hid wholly behind the fixed jaw from the wrist camera, so the
    hold check could not see it; from above it sticks out beside the jaws. Why a whole object
    may be taken along its length: refused that way, a banana (36 mm, 47 mm as its points read
    across) and a lying glue stick fitted no other approach, while end-on they were held and
    seen (seeds 0-2: two object-level successes lost when the rule applied to them too)."""
    c_part, c_obj = part.mean(axis=0), obj.mean(axis=0)
    outward = c_part - c_obj
    outward[2] = 0.0
    scale = float(np.max(np.ptp(obj, axis=0)))
    if np.linalg.norm(outward) > 0.1 * max(scale, 1e-3):
        a = _unit(-outward)
    elif from_xy is not None:
        a = _unit(np.array([c_part[0] - from_xy[0], c_part[1] - from_xy[1], 0.0]))
    else:
        a = None
    if a is None or (not _whole(part, obj) and in_line_with(part, a)):
        return np.array([0.0, 0.0, -1.0])
    return a


def _whole(part: NDArray[np.float64], obj: NDArray[np.float64]) -> bool:
    """Whether the part is the whole object (an object-level grasp at its centroid)."""
    return part.shape == obj.shape and bool(np.array_equal(part, obj))


SIDE_TILTS = (0.8, 0.5)
"""Pitches (rad below horizontal) of the side approaches tried when top-down does not fit or
reach: steep enough for the housing behind the jaws to clear the support, shallow enough to
reach far onto a table."""
STEEP_TILTS = (1.2, 1.0)
"""Pitches (rad below horizontal) of the near-top-down approaches: the jaws stand almost upright,
so they fit what lies flat as top-down does, and the wrist pitches 0.4-0.6 rad less, which is
what ends the Z1's top-down reach. Measured with the IK (motion.ik.reach, pre-grasp 0.1 m back
along the approach, straight ahead of a standing body): at a 0.71 m work height top-down
reaches 0.68 m ahead of base_link, 1.2 rad 0.84 m, 1.0 rad 0.92 m; at 0.9 m with the body
raised 0.16 m, 0.64, 0.82 and 0.92 m."""


def side_approach(azimuth: float, tilt: float) -> NDArray[np.float64]:
    """The unit TCP approach (map) that travels along `azimuth` (rad, map, about +z) pitched
    `tilt` rad below the horizontal."""
    return np.array([math.cos(tilt) * math.cos(azimuth), math.cos(tilt) * math.sin(azimuth), -math.sin(tilt)])


def azimuth_of(direction: NDArray[np.floating]) -> float:
    """The azimuth (rad, map) of `direction`'s horizontal part (0 for a vertical one)."""
    return math.atan2(float(direction[1]), float(direction[0]))


def gripper_angle_for_gap(gap: float) -> float:
    """Gripper angle (rad, negative = open) that leaves `gap` m between the jaws at the TCP
    (closed for gaps up to the closed jaws' own gap, fully over the TCP at `max_jaw_gap()`)."""
    return z1_jaws().angle_for_gap(gap)


def max_jaw_gap() -> float:
    """The Z1 gripper's widest gap at the TCP (m), from the URDF's jaws."""
    return z1_jaws().max_gap


def span(values: NDArray[np.float64], trim: float = 0.05) -> tuple[float, float]:
    """(low, high) of `values` without the `trim` share at each end: fused perception points
    scatter a few mm around a surface and one outlier must not make a part look too thick; with
    few points (under 1/trim) nothing is dropped, as sparse points already understate the span."""
    v = np.sort(np.asarray(values, dtype=np.float64))
    k = int(trim * len(v))
    return float(v[k]), float(v[len(v) - 1 - k])


@dataclass(frozen=True)
class _Fit:
    """One roll's grasp: frame, TCP position (map), span across the jaws, opening, rise."""

    R: NDArray[np.float64]
    p: NDArray[np.float64]
    width: float
    gap: float
    rise: float
    opening: float


def _roll_frames(a: NDArray[np.float64], steps: int) -> list[NDArray[np.float64]]:
    """Rotations [a, y, z] (columns) for `steps` rolls of the jaw axis z about the approach a."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = _unit(helper - (helper @ a) * a)
    assert u is not None
    w = np.cross(a, u)
    out = []
    for roll in np.linspace(0.0, 2 * np.pi, steps, endpoint=False):
        z = np.cos(roll) * u + np.sin(roll) * w
        out.append(np.column_stack([a, np.cross(z, a), z]))
    return out


def _fit(
    R: NDArray[np.float64],
    part: NDArray[np.float64],
    c: NDArray[np.float64],
    support_z: float,
    jaw_margin: float,
    jaws: JawGeometry,
    open_fully: bool,
    square: bool = True,
) -> _Fit | str:
    """Place the gripper with frame R on the part (points, centre `c`); the fit, or why not.
    `square=False` skips the costlier check that the moving jaw meets the part nearly square."""
    a, z = R[:, 0], R[:, 2]
    lo, hi = span((part - c) @ z)
    width = hi - lo
    if width + jaw_margin > jaws.max_gap:
        return "too wide"
    if width > jaws.max_pinch_gap:
        return "too wide to pinch"
    gap = min(jaws.max_gap, width + 2 * jaw_margin)
    # across: the fixed jaw's face half a margin short of the part's side
    p = c + (lo - jaw_margin / 2 - jaws.fixed_face) * z
    # depth: the part's centroid at the TCP unless the palm would then touch its near side, and
    # never more than `MAX_SHORTFALL` short of it (a deep part is pushed on; the palm may touch)
    near = float(np.percentile((part - p) @ a, 2))
    p = p + max(-MAX_SHORTFALL, min(0.0, near - jaws.palm_x - PALM_CLEARANCE)) * a
    if square:
        p = _square_enough(p, R, part, jaws)
        if p is None:
            return "too wide to pinch"
    # height: no gripper box below the support; rise within the jaws' plane if one is
    opening = z1_model.GRIPPER_LOWER if open_fully else jaws.angle_for_gap(gap)
    # the gripper open, and closed onto the part (the moving jaw's sweep ends at its far side)
    corners = np.vstack([jaws.corners(opening), jaws.corners(jaws.angle_for_gap(width))])
    lowest = float(np.min((p + corners @ R.T)[:, 2]))
    need = support_z + SUPPORT_CLEARANCE - lowest
    rise = 0.0
    if need > 0:
        up = np.array([0.0, 0.0, 1.0])
        v = up - (up @ z) * z
        rate = float(np.linalg.norm(v))
        if rate < 1e-3:
            return "below the support"
        p = p + v / rate * (need / rate)
        rise = need
        cc = R.T @ (c - p)  # the part's centroid in the TCP frame: still between the jaws?
        if not (
            jaws.palm_x + PALM_CLEARANCE <= cc[0] <= jaws.tip_x - PALM_CLEARANCE
            and abs(cc[1]) <= jaws.half_width - PALM_CLEARANCE
        ):
            return "below the support"
    return _Fit(R, p, width, gap, rise, opening)


def _square_enough(
    p: NDArray[np.float64], R: NDArray[np.float64], part: NDArray[np.float64], jaws: JawGeometry
) -> NDArray[np.float64] | None:
    """The TCP position, moved back along the approach (the part nearer the finger tips) in
    `DEPTH_STEP`s until the closing moving jaw meets the part within `PINCH_TILT` of square;
    None if it never does while the part's centre stays between the jaws."""
    a = R[:, 0]
    room = jaws.tip_x - PALM_CLEARANCE - float((part.mean(axis=0) - p) @ a)
    if room < 0.0:
        return None
    shifts = np.arange(0.0, room + 1e-9, DEPTH_STEP)
    angles = jaws.contact_angles((part - p) @ R, shifts)
    ok = np.flatnonzero(-angles <= PINCH_TILT)  # NaN (never met) compares False
    return None if len(ok) == 0 else p - shifts[ok[0]] * a


def _without_support_bleed(part: NDArray[np.float64], support_z: float) -> NDArray[np.float64]:
    """The part's points with those on the support plane moved under the centroid of the rest.

    The jaws stay above the support, so only what stands above it lies between them; points
    within `SUPPORT_CLEARANCE` of the support are mostly the surface bled into the cluster (a
    stapler's 4 cm read as 14). They still say the object reaches down to the support, which a
    jaw closing from below would hit, so they are kept, at the centroid's xy: no width
    sideways, all their depth downwards."""
    low = part[:, 2] < support_z + SUPPORT_CLEARANCE
    if low.all() or not low.any() or int((~low).sum()) < 3:
        return part
    out = part.copy()
    out[low, :2] = part[~low, :2].mean(axis=0)
    return out


def plan_grasp(
    part_points: NDArray[np.floating],
    object_points: NDArray[np.floating],
    from_xy: NDArray[np.floating] | None = None,
    approach: NDArray[np.floating] | None = None,
    clearance: float = 0.08,
    jaw_margin: float = 0.01,
    lift_height: float = 0.10,
    approach_pitch: float = 0.3,
    open_fully: bool = True,
) -> GraspPlan:
    """The open-push-close grasp of a part (points in `map`); `approach` overrides the choice.
    A chosen sideways approach is tilted down by `approach_pitch` rad, so the gripper housing
    behind the jaws rides above the surface the object stands on. Raises GraspError when the
    approach runs along an elongated part of the object (`in_line_with`), or when no
    roll of the jaws about the approach fits the part (too wide everywhere, or fitting only
    where a jaw would have to go below the support). `open_fully`: open the moving jaw all the
    way (it then sweeps the whole jaw region as it closes, catching a part that perception put a
    little off); else just to the part's span plus twice the margin."""
    part = _points(part_points, "part_points")
    obj = _points(object_points, "object_points")
    if approach is not None:
        a = _unit(np.asarray(approach, dtype=np.float64))
        if a is None:
            raise GraspError("plan_grasp.approach: must be non-zero")
    else:
        a = approach_direction(part, obj, from_xy)
        if abs(a[2]) < 1e-9 and approach_pitch:
            a = np.cos(approach_pitch) * a + np.sin(approach_pitch) * np.array([0.0, 0.0, -1.0])
    if not _whole(part, obj) and in_line_with(part, a):
        raise GraspError(
            f"plan_grasp: approach {np.round(a, 2).tolist()} runs along the part (within "
            f"{math.degrees(math.acos(IN_LINE_COS)):.0f} degrees of its length): the jaws would close on its end"
        )
    jaws = z1_jaws()
    support_z = float(np.percentile(obj[:, 2], 2))
    # the centre of what stands above the support: the bleed would pull the grasp down
    above = part[part[:, 2] >= support_z + SUPPORT_CLEARANCE]
    centre = above.mean(axis=0) if len(above) >= 3 else part.mean(axis=0)
    part = _without_support_bleed(part, support_z)
    fits: list[_Fit] = []
    narrowest, below = np.inf, False  # narrowest: over the rolls that failed for width alone
    for R in _roll_frames(a, ROLL_STEPS):
        fit = _fit(R, part, centre, support_z, jaw_margin, jaws, open_fully, square=False)
        if isinstance(fit, _Fit):
            fits.append(fit)
        elif fit == "below the support":
            below = True
        else:
            lo, hi = span((part - centre) @ R[:, 2])
            narrowest = min(narrowest, hi - lo)
    # The moving jaw below the fixed one (z pointing down) needs the wrist rolled near half a
    # turn, beyond or at the end of joint6's range: only when nothing else fits. Then the
    # narrowest; a raised grasp holds the part off-centre, so its rise counts against it; among
    # equals the moving jaw on top (the fixed one then slides along the part's underside). The first in that order whose
    # moving jaw meets the part nearly square is taken (checked in order: it is the costly test).
    ranked = sorted(
        fits,
        key=lambda f: (
            f.R[2, 2] < -WRIST_ROLL_DOWN,
            round(f.width + f.rise, 3),
            -f.R[2, 2],
        ),
    )
    best = next(
        (
            f
            for f in (_fit(r.R, part, centre, support_z, jaw_margin, jaws, open_fully) for r in ranked)
            if isinstance(f, _Fit)
        ),
        None,
    )
    if best is None:
        if below and not fits:
            raise GraspError(
                f"plan_grasp: the part fits between the jaws only where a jaw would go below the surface it "
                f"stands on (z {support_z:.3f} m); approach {np.round(a, 2).tolist()}; elsewhere it is "
                f"{narrowest * 1000:.0f} mm across the jaws or more, and the Z1's jaws open "
                f"{jaws.max_gap * 1000:.0f} mm (squarely up to {jaws.max_pinch_gap * 1000:.0f} mm at the tips)"
            )
        narrowest = min([narrowest, *(f.width for f in fits)])
        raise GraspError(
            f"plan_grasp: part is {narrowest * 1000:.0f} mm thick across the jaws at its narrowest; the Z1's jaws "
            f"open {jaws.max_gap * 1000:.0f} mm, but its swinging jaw holds squarely (within "
            f"{math.degrees(PINCH_TILT):.0f} degrees) only parts up to {jaws.max_pinch_gap * 1000:.0f} mm thick at its "
            f"finger tips and {jaws.gap_at_tcp(-PINCH_TILT) * 1000:.0f} mm at the TCP, and would meet this one more steeply "
            "at every depth the fingers allow"
        )
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = best.R
    T_grasp[:3, 3] = best.p
    near = float(np.percentile((part - best.p) @ a, 2))
    T_pre = T_grasp.copy()
    T_pre[:3, 3] = best.p + (near - clearance - jaws.tip_x) * a
    T_lift = T_grasp.copy()
    T_lift[2, 3] += lift_height
    return GraspPlan(
        approach=a,
        T_map_pregrasp=T_pre,
        T_map_grasp=T_grasp,
        T_map_lift=T_lift,
        push_distance=float(np.linalg.norm(T_grasp[:3, 3] - T_pre[:3, 3])),
        gripper_open=best.opening,
        gripper_close=GRIPPER_CLOSED,
        part_thickness=best.width,
        support_z=support_z,
    )


def linear_joint_path(
    kin: Z1Kinematics,
    q_start: NDArray[np.floating],
    T_arm_goal: Matrix4,
    step: float = 0.01,
    max_joint_step: float = 0.2,
    is_valid: Callable[[NDArray[np.float64]], bool] | None = None,
) -> NDArray[np.float64] | None:
    """Joint waypoints (K, 6) moving the TCP on a straight line (position interpolated,
    orientation slerped) from its pose at `q_start` to `T_arm_goal`, IK seeded from the
    previous waypoint; None if a waypoint has no IK, fails `is_valid` (e.g. a self-collision
    check: the push is meant to touch the object, so scene checks are the caller's choice) or
    the joints would jump."""
    from scipy.spatial.transform import Rotation, Slerp

    q = np.asarray(q_start, dtype=np.float64)
    T0 = kin.fk(q)
    T1 = np.asarray(T_arm_goal, dtype=np.float64)
    n = max(1, int(np.ceil(np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / step)))
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))
    out = [q]
    options = IKOptions(max_seeds=1)
    for k in range(1, n + 1):
        s = k / n
        T = np.eye(4)
        T[:3, :3] = slerp([s]).as_matrix()[0]
        T[:3, 3] = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
        result = solve_pose(kin, T, q_seed=out[-1], options=options)
        if not result.success or result.q is None or np.max(np.abs(result.q - out[-1])) > max_joint_step:
            return None
        if is_valid is not None and not is_valid(result.q):
            return None
        out.append(result.q)
    return np.array(out)
