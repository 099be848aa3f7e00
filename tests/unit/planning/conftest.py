"""Shared fixtures: one collision world / planner per module keeps the suite fast."""

from __future__ import annotations

import numpy as np
import pytest

from bi3d import robot
from bi3d.planning import CollisionWorld
from bi3d.types import BimanualKeyposeData, Pose

HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])
OPEN_FINGERS = np.full(4, robot.FINGER_OPEN_WIDTH)
DOWN_XYZW = np.array([1.0, 0.0, 0.0, 0.0])  # TCP z pointing down


def keypose(
    left: tuple[float, float, float],
    right: tuple[float, float, float],
    gripper_open: tuple[bool, bool] = (True, True),
    ignore_collision: tuple[bool, bool] = (False, False),
    left_quat: np.ndarray = DOWN_XYZW,
    right_quat: np.ndarray = DOWN_XYZW,
) -> BimanualKeyposeData:
    return BimanualKeyposeData(
        poses=(Pose(np.array(left), left_quat), Pose(np.array(right), right_quat)),
        gripper_open=gripper_open,
        ignore_collision=ignore_collision,
    )


@pytest.fixture(scope="module")
def world() -> CollisionWorld:
    w = CollisionWorld()
    w.set_fingers(OPEN_FINGERS)
    yield w
    w.close()
