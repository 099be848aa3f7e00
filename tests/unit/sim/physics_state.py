"""Setting a scene's physics state directly, for success-predicate tests (no stepping)."""

from __future__ import annotations

import pybullet as pb

from bi3d.sim.scene import BimanualScene


def place(scene: BimanualScene, name: str, position,
          orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> None:
    """Teleport body ``name``'s base to ``position`` (m) and ``orientation_xyzw``."""
    pb.resetBasePositionAndOrientation(scene.bodies[name].body_id, [float(v) for v in position],
                                       [float(v) for v in orientation_xyzw],
                                       physicsClientId=scene.client)


def set_joint(scene: BimanualScene, body: str, link: str, value: float) -> None:
    """Set the joint above ``link`` of ``body`` to ``value`` (rad or m)."""
    b = scene.bodies[body]
    pb.resetJointState(b.body_id, b.link_index[link], value, physicsClientId=scene.client)
