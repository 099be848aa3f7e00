"""Checks of a plan request (joints, fingers, keypose, scene objects) before any planning.

Separate from the planner so the rules read in one place; each failure says what is wrong
in terms of the caller's input, and the planner reports it as INVALID_INPUT.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bi3d import robot
from bi3d.types import BimanualKeyposeData, Pose, PrimitiveShape, SceneObjectState

N = robot.NUM_ARM_JOINTS
LOWER14 = np.concatenate([robot.JOINT_LOWER, robot.JOINT_LOWER])
UPPER14 = np.concatenate([robot.JOINT_UPPER, robot.JOINT_UPPER])
# Joint states a hair outside the limits (sensor noise, sim overshoot) are clamped; beyond
# this they are rejected as invalid input.
START_LIMIT_SLACK = 0.01  # rad
# Dimensions each primitive needs: box (x, y, z), sphere (radius), cylinder (height, radius).
PRIMITIVE_DIMS = {PrimitiveShape.BOX: 3, PrimitiveShape.SPHERE: 1, PrimitiveShape.CYLINDER: 2}

Target = tuple[np.ndarray, np.ndarray]  # TCP position (3,), unit quaternion xyzw (4,)


class InvalidInputError(ValueError):
    """The request cannot be planned as given; the text says which part and why."""


def validate_request(
    joint_state_14: np.ndarray,
    finger_state: np.ndarray,
    keypose: BimanualKeyposeData,
    objects: Sequence[SceneObjectState],
) -> tuple[np.ndarray, np.ndarray, list[Target]]:
    """Checked (start (14,) clamped to the limits, fingers (4,) clamped to their range,
    one target per arm); raises InvalidInputError."""
    try:
        q = np.asarray(joint_state_14, dtype=np.float64).reshape(2 * N)
        f = np.asarray(finger_state, dtype=np.float64).reshape(2 * robot.NUM_FINGER_JOINTS)
    except (ValueError, TypeError) as e:
        raise InvalidInputError(
            f"joint state must be 14 arm joints and 4 finger joints: {e}"
        ) from e
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(f))):
        raise InvalidInputError("joint state contains NaN or infinite values")
    names = robot.arm_joint_names()
    out = (q < LOWER14 - START_LIMIT_SLACK) | (q > UPPER14 + START_LIMIT_SLACK)
    if out.any():
        detail = ", ".join(f"{names[i]}={q[i]:.3f}" for i in np.flatnonzero(out))
        raise InvalidInputError(f"joint state outside the joint limits: {detail}")
    q = np.clip(q, LOWER14, UPPER14)
    f = np.clip(f, robot.FINGER_CLOSED_WIDTH, robot.FINGER_OPEN_WIDTH)
    if len(keypose.poses) != 2 or len(keypose.gripper_open) != 2:
        raise InvalidInputError("keypose must have a pose and a gripper flag per arm (left, right)")
    targets = [_target(arm, pose) for arm, pose in zip(robot.ARMS, keypose.poses, strict=True)]
    for obj in objects:
        _check_object(obj)
    return q, f, targets


def _target(arm: str, pose: Pose) -> Target:
    pos = np.asarray(pose.position, dtype=np.float64)
    quat = np.asarray(pose.orientation_xyzw, dtype=np.float64)
    if not np.all(np.isfinite(pos)):
        raise InvalidInputError(f"{arm} keypose position contains NaN or infinite values")
    norm = float(np.linalg.norm(quat)) if np.all(np.isfinite(quat)) else float("nan")
    if not np.isfinite(norm) or norm < 1e-6:
        raise InvalidInputError(f"{arm} keypose orientation is a zero or non-finite quaternion")
    return pos, quat / norm


def _check_object(obj: SceneObjectState) -> None:
    pose = obj.pose
    if not (np.all(np.isfinite(pose.position)) and np.all(np.isfinite(pose.orientation_xyzw))):
        raise InvalidInputError(f"object {obj.name!r} pose contains NaN or infinite values")
    if float(np.linalg.norm(pose.orientation_xyzw)) < 1e-6:
        raise InvalidInputError(f"object {obj.name!r} has a zero quaternion")
    for prim in obj.primitives:
        dims = np.asarray(prim.dimensions, dtype=np.float64)
        need = PRIMITIVE_DIMS.get(prim.shape)
        if (
            need is None
            or len(dims) < need
            or not np.all(np.isfinite(dims))
            or np.any(dims[:need] <= 0)
        ):
            raise InvalidInputError(
                f"object {obj.name!r}: primitive {prim.shape!r} has invalid dimensions "
                f"{tuple(prim.dimensions)}"
            )
