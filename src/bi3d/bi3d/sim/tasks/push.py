"""Pushing tasks: push_box (both arms push a heavy box), push_buttons (articulated)."""

from __future__ import annotations

import numpy as np

from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import COLOURS, TABLE_Z, KeyposeBuilder, Task, offset, top_down
from bi3d.types import BimanualKeyposeData


class PushBox(Task):
    """Push a large box with both hands into a target area in front of it."""

    name = "push_box"
    targets = (("red", 0.0), ("green", 0.12), ("blue", -0.12))  # colour, target y
    num_variations = len(targets)
    size = (0.16, 0.34, 0.1)
    push_distance = 0.2
    tolerance = 0.05

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.targets[variation][0]
        return [f"push the box to the {c} area", f"push the box onto the {c} target",
                f"use both arms to push the box to the {c} zone"]

    def build(self, scene: BimanualScene) -> None:
        c, ty = self.targets[self.variation]
        x = 0.42 + self.jitter(0.03)
        y = ty + self.jitter(0.03)
        self.target = np.array([x + self.push_distance + self.jitter(0.02), y])
        scene.add_body(BodySpec("target", [Link("base", [Prim(
            "box", (0.2, 0.36, 0.002), rgba=COLOURS[c], collide=False)], mass=0.0)],
            (*self.target, TABLE_Z + 0.001), fixed_base=True, graspable=False))
        scene.add_body(BodySpec("box", [Link("base", [Prim(
            "box", self.size, rgba=(0.6, 0.45, 0.3, 1))], mass=1.0)],
            (x, y, TABLE_Z + self.size[2] / 2), friction=0.4, graspable=False))

    def success(self, scene: BimanualScene) -> bool:
        p = scene.body_pose("box").position
        return bool(np.linalg.norm(p[:2] - self.target) < self.tolerance)

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        p = scene.body_pose("box").position
        push = self.target[0] - p[0]
        x = p[0] - self.size[0] / 2 - 0.015
        z = TABLE_Z + 0.04
        # yaw 0 keeps the hands' narrow side towards the box; 22 cm apart they clear each other.
        left = top_down((x, p[1] + 0.11, z))
        right = top_down((x, p[1] - 0.11, z))
        kb = KeyposeBuilder(scene)
        kb.add(offset(left, dx=-0.04, dz=0.15), offset(right, dx=-0.04, dz=0.15), False, False)
        kb.add(offset(left, dx=-0.04), offset(right, dx=-0.04))
        kb.add(offset(left, dx=push), offset(right, dx=push))
        kb.add(offset(left, dx=push - 0.05, dz=0.1), offset(right, dx=push - 0.05, dz=0.1))
        return kb.keyposes


class PushButtons(Task):
    """Press two of three buttons (prismatic, latching) at once, one per hand."""

    name = "push_buttons"
    colours = ("red", "green", "blue")
    pairs = ((0, 1), (0, 2), (1, 2))
    num_variations = len(pairs)
    travel = 0.015
    cap_h = 0.02
    panel_h = 0.03

    def instruction_templates(self, variation: int) -> list[str]:
        a, b = (self.colours[i] for i in self.pairs[variation])
        return [f"push the {a} and the {b} button", f"press the {a} and {b} buttons",
                f"push down the {b} button and the {a} button"]

    def build(self, scene: BimanualScene) -> None:
        order = self.rng.permutation(3)
        self.button_y = {self.colours[c]: float(y) for c, y in
                         zip(order, (-0.16, 0.0, 0.16), strict=True)}
        x = 0.52 + self.jitter(0.04)
        y0 = self.jitter(0.04)
        panel = Link("base", [Prim("box", (0.12, 0.46, self.panel_h),
                                   rgba=(0.3, 0.3, 0.32, 1))], mass=1.0)
        links = [panel]
        for c in self.colours:
            links.append(Link(f"button_{c}", [Prim("cylinder", (self.cap_h, 0.025),
                                                  rgba=COLOURS[c])], mass=0.02,
                              parent="base", joint="prismatic",
                              origin_xyz=(0, self.button_y[c],
                                          self.panel_h / 2 + self.cap_h / 2),
                              axis=(0, 0, 1), limits=(-self.travel, 0.0)))
        self.origin = np.array([x, y0, TABLE_Z + self.panel_h / 2])
        # 3 N of joint friction: buttons stay where they are pushed (latching).
        scene.add_body(BodySpec("buttons", links, tuple(self.origin), fixed_base=True,
                                graspable=False, passive_joint_force=3.0))

    def pressed(self, scene: BimanualScene, colour: str) -> bool:
        return scene.joint_position("buttons", f"button_{colour}") < -0.6 * self.travel

    def success(self, scene: BimanualScene) -> bool:
        want = {self.colours[i] for i in self.pairs[self.variation]}
        return all(self.pressed(scene, c) == (c in want) for c in self.colours)

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        a, b = (self.colours[i] for i in self.pairs[self.variation])
        ya, yb = self.button_y[a], self.button_y[b]
        # The arm on each side takes the button on its side.
        yl, yr = (ya, yb) if ya > yb else (yb, ya)
        top = self.origin[2] + self.panel_h / 2 + self.cap_h
        x, y0 = self.origin[0], self.origin[1]
        # yaw 90 deg turns the hands' narrow side along y, so neighbouring buttons fit.
        left = top_down((x, y0 + yl, top - self.travel + 0.002), yaw=np.pi / 2)
        right = top_down((x, y0 + yr, top - self.travel + 0.002), yaw=np.pi / 2)
        kb = KeyposeBuilder(scene)
        kb.add(offset(left, dz=0.1), offset(right, dz=0.1), False, False)
        kb.add(left, right)
        kb.add(offset(left, dz=0.12), offset(right, dz=0.12))
        return kb.keyposes
