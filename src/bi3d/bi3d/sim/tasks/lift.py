"""Two-handed lifting tasks: lift_tray, lift_ball, pick_laptop, pick_plate."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
import pybullet as pb

from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import (
    COLOURS,
    TABLE_Z,
    KeyposeBuilder,
    Task,
    offset,
    side_grasp,
    top_down,
)
from bi3d.types import BimanualKeyposeData

LIFT_HEIGHT = 0.2
_SUCCESS_RISE = 0.1  # m the object must end above its start


def _tilt(scene: BimanualScene, name: str) -> float:
    """Angle (rad) between the body's z axis and world z."""
    q = scene.body_pose(name).orientation_xyzw
    x, y, _z, _w = q
    zz = 1 - 2 * (x * x + y * y)
    return float(np.arccos(np.clip(zz, -1, 1)))


class _LiftTask(Task):
    """Shared success: the object rose and stays level (and is held by both hands)."""

    obj = ""
    max_tilt = np.radians(20)

    def build(self, scene: BimanualScene) -> None:
        self._build(scene)

    @abstractmethod
    def _build(self, scene: BimanualScene) -> None:
        """Add this task's objects (the lift bookkeeping is shared)."""

    def success(self, scene: BimanualScene) -> bool:
        rise = scene.body_pose(self.obj).position[2] - self.start_z
        return bool(rise > _SUCCESS_RISE and _tilt(scene, self.obj) < self.max_tilt)

    def reset(self, scene: BimanualScene, variation: int, seed: int) -> str:
        out = super().reset(scene, variation, seed)
        self.start_z = float(scene.body_pose(self.obj).position[2])
        return out


class LiftTray(_LiftTask):
    name = "lift_tray"
    colours = ("red", "green", "blue", "yellow", "purple")
    num_variations = len(colours)
    obj = "tray"
    half_y, half_x, wall_h = 0.17, 0.12, 0.05

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"lift the {c} tray", f"pick up the {c} tray with both hands",
                f"use both arms to lift the {c} tray"]

    def _build(self, scene: BimanualScene) -> None:
        rgba = COLOURS[self.colours[self.variation]]
        hx, hy, h = self.half_x, self.half_y, self.wall_h
        prims = [Prim("box", (2 * hx, 2 * hy, 0.01), rgba=rgba)]
        for sy in (1, -1):  # the two handle walls the hands grasp
            prims.append(Prim("box", (2 * hx, 0.012, h), (0, sy * hy, h / 2), rgba=rgba))
        for sx in (1, -1):
            prims.append(Prim("box", (0.012, 2 * hy, 0.02), (sx * hx, 0, 0.01), rgba=rgba))
        self.pos = np.array([0.5 + self.jitter(0.04), self.jitter(0.05), TABLE_Z + 0.006])
        scene.add_body(BodySpec("tray", [Link("base", prims, mass=0.4)], tuple(self.pos),
                                attach_on_grasp=True))

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        p = scene.body_pose("tray").position
        z = p[2] + self.wall_h - 0.015
        left = top_down((p[0], p[1] + self.half_y, z))
        right = top_down((p[0], p[1] - self.half_y, z))
        kb = KeyposeBuilder(scene)
        kb.add(offset(left, dz=0.12), offset(right, dz=0.12), True, True)
        kb.add(left, right, False, False)
        kb.add(offset(left, dz=LIFT_HEIGHT), offset(right, dz=LIFT_HEIGHT))
        return kb.keyposes


class LiftBall(_LiftTask):
    name = "lift_ball"
    colours = ("red", "green", "blue", "yellow", "orange")
    num_variations = len(colours)
    obj = "ball"
    radius = 0.09
    max_tilt = np.pi  # a ball has no "level"

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"lift the {c} ball", f"pick up the large {c} ball with both arms",
                f"squeeze the {c} ball between the grippers and lift it"]

    def _build(self, scene: BimanualScene) -> None:
        rgba = COLOURS[self.colours[self.variation]]
        self.pos = np.array([0.5 + self.jitter(0.04), self.jitter(0.05), TABLE_Z + self.radius])
        body = scene.add_body(BodySpec(
            "ball", [Link("base", [Prim("sphere", (self.radius,), rgba=rgba)], mass=0.2)],
            tuple(self.pos), attach_on_grasp=True))
        # Rolling friction keeps the ball where it was placed until the hands squeeze it.
        pb.changeDynamics(body.body_id, -1, rollingFriction=0.01, spinningFriction=0.01,
                          physicsClientId=scene.client)

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        p = scene.body_pose("ball").position
        r = self.radius
        left = top_down((p[0], p[1] + r + 0.01, p[2]), yaw=np.pi / 2)
        right = top_down((p[0], p[1] - r - 0.01, p[2]), yaw=np.pi / 2)
        kb = KeyposeBuilder(scene)
        kb.add(offset(left, dy=0.06, dz=0.12), offset(right, dy=-0.06, dz=0.12))
        kb.add(offset(left, dy=0.06), offset(right, dy=-0.06))
        kb.add(offset(left, dy=-0.005), offset(right, dy=0.005), False, False)
        kb.add(offset(left, dy=-0.005, dz=LIFT_HEIGHT), offset(right, dy=0.005, dz=LIFT_HEIGHT))
        return kb.keyposes


class _SideGraspLift(_LiftTask):
    """A flat object on a pedestal, grasped at its ±y edges with horizontal approaches.

    The pedestal leaves the edges overhanging so the fingers close vertically on them.
    """

    pedestal_h = 0.07
    edge_y = 0.15  # half width along y where the hands grasp
    grip_depth = 0.025  # how far the TCP reaches in from the edge

    def _pedestal(self, scene: BimanualScene, xy: np.ndarray) -> None:
        scene.add_body(BodySpec("pedestal", [Link("base", [Prim(
            "box", (0.1, 0.1, self.pedestal_h), rgba=(0.35, 0.3, 0.25, 1))], mass=1.0)],
            (xy[0], xy[1], TABLE_Z + self.pedestal_h / 2), fixed_base=True, graspable=False))

    def grasp_height(self, p: np.ndarray) -> float:
        return float(p[2])

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        p = scene.body_pose(self.obj).position
        z = self.grasp_height(p)
        y_in = self.edge_y - self.grip_depth
        left = side_grasp((p[0], p[1] + y_in, z), approach=(0, -1, 0), finger_axis=(0, 0, 1))
        # The right grasp mirrors the left one (y -> -y), so its finger axis is -z: the same
        # grasp for the symmetric gripper. With +z the right arm reached it with joints 2
        # and 7 at their limits, where no solution within the limits reaches the grasp to
        # the planner's IK tolerance (the old 3 mm IK hid it).
        right = side_grasp((p[0], p[1] - y_in, z), approach=(0, 1, 0), finger_axis=(0, 0, -1))
        kb = KeyposeBuilder(scene)
        kb.add(offset(left, dy=0.1, dz=0.05), offset(right, dy=-0.1, dz=0.05))
        kb.add(offset(left, dy=0.1), offset(right, dy=-0.1))
        kb.add(left, right, False, False)
        kb.add(offset(left, dz=LIFT_HEIGHT), offset(right, dz=LIFT_HEIGHT))
        return kb.keyposes


class PickLaptop(_SideGraspLift):
    """A closed laptop (base + hinged lid) lifted by both hands at its sides."""

    name = "pick_laptop"
    colours = ("blue", "red", "green", "purple", "yellow")
    num_variations = len(colours)
    obj = "laptop"
    half_x, base_h, lid_h = 0.11, 0.02, 0.01

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"pick up the {c} laptop", f"lift the {c} notebook with both hands",
                f"grasp the {c} laptop at its sides and lift it"]

    def _build(self, scene: BimanualScene) -> None:
        rgba = COLOURS[self.colours[self.variation]]
        xy = np.array([0.5 + self.jitter(0.03), self.jitter(0.04)])
        self._pedestal(scene, xy)
        w, hx = 2 * self.edge_y, self.half_x
        base = Link("base", [Prim("box", (2 * hx, w, self.base_h), rgba=rgba)], mass=0.6)
        # The lid's hinge runs along y at the back edge; closed it lies on the base.
        lid = Link("lid", [Prim("box", (2 * hx, w, self.lid_h), (-hx, 0, self.lid_h / 2),
                                rgba=(0.2, 0.2, 0.2, 1))], mass=0.2, parent="base",
                   joint="revolute", origin_xyz=(hx, 0, self.base_h / 2), axis=(0, 1, 0),
                   limits=(-1.9, 0.0))
        z = TABLE_Z + self.pedestal_h + self.base_h / 2 + 0.001
        scene.add_body(BodySpec("laptop", [base, lid], (xy[0], xy[1], z),
                                attach_on_grasp=True, passive_joint_force=2.0))

    def grasp_height(self, p: np.ndarray) -> float:
        return float(p[2] + (self.lid_h) / 2)


class PickPlate(_SideGraspLift):
    """A plate on a stand lifted by both hands at its rim."""

    name = "pick_plate"
    colours = ("yellow", "green", "blue", "red", "orange")
    num_variations = len(colours)
    obj = "plate"
    edge_y = 0.12
    thickness = 0.014

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"pick up the {c} plate", f"lift the {c} plate with both arms",
                f"hold the {c} plate at its rim and lift it"]

    def _build(self, scene: BimanualScene) -> None:
        rgba = COLOURS[self.colours[self.variation]]
        xy = np.array([0.5 + self.jitter(0.03), self.jitter(0.04)])
        self._pedestal(scene, xy)
        plate = Link("base", [Prim("cylinder", (self.thickness, self.edge_y), rgba=rgba)],
                     mass=0.3)
        z = TABLE_Z + self.pedestal_h + self.thickness / 2 + 0.001
        scene.add_body(BodySpec("plate", [plate], (xy[0], xy[1], z), attach_on_grasp=True))
