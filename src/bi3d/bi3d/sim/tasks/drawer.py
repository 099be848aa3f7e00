"""put_item_in_drawer: the left hand opens a drawer, the right hand drops an item in."""

from __future__ import annotations

import numpy as np

from bi3d.sim.bodies import BodySpec, Link, Prim, link_pose
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import (
    COLOURS,
    TABLE_Z,
    KeyposeBuilder,
    Task,
    offset,
    top_down,
)
from bi3d.types import BimanualKeyposeData

WOOD = (0.55, 0.4, 0.25, 1.0)
CUBE = 0.04


class PutItemInDrawer(Task):
    """Cabinet with one prismatic drawer opening towards the robots (-x)."""

    name = "put_item_in_drawer"
    colours = ("red", "green", "blue", "yellow")
    num_variations = len(colours)
    depth, width, height = 0.26, 0.24, 0.12  # cabinet extents x, y, z
    open_distance = 0.17

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"put the {c} item in the drawer", f"open the drawer and put the {c} cube in it",
                f"place the {c} block inside the drawer"]

    def build(self, scene: BimanualScene) -> None:
        d, w, h = self.depth, self.width, self.height
        t = 0.01
        cab = [Prim("box", (d, w, t), (0, 0, h - t / 2), rgba=WOOD),  # top
               Prim("box", (d, t, h), (0, w / 2 - t / 2, h / 2), rgba=WOOD),
               Prim("box", (d, t, h), (0, -w / 2 + t / 2, h / 2), rgba=WOOD),
               Prim("box", (t, w, h), (d / 2 - t / 2, 0, h / 2), rgba=WOOD)]  # back
        dw, dh, dd = w - 2 * t - 0.006, h - t - 0.012, d - t - 0.01
        drawer = [Prim("box", (dd, dw, t), (0, 0, t / 2), rgba=(0.8, 0.8, 0.75, 1))]
        for sy in (1, -1):
            drawer.append(Prim("box", (dd, t, dh), (0, sy * (dw / 2 - t / 2), dh / 2),
                               rgba=(0.8, 0.8, 0.75, 1)))
        drawer.append(Prim("box", (t, dw, dh), (dd / 2 - t / 2, 0, dh / 2),
                           rgba=(0.8, 0.8, 0.75, 1)))
        # The front panel rises above the cabinet top; the handle bar (along y) sits on
        # it, so a top-down hand can close on the bar across x without touching the cabinet.
        drawer.append(Prim("box", (t, dw, dh + 0.03), (-dd / 2 + t / 2, 0, (dh + 0.03) / 2),
                           rgba=WOOD))
        drawer.append(Prim("box", (0.02, 0.1, 0.02), (-dd / 2 + t / 2, 0, dh + 0.04),
                           rgba=(0.2, 0.2, 0.2, 1)))
        self.cab_xy = np.array([0.7 + self.jitter(0.02), 0.1 + self.jitter(0.02)])
        self.drawer_offset = np.array([-(d - dd) / 2 + t / 2 - 0.004, 0.0, 0.002])
        self.drawer_dims = (dd, dw, dh)
        scene.add_body(BodySpec(
            "cabinet", [Link("base", cab, mass=5.0),
                        Link("drawer", drawer, mass=0.3, parent="base", joint="prismatic",
                             origin_xyz=tuple(self.drawer_offset), axis=(-1, 0, 0),
                             limits=(0.0, 0.22))],
            (*self.cab_xy, TABLE_Z + 0.001), fixed_base=True, attach_on_grasp=True,
            passive_joint_force=3.0))
        colour = self.colours[self.variation]
        self.item = f"item_{colour}"
        scene.add_body(BodySpec(self.item, [Link("base", [Prim(
            "box", (CUBE,) * 3, rgba=COLOURS[colour])], mass=0.05)],
            (0.42 + self.jitter(0.03), -0.22 + self.jitter(0.03), TABLE_Z + CUBE / 2),
            friction=1.2))

    def success(self, scene: BimanualScene) -> bool:
        body = scene.bodies["cabinet"]
        dp = link_pose(scene.client, body, "drawer")
        rel = scene.body_pose(self.item).position - dp.position  # drawer is not rotated
        dd, dw, _ = self.drawer_dims
        inside = abs(rel[0]) < dd / 2 and abs(rel[1]) < dw / 2 and -0.01 < rel[2] < 0.06
        return bool(inside and not scene.holding(1, self.item))

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        body = scene.bodies["cabinet"]
        dp = link_pose(scene.client, body, "drawer").position
        dd, _, dh = self.drawer_dims
        handle = dp + np.array([-dd / 2 + 0.005, 0, dh + 0.04])
        grasp_l = top_down(handle + np.array([0, 0, 0.004]), yaw=np.pi / 2)
        pulled_l = offset(grasp_l, dx=-self.open_distance)
        item = scene.body_pose(self.item).position
        grasp_r = top_down(item + np.array([0, 0, 0.005]), yaw=np.pi / 2)
        # Drop point: the middle of the part of the drawer that comes out.
        drop = np.array([dp[0] - self.open_distance - dd / 2 + 0.09, dp[1], TABLE_Z + 0.2])
        drop_r = top_down(drop, yaw=np.pi / 2)
        kb = KeyposeBuilder(scene)
        kb.add(offset(grasp_l, dz=0.08), offset(grasp_r, dz=0.1))
        kb.add(grasp_l, grasp_r, False, False)
        kb.add(pulled_l, offset(grasp_r, dz=0.15))
        kb.add(None, None, left_open=True)
        # The left hand clears the drawer before the right one comes over it.
        kb.add(top_down((0.33, 0.38, 0.85), yaw=np.pi / 2), offset(drop_r, dy=-0.12))
        kb.add(None, drop_r)
        kb.add(None, offset(drop_r, dz=-0.06), right_open=True)
        kb.add(None, offset(drop_r, dy=-0.12, dz=0.05))
        return kb.keyposes
