"""The robot's geometry: the B1 body, where the Z1 is mounted and where the cameras sit.

The one description of the robot's shape, beside `drivers.z1_model` (the arm's URDF): motion
(footprints, collision boxes, the arm's mount), the simulator (the MuJoCo body) and the skills
read these numbers from here. Lengths m, angles rad, frames ROS REP 103: `base_link` at the
body's centre, x forward, y left, z up.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

BODY_SIZE: tuple[float, float, float] = (1.0, 0.5, 0.24)
"""The B1 body's box (length, width, height), centred on `base_link`."""
BODY_HALF: tuple[float, float, float] = (BODY_SIZE[0] / 2, BODY_SIZE[1] / 2, BODY_SIZE[2] / 2)
FOOTPRINT_HALF: tuple[float, float] = BODY_HALF[:2]
"""Half length and half width of the body's footprint about `base_link`."""
LEGS_HALF: tuple[float, float, float] = (0.42, 0.24, 0.23)
"""The legs' envelope below the body (half extents), for collisions in the simulator."""
STAND_HEIGHT = 0.58
"""Height of `base_link` above the floor when the B1 stands (HighCmd bodyHeight 0)."""
BODY_HEIGHT_RANGE: tuple[float, float] = (-0.16, 0.16)
"""HighCmd bodyHeight (m from `STAND_HEIGHT`) the B1 accepts in force-stand (mode 1)."""
BODY_HEIGHT_RATE = 0.2
"""How fast the body rises or sinks to a new bodyHeight, m/s (about a second for the range)."""
ARM_MOUNT: tuple[float, float, float] = (0.20, 0.0, 0.12)
"""The Z1's base (`link00`) in `base_link`: on the body's top face, 0.20 m ahead of its centre."""
HEAD_CAMERA_POS: tuple[float, float, float] = (0.45, 0.0, 0.45)
"""The head camera in `base_link`: at the front of the body on a short mast."""
HEAD_CAMERA_PITCH = math.radians(20.0)
"""The head camera's downward pitch."""
WRIST_CAMERA_POS: tuple[float, float, float] = (0.05, 0.0, -0.04)
"""The wrist camera in the gripper stator's frame: under the fixed jaw, looking along it."""
WRIST_CAMERA_PITCH = 0.0


def T_base_arm() -> NDArray[np.float64]:
    """The arm mount as a 4x4 `T_base_link_link00` (a new array each call)."""
    T = np.eye(4)
    T[:3, 3] = ARM_MOUNT
    return T
