"""Reusable actions: the small behaviours skills are composed of (one concept per module).

| action | what | frames, units |
|---|---|---|
| `TurnTo` (turn_to.py) | turn in place to a yaw, to face a point, or by an angle | map, rad |
| `DriveTo` (drive_to.py) | follow a grid path to a base goal, progress and stall checks | map, m, rad |
| `ArmTo` (arm_to.py) | move the Z1 to a joint goal / gripper pose / camera view, planned in a job | rad; map 4x4 |
| `Look` (look.py) | integrate head or wrist frames | - |
| `Gripper` (gripper.py) | open/close to a value and wait until settled | rad |
| `Stand` (stand.py) | raise or lower the body for the arm's work (`stance_for` a cluster or point) | m from nominal |
| `Perceive` (perceive.py) | a perception call or long computation as a job, result to the blackboard or a callback | - |

Each is a `skills.base.Action`: non-blocking (`update` only polls; long work runs in jobs on
`ctx.worker`), stops and fails with a reason on a device fault, cancels its job and stops its
motion when it stops. A skill is a `skills.base.SkillTree` over a py_trees subtree of them.
"""

from skills.actions.arm_to import ArmTo, Joints, LookAt, Pose, first_plan, joint_range_error
from skills.actions.drive_to import DriveTo
from skills.actions.gripper import Gripper
from skills.actions.look import Look, without_gripper
from skills.actions.perceive import Perceive
from skills.actions.stand import Stand, stance_for, would_move
from skills.actions.turn_to import TurnTo

__all__ = [
    "ArmTo",
    "DriveTo",
    "Gripper",
    "Joints",
    "Look",
    "LookAt",
    "Perceive",
    "Pose",
    "Stand",
    "TurnTo",
    "first_plan",
    "joint_range_error",
    "stance_for",
    "would_move",
    "without_gripper",
]
