"""The Z1 arm's kinematics with pinocchio: forward kinematics and frame Jacobians.

The model is built from `drivers/data/z1.urdf` (the one source of the Z1 numbers); the gripper
is held at a fixed angle, so configurations are the six arm joints `q` (6,), rad. Frames:
`arm` is the URDF root (`link00`, on the mount), the tool frame is `gripper_tcp` (between the
jaws, x out of the gripper = approach axis). The arm sits on the B1 body at `T_base_arm`
(`base_link` -> `link00`).

Thread use: a `Z1Kinematics` owns one pinocchio `Data`; give each thread its own instance
(`copy()` shares the read-only model and makes a fresh `Data`).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from drivers import b1_model, z1_model
from drivers.transforms import Matrix4

DEFAULT_T_BASE_ARM: Matrix4 = b1_model.T_base_arm()
"""Default mount: on top of the B1 body, 0.20 m ahead of and 0.12 m above `base_link`
(the body centre), facing forward. An assumption; pass the measured mount instead."""

REACH_M = 0.35 + float(np.hypot(0.218, 0.057)) + 0.07 + 0.0492 + 0.051 + 0.1
"""Upper bound on the distance from the shoulder (joint2 axis) to `gripper_tcp`, m."""

SHOULDER_IN_ARM = np.array([0.0, 0.0, 0.0585 + 0.045])
"""Joint2 axis origin in the `arm` frame, m (on the joint1 axis, so yaw-invariant)."""


class KinematicsError(ValueError):
    """Bad input to the kinematics (shape, non-finite values, unknown frame)."""


def _as_q(q: NDArray[np.floating], where: str) -> NDArray[np.float64]:
    a = np.asarray(q, dtype=np.float64)
    if a.shape != (6,) or not np.isfinite(a).all():
        raise KinematicsError(f"{where}: q must be 6 finite joint angles (rad), got {a!r}")
    return a


@dataclass
class Z1Kinematics:
    """Pinocchio model of the Z1 mounted at `T_base_arm`; the gripper is held at `gripper` rad."""

    T_base_arm: Matrix4 = field(default_factory=lambda: DEFAULT_T_BASE_ARM.copy())
    gripper: float = 0.0
    urdf: pathlib.Path = field(default_factory=z1_model.urdf_path)
    tcp_frame: str = z1_model.TCP_FRAME

    def __post_init__(self) -> None:
        if not (z1_model.GRIPPER_LOWER <= self.gripper <= z1_model.GRIPPER_UPPER):
            raise KinematicsError(
                f"Z1Kinematics.gripper: {self.gripper} rad outside [{z1_model.GRIPPER_LOWER}, {z1_model.GRIPPER_UPPER}]"
            )
        self.T_base_arm = np.asarray(self.T_base_arm, dtype=np.float64)
        # The full 7-joint model, not pinocchio's reduced model: the URDF names both the fixed
        # joint and the link "gripperStator" (as the vendor's does), which the reducer rejects.
        self.model = pin.buildModelFromUrdf(str(self.urdf))
        self.collision_model = pin.buildGeomFromUrdf(self.model, str(self.urdf), pin.GeometryType.COLLISION)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != (*z1_model.ARM_JOINTS, z1_model.GRIPPER_JOINT):
            raise KinematicsError(f"{self.urdf}: expected joints {z1_model.ARM_JOINTS} + gripper, got {names}")
        self.data = self.model.createData()
        self.tcp_id = self.frame_id(self.tcp_frame)
        self.lower = self.model.lowerPositionLimit[:6].copy()
        self.upper = self.model.upperPositionLimit[:6].copy()

    def full_q(self, q: NDArray[np.floating]) -> NDArray[np.float64]:
        """The model's 7-vector: arm joints `q` (6,) then the locked gripper angle (rad)."""
        out = np.empty(7)
        out[:6] = _as_q(q, "Z1Kinematics.full_q")
        out[6] = self.gripper
        return out

    def copy(self) -> "Z1Kinematics":
        """Same model and mount, fresh `Data` (for use in another thread)."""
        other = object.__new__(Z1Kinematics)
        other.__dict__.update(self.__dict__)
        other.T_base_arm = self.T_base_arm.copy()
        other.data = self.model.createData()
        return other

    def frame_id(self, name: str) -> int:
        """Pinocchio id of frame `name`; raises KinematicsError if the model has none."""
        if not self.model.existFrame(name):
            raise KinematicsError(f"{self.urdf}: no frame '{name}'")
        return int(self.model.getFrameId(name))

    def neutral(self) -> NDArray[np.float64]:
        """The folded rest configuration, all zeros (rad)."""
        return np.zeros(6)

    def random_configuration(self, rng: np.random.Generator) -> NDArray[np.float64]:
        """Uniform sample inside the joint limits (rad)."""
        return rng.uniform(self.lower, self.upper)

    def within_limits(self, q: NDArray[np.floating], tol: float = 1e-9) -> bool:
        """True if `q` is inside the joint limits (rad)."""
        return z1_model.within_arm_limits(q, tol)

    def fk(self, q: NDArray[np.floating], frame: str | None = None) -> Matrix4:
        """T_arm_frame (4x4) of `frame` (default the TCP) at configuration `q` (rad)."""
        fid = self.tcp_id if frame is None else self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self.full_q(q))
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous.copy()

    def fk_base(self, q: NDArray[np.floating], frame: str | None = None) -> Matrix4:
        """T_base_frame: the frame's pose in `base_link` through the mount."""
        return self.T_base_arm @ self.fk(q, frame)

    def all_link_poses(self, q: NDArray[np.floating]) -> dict[str, Matrix4]:
        """T_arm_link for every body frame of the model (link00 .. gripper_tcp)."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q))
        return {
            f.name: self.data.oMf[i].homogeneous.copy()
            for i, f in enumerate(self.model.frames)
            if f.type == pin.FrameType.BODY
        }

    def jacobian(
        self, q: NDArray[np.floating], frame: str | None = None, world_aligned: bool = True
    ) -> NDArray[np.float64]:
        """Frame Jacobian (6, 6): rows (vx, vy, vz, wx, wy, wz) per joint rate.

        `world_aligned=True`: velocities of the frame origin expressed in the `arm` frame's axes
        (pinocchio LOCAL_WORLD_ALIGNED); False: in the frame's own axes (LOCAL).
        """
        fid = self.tcp_id if frame is None else self.frame_id(frame)
        ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED if world_aligned else pin.ReferenceFrame.LOCAL
        J = pin.computeFrameJacobian(self.model, self.data, self.full_q(q), fid, ref)
        return J[:, :6].copy()

    def T_arm_target(self, T_map_base: Matrix4, T_map_target: Matrix4) -> Matrix4:
        """A `map` target expressed in the arm's frame, given the base pose in `map`."""
        T_map_arm = np.asarray(T_map_base, dtype=np.float64) @ self.T_base_arm
        return np.linalg.solve(T_map_arm, np.asarray(T_map_target, dtype=np.float64))

    def may_reach(self, p_arm: NDArray[np.floating], margin: float = 0.0) -> bool:
        """Cheap necessary test: is the point (arm frame, m) within the arm's reach sphere?"""
        return bool(np.linalg.norm(np.asarray(p_arm) - SHOULDER_IN_ARM) <= REACH_M - margin)
