"""put_bottle_in_fridge: the left hand swings a fridge door open, the right puts a bottle in.

The fridge is a fixed open-fronted box facing the robots (-x) with a door hinged about z
at its front-left (+y) edge; the door's vertical handle bar sits near its free edge.
"""

from __future__ import annotations

import numpy as np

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
from bi3d.types import BimanualKeyposeData, Pose

WHITE = (0.92, 0.92, 0.9, 1.0)
DOOR = (0.78, 0.84, 0.9, 1.0)
GREY = (0.25, 0.25, 0.28, 1.0)
WALL = 0.015  # m, fridge walls and door
BOTTLE_R, BOTTLE_H, NECK_H = 0.025, 0.11, 0.04  # body radius and height, neck height
GRASP_H = 0.07  # m above the bottle's base where the fingers close


class PutBottleInFridge(Task):
    name = "put_bottle_in_fridge"
    colours = ("green", "blue", "red", "yellow", "orange")
    num_variations = len(colours)
    depth, width, height = 0.24, 0.28, 0.34  # fridge outer extents x, y, z
    standoff = 0.08  # handle bar centre in front of the door's outer face: clears the fingers
    handle_in = 0.07  # handle bar centre from the door's free edge
    handle_down = 0.016  # handle bar centre below the door's top
    open_angles = np.radians([22.0, 45.0, 67.0, 88.0])  # door keyposes along the arc

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"put the {c} bottle in the fridge",
                f"open the fridge and put the {c} bottle inside",
                f"place the {c} bottle into the fridge"]

    # ---------------------------------------------------------------------- building
    def build(self, scene: BimanualScene) -> None:
        d, w, h, t = self.depth, self.width, self.height, WALL
        # Fridge frame: centre of its footprint on the table, x towards the back.
        box = [Prim("box", (d, w, t), (0, 0, t / 2), rgba=WHITE),  # floor
               Prim("box", (d, w, t), (0, 0, h - t / 2), rgba=WHITE),  # top
               Prim("box", (d, t, h), (0, w / 2 - t / 2, h / 2), rgba=WHITE),
               Prim("box", (d, t, h), (0, -w / 2 + t / 2, h / 2), rgba=WHITE),
               Prim("box", (t, w, h), (d / 2 - t / 2, 0, h / 2), rgba=WHITE),  # back
               Prim("box", (d - 2 * t, w - 2 * t, 0.006), (0, 0, h * 0.55), rgba=GREY,
                    collide=False)]  # shelf line, visual only
        # Door frame at the hinge (outer front-left corner); the door spans -y from it. The
        # handle is a horizontal bar near the top, far enough out that a top-down hand
        # closing across it keeps its inner finger off the door and its palm above the top.
        s, hb, bar = self.standoff, -(w - self.handle_in), 0.1
        zb = h - self.handle_down
        door = [Prim("box", (t, w, h), (t / 2, -w / 2, h / 2), rgba=DOOR),
                Prim("box", (0.014, bar, 0.014), (-s, hb, zb), rgba=GREY)]
        for sy in (1, -1):  # standoffs at the bar's ends, clear of the fingers
            door.append(Prim("box", (s, 0.014, 0.014), (-s / 2, hb + sy * (bar / 2 - 0.007), zb),
                             rgba=GREY))
        self.fridge_xy = np.array([0.66 + self.jitter(0.02), 0.04 + self.jitter(0.02)])
        self.hinge = np.array([self.fridge_xy[0] - d / 2 - t, self.fridge_xy[1] + w / 2])
        scene.add_body(BodySpec(
            "fridge", [Link("base", box, mass=10.0),
                       Link("door", door, mass=0.5, parent="base", joint="revolute",
                            origin_xyz=(-d / 2 - t, w / 2, 0.0), axis=(0, 0, 1),
                            limits=(-1.75, 0.0))],
            (*self.fridge_xy, TABLE_Z + 0.001), fixed_base=True, attach_on_grasp=True,
            passive_joint_force=1.0))
        colour = self.colours[self.variation]
        self.bottle = f"bottle_{colour}"
        rgba = COLOURS[colour]
        bottle = [Prim("cylinder", (BOTTLE_H, BOTTLE_R), rgba=rgba),
                  Prim("cylinder", (NECK_H, 0.011), (0, 0, (BOTTLE_H + NECK_H) / 2), rgba=rgba)]
        pos = (0.42 + self.jitter(0.03), -0.22 + self.jitter(0.03), TABLE_Z + BOTTLE_H / 2)
        scene.add_body(BodySpec(self.bottle, [Link("base", bottle, mass=0.15)], pos,
                                attach_on_grasp=True))

    # ----------------------------------------------------------------------- success
    def door_angle(self, scene: BimanualScene) -> float:
        """How far the door is open (rad, 0 closed)."""
        return -scene.joint_position("fridge", "door")

    def bottle_inside(self, scene: BimanualScene) -> bool:
        """Bottle centre within the fridge's interior and the bottle upright."""
        p = scene.body_pose(self.bottle)
        rel = p.position - np.array([*self.fridge_xy, TABLE_Z])
        d, w, h, t = self.depth, self.width, self.height, WALL
        inside = (-d / 2 < rel[0] < d / 2 - t and abs(rel[1]) < w / 2 - t
                  and t < rel[2] < h - t)
        x, y, _z, _w = p.orientation_xyzw
        upright = 1 - 2 * (x * x + y * y) > np.cos(np.radians(30))
        return bool(inside and upright)

    def success(self, scene: BimanualScene) -> bool:
        return self.bottle_inside(scene) and not scene.holding(1, self.bottle)

    # ----------------------------------------------------------------------- expert
    def handle_pose(self, angle: float) -> Pose:
        """Left TCP on the handle bar with the door open by ``angle`` (rad)."""
        c, s = np.cos(angle), np.sin(angle)
        a, b = self.standoff, self.width - self.handle_in
        # Handle at (-a, -b) in the closed door frame, rotated by -angle about z.
        xy = self.hinge + np.array([-a * c - b * s, a * s - b * c])
        z = TABLE_Z + 0.001 + self.height - self.handle_down
        return top_down((*xy, z), yaw=np.pi / 2 - angle)  # fingers across the bar

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        handle = self.handle_pose(0.0)
        arc = [self.handle_pose(float(a)) for a in self.open_angles]
        bp = scene.body_pose(self.bottle).position
        z = bp[2] - BOTTLE_H / 2 + GRASP_H
        grasp_r = side_grasp((bp[0], bp[1], z), approach=(1, 0, 0), finger_axis=(0, 1, 0))
        floor = TABLE_Z + 0.001 + WALL  # the bottle's base on the fridge floor
        lift = 0.035
        inside = np.array([self.hinge[0] + WALL + 0.09, self.fridge_xy[1] - 0.01,
                           floor + GRASP_H + lift])
        place_r = side_grasp(inside, approach=(1, 0, 0), finger_axis=(0, 1, 0))
        # Grippers close and open in keyposes of their own, at rest: a planner's
        # trajectory interpolates the finger width, which would close them mid-approach.
        # Pre-grasps stay > CONTACT_MARGIN from objects so their moves avoid collisions.
        kb = KeyposeBuilder(scene)
        kb.add(offset(handle, dz=0.1))
        kb.add(handle)
        kb.add(None, None, left_open=False)
        for pose in arc:  # short chords of the hinge's circle: the attached door follows
            kb.add(pose)
        kb.add(None, None, left_open=True)
        kb.add(offset(arc[-1], dz=0.1), offset(grasp_r, dx=-0.14))
        kb.add(None, grasp_r)
        kb.add(None, None, right_open=False)
        kb.add(None, offset(place_r, dx=-0.16))  # lifted in front of the opening
        kb.add(None, place_r)
        kb.add(None, offset(place_r, dz=-lift + 0.004))
        kb.add(None, None, right_open=True)
        kb.add(None, offset(place_r, dx=-0.16, dz=0.02))
        return kb.keyposes
