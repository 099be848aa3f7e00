"""Hand-over tasks: the right hand picks an item, the left hand takes it over."""

from __future__ import annotations

import numpy as np

from bi3d.robot import TABLE_TOP_HEIGHT
from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import COLOURS, KeyposeBuilder, Task, offset, top_down
from bi3d.types import BimanualKeyposeData

STICK = (0.035, 0.22, 0.035)  # x, y, z extents: long along y so two hands fit on it
HANDOVER_POINT = np.array([0.5, 0.0, 0.9])
GRIP_OFFSET = 0.065  # each hand grasps this far from the item's centre along y


class _Handover(Task):
    colours: tuple[str, ...] = ()
    num_items = 1

    def build(self, scene: BimanualScene) -> None:
        target = self.colours[self.variation]
        others = [c for c in self.colours if c != target]
        self.rng.shuffle(others)
        colours = [target, *others[: self.num_items - 1]]
        slots = self.rng.permutation(self.num_items)
        self.item = f"item_{target}"
        for c, slot in zip(colours, slots, strict=True):
            x = 0.42 + 0.12 * slot + self.jitter(0.015)
            y = -0.2 + self.jitter(0.03)
            # Friction grasp: a light stick between 20 N fingers needs no constraint.
            scene.add_body(BodySpec(f"item_{c}", [Link("base", [Prim(
                "box", STICK, rgba=COLOURS[c])], mass=0.08)],
                (x, y, TABLE_TOP_HEIGHT + STICK[2] / 2), friction=1.2))

    def success(self, scene: BimanualScene) -> bool:
        z = scene.body_pose(self.item).position[2]
        return bool(scene.holding(0, self.item) and not any(scene.touching(1, self.item))
                    and z > TABLE_TOP_HEIGHT + 0.1)

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        p = scene.body_pose(self.item).position
        yaw = np.pi / 2  # fingers close across the stick (along x)
        grasp_r = top_down((p[0], p[1] - GRIP_OFFSET, p[2] + 0.005), yaw)
        held_r = top_down(HANDOVER_POINT - np.array([0, GRIP_OFFSET, 0]), yaw)
        # The stick stays at the right TCP's height, so the left grasps at that height.
        take_l = top_down(HANDOVER_POINT + np.array([0, GRIP_OFFSET, 0]), yaw)
        kb = KeyposeBuilder(scene)
        kb.add(None, offset(grasp_r, dz=0.1))
        kb.add(None, grasp_r, right_open=False)
        kb.add(None, offset(grasp_r, dz=0.12))
        kb.add(offset(take_l, dz=0.12), held_r)
        kb.add(take_l, None, left_open=False)
        kb.add(None, None, right_open=True)
        kb.add(None, offset(held_r, dy=-0.05, dz=0.1))
        return kb.keyposes


class HandoverItemEasy(_Handover):
    name = "handover_item_easy"
    colours = ("red", "green", "blue", "yellow", "purple")
    num_variations = len(colours)

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"hand over the {c} item", f"pass the {c} block to the left hand",
                f"give the {c} item from the right arm to the left arm"]


class HandoverItem(_Handover):
    """Like the easy version, but the item must be picked out of three."""

    name = "handover_item"
    colours = ("red", "green", "blue", "yellow", "purple")
    num_variations = len(colours)
    num_items = 3

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"hand over the {c} item", f"pick up the {c} item and pass it to the left arm",
                f"take the {c} block with the right hand and hand it to the left one"]
