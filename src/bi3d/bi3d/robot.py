"""Constants of the bimanual Franka Panda setup shared by the simulator, planner and policy.

Arm order is always left, then right. Joint names are the Panda URDF's names prefixed
with the arm (``left_panda_joint1`` ...), so one ``JointState`` carries both arms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARMS: tuple[str, str] = ("left", "right")
NUM_ARM_JOINTS = 7
NUM_FINGER_JOINTS = 2

# Scene layout (world frame, z up, metres): the table top and both arm bases.
TABLE_POSITION = (0.6, 0.0, 0.0)
TABLE_TOP_HEIGHT = 0.625
ARM_BASE_POSITIONS: dict[str, tuple[float, float, float]] = {
    "left": (0.0, 0.45, TABLE_TOP_HEIGHT),
    "right": (0.0, -0.45, TABLE_TOP_HEIGHT),
}
ARM_BASE_ORIENTATION_XYZW = (0.0, 0.0, 0.0, 1.0)  # both bases face +x

# Panda limits (URDF position and velocity limits; Franka datasheet accelerations).
JOINT_LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671])
JOINT_UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671])
JOINT_VELOCITY_LIMIT = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # rad/s
JOINT_ACCELERATION_LIMIT = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # rad/s^2
FINGER_OPEN_WIDTH = 0.04  # m per finger, URDF upper limit
FINGER_CLOSED_WIDTH = 0.0
JOINT_HOME = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.785])

# PyBullet link indices in franka_panda/panda.urdf.
URDF_ARM_JOINT_INDICES = tuple(range(7))
URDF_FINGER_JOINT_INDICES = (9, 10)
URDF_HAND_LINK = 8
# Tool centre point between the fingertips: the frame every end-effector pose refers to.
URDF_TCP_LINK = 11


@dataclass(frozen=True)
class ArmJointNames:
    """Joint names of one arm as they appear in ``JointState`` and ``JointTrajectory``."""

    arm: str

    @property
    def arm_joints(self) -> list[str]:
        return [f"{self.arm}_panda_joint{i}" for i in range(1, NUM_ARM_JOINTS + 1)]

    @property
    def finger_joints(self) -> list[str]:
        return [f"{self.arm}_panda_finger_joint{i}" for i in range(1, NUM_FINGER_JOINTS + 1)]


def arm_joint_names() -> list[str]:
    """The 14 arm joints, left arm first: the planner's configuration-space order."""
    return [n for arm in ARMS for n in ArmJointNames(arm).arm_joints]


def finger_joint_names() -> list[str]:
    """The 4 finger joints, left arm first."""
    return [n for arm in ARMS for n in ArmJointNames(arm).finger_joints]


def all_joint_names() -> list[str]:
    """Arm joints (14) then finger joints (4): the order of ``joint_states``."""
    return arm_joint_names() + finger_joint_names()
