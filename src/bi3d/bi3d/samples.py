"""Deterministic synthetic messages for transport and bag checks (not simulator output).

``sample_observation(seed, index)`` always returns the same data for the same arguments,
so a receiver can rebuild what a sender sent and compare every field.
"""

from __future__ import annotations

import numpy as np

from bi3d.geometry import normalize_quaternion
from bi3d.robot import all_joint_names
from bi3d.types import (
    CAMERA_NAMES,
    Attachment,
    BimanualKeyposeData,
    CameraFrame,
    JointStateData,
    ObservationData,
    Pose,
    Primitive,
    PrimitiveShape,
    SceneObjectState,
)


def _random_pose(rng: np.random.Generator) -> Pose:
    return Pose(rng.uniform(-1.0, 1.0, 3), normalize_quaternion(rng.normal(size=4)))


def sample_observation(seed: int, index: int = 0, image_size: int = 256) -> ObservationData:
    """An Observation with five ``image_size``² RGB-D views and random but valid fields."""
    rng = np.random.default_rng([seed, index])
    k = np.array([[image_size * 1.2, 0.0, image_size / 2], [0.0, image_size * 1.2, image_size / 2],
                  [0.0, 0.0, 1.0]])
    cameras = [
        CameraFrame(
            name=name,
            rgb=rng.integers(0, 256, (image_size, image_size, 3), dtype=np.uint8),
            depth=rng.uniform(0.1, 3.0, (image_size, image_size)).astype(np.float32),
            intrinsics=k,
            pose=_random_pose(rng),
        )
        for name in CAMERA_NAMES
    ]
    names = all_joint_names()
    objects = [
        SceneObjectState(
            name="tray",
            pose=_random_pose(rng),
            primitives=[
                Primitive(PrimitiveShape.BOX, (0.3, 0.2, 0.02), _random_pose(rng)),
                Primitive(PrimitiveShape.CYLINDER, (0.1, 0.02), _random_pose(rng)),
            ],
            attached_to=Attachment.LEFT,
        ),
        SceneObjectState("ball", _random_pose(rng),
                         [Primitive(PrimitiveShape.SPHERE, (0.05,), Pose.identity())]),
    ]
    return ObservationData(
        episode_id=f"sample-{seed}",
        step=index,
        task="lift_tray",
        variation=int(rng.integers(0, 5)),
        instruction="lift the tray with both hands",
        cameras=cameras,
        joint_state=JointStateData(names, rng.uniform(-1, 1, len(names)),
                                   rng.uniform(-0.1, 0.1, len(names))),
        ee_poses=(_random_pose(rng), _random_pose(rng)),
        gripper_open=(bool(rng.integers(2)), bool(rng.integers(2))),
        objects=objects,
        stamp=12.5 + index,
    )


def sample_keypose(seed: int, index: int = 0) -> BimanualKeyposeData:
    """A BimanualKeypose with random but valid poses and flags."""
    rng = np.random.default_rng([seed, index, 1])
    return BimanualKeyposeData(
        poses=(_random_pose(rng), _random_pose(rng)),
        gripper_open=(bool(rng.integers(2)), bool(rng.integers(2))),
        ignore_collision=(bool(rng.integers(2)), bool(rng.integers(2))),
        episode_id=f"sample-{seed}",
        step=index,
        policy_name="sample",
        stamp=7.25 + index,
    )
