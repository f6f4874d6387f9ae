"""The Z1 arm model: where its URDF lives and the joint limits read from it.

`drivers/data/z1.urdf` is the one source of the Z1's kinematic and limit numbers; drivers,
sim and motion all read them from here (or load the URDF themselves via `urdf_path()`).
Parsing uses only the standard library so the drivers layer stays light.

Units: rad, rad/s, N·m. Arm joints are `ARM_JOINTS` (6); the gripper is `GRIPPER_JOINT`
(negative = open).
"""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

ARM_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
GRIPPER_JOINT = "jointGripper"
TCP_FRAME = "gripper_tcp"
BASE_LINK = "link00"


class Z1ModelError(ValueError):
    """The Z1 URDF is missing or malformed; the message names the file and the field."""


def urdf_path() -> pathlib.Path:
    """Absolute path of the packaged Z1 URDF (`drivers/data/z1.urdf`)."""
    return pathlib.Path(__file__).resolve().parent / "data" / "z1.urdf"


@dataclass(frozen=True)
class JointLimit:
    """Position range (rad), velocity (rad/s) and effort (N·m) limits of one joint."""

    name: str
    lower: float
    upper: float
    velocity: float
    effort: float


def read_joint_limits(path: pathlib.Path | str | None = None) -> dict[str, JointLimit]:
    """Limits of every revolute joint in the URDF at `path` (default: the packaged one)."""
    path = pathlib.Path(path) if path is not None else urdf_path()
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise Z1ModelError(f"{path}: cannot read Z1 URDF: {exc}") from exc
    limits: dict[str, JointLimit] = {}
    for joint in root.iter("joint"):
        if joint.get("type") != "revolute":
            continue
        name = joint.get("name", "?")
        limit = joint.find("limit")
        if limit is None:
            raise Z1ModelError(f"{path}: joint '{name}' has no <limit>")
        try:
            limits[name] = JointLimit(
                name=name,
                lower=float(limit.attrib["lower"]),
                upper=float(limit.attrib["upper"]),
                velocity=float(limit.attrib["velocity"]),
                effort=float(limit.attrib["effort"]),
            )
        except (KeyError, ValueError) as exc:
            raise Z1ModelError(f"{path}: joint '{name}' <limit>: bad or missing {exc}") from exc
    missing = [n for n in (*ARM_JOINTS, GRIPPER_JOINT) if n not in limits]
    if missing:
        raise Z1ModelError(f"{path}: missing revolute joints {missing}")
    return limits


JOINT_LIMITS: dict[str, JointLimit] = read_joint_limits()

ARM_LOWER: NDArray[np.float64] = np.array([JOINT_LIMITS[n].lower for n in ARM_JOINTS])
"""Lower position limits of joints 1..6 (rad)."""
ARM_UPPER: NDArray[np.float64] = np.array([JOINT_LIMITS[n].upper for n in ARM_JOINTS])
"""Upper position limits of joints 1..6 (rad)."""
ARM_MAX_VELOCITY: NDArray[np.float64] = np.array([JOINT_LIMITS[n].velocity for n in ARM_JOINTS])
"""Velocity limits of joints 1..6 (rad/s)."""
ARM_MAX_EFFORT: NDArray[np.float64] = np.array([JOINT_LIMITS[n].effort for n in ARM_JOINTS])
"""Effort limits of joints 1..6 (N·m)."""
GRIPPER_LOWER: float = JOINT_LIMITS[GRIPPER_JOINT].lower
"""Gripper fully open (rad, negative)."""
GRIPPER_UPPER: float = JOINT_LIMITS[GRIPPER_JOINT].upper
"""Gripper closed (rad)."""

# Not in the URDF (URDF has no acceleration limits) and not published by Unitree: conservative
# values for trajectory generation, in one place so they are easy to change.
ARM_MAX_ACCELERATION: NDArray[np.float64] = np.full(6, 8.0)
"""Acceleration limits used for trajectories (rad/s^2); an assumption, not a vendor figure."""
ARM_MAX_JERK: NDArray[np.float64] = np.full(6, 60.0)
"""Jerk limits used for trajectories (rad/s^3); an assumption, not a vendor figure."""


def clamp_arm(q: NDArray[np.floating]) -> NDArray[np.float64]:
    """`q` (6,) clipped into the arm's position limits."""
    return np.clip(np.asarray(q, dtype=np.float64), ARM_LOWER, ARM_UPPER)


def within_arm_limits(q: NDArray[np.floating], tol: float = 1e-9) -> bool:
    """True if the (6,) configuration `q` is finite and inside the position limits."""
    a = np.asarray(q, dtype=np.float64)
    # NaN fails both comparisons, so this also rejects non-finite values; called per planner
    # state, hence the array methods rather than np.all.
    return bool(a.shape == (6,) and (a >= ARM_LOWER - tol).all() and (a <= ARM_UPPER + tol).all())
