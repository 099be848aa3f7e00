"""sweep_to_dustpan: the left hand sweeps five dirt pieces with a broom into a dustpan that
the right hand holds.

Layout along world y (the sweep runs from +y to -y, towards the right arm): the broom's head
lies on the table at the +y end with its handle bar raised towards +y; the dirt lies in a
spawn boundary in the middle; the dustpan, open towards +y, lies at the -y end with its
handle bar towards -y. The dustpan's floor is visual only (flush with the table, as a real
pan's lip is): pushed dirt slides in between its side walls and stops at its back wall.

Randomisation: sweep_to_dustpan is one of PerAct2's static tasks, whose objects are sampled
inside boundaries rather than a base placed and turned: the five dirt pieces are drawn
uniformly in a 0.10 m x 0.10 m boundary, at least 2.5 cm apart (``sample_separated``). The
boundary itself (with the tools around it) is placed uniformly over the benchmark workspace
so that the pan, dirt and broom head stay on it (the handles may reach past its edge):
centre x in [0.40, 0.55] m, y in [-0.08, 0.155] m, no yaw (PerAct2's task has none).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import TABLE_Z, KeyposeBuilder, Task, offset, top_down
from bi3d.sim.workspace import WORKSPACE_X, WORKSPACE_Y, sample_separated
from bi3d.types import BimanualKeyposeData

PAN = (0.2, 0.45, 0.75, 1.0)
PAN_FLOOR = (0.35, 0.6, 0.85, 1.0)
WOOD = (0.6, 0.42, 0.25, 1.0)
BRISTLE = (0.85, 0.75, 0.45, 1.0)
DIRT = (0.3, 0.22, 0.15, 1.0)
GREY = (0.25, 0.25, 0.28, 1.0)
NUM_DIRT = 5
DIRT_SIZE = 0.014  # m, cube edge
BAR = 0.014  # m, handle bar cross-section
BAR_Z = 0.045  # m, handle bar centre above the table


class SweepToDustpan(Task):
    name = "sweep_to_dustpan"
    # One variation, as in PerAct2: one broom, one pan, the same dirt.
    num_variations = 1
    # Dustpan (its frame: the middle of its opening line on the table).
    pan_width, pan_depth, wall_h, wall_t = 0.2, 0.09, 0.03, 0.01
    pan_handle = 0.1  # handle bar length behind the back wall
    # Broom head (bristle block, long along x) and its handle bar behind it (+y).
    head = (0.16, 0.025, 0.024)
    broom_handle = 0.12
    # The dirt boundary (half extents x, y) and its centre's offset from the pan opening.
    dirt_half = (0.05, 0.05)
    dirt_gap = 0.02  # boundary's -y edge behind the pan opening line, towards +y
    head_gap = 0.02  # head front from the boundary's +y edge
    sweep_in = 0.035  # head front goes this far past the opening line into the pan
    required = NUM_DIRT  # pieces that must end in the pan (all, as PerAct2)
    templates: ClassVar[list[str]] = ["sweep the dirt into the dustpan",
                                      "sweep dirt to the dustpan",
                                      "use the broom to brush the dirt into the dustpan"]

    def instruction_templates(self, variation: int) -> list[str]:
        return list(self.templates)

    # ---------------------------------------------------------------------- building
    def layout_ranges(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Ranges (m) of the dirt boundary's centre that keep pan, dirt and head on the
        workspace."""
        hx, hy = self.dirt_half
        reach_x = max(self.pan_width / 2, self.head[0] / 2, hx)
        below = hy + self.dirt_gap + self.pan_depth + self.wall_t  # centre to pan back wall
        above = hy + self.head_gap + self.head[1]  # centre to the head's back face
        return ((WORKSPACE_X[0] + reach_x, WORKSPACE_X[1] - reach_x),
                (WORKSPACE_Y[0] + below, WORKSPACE_Y[1] - above))

    def build(self, scene: BimanualScene) -> None:
        (x0, x1), (y0, y1) = self.layout_ranges()
        c = np.array([self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)])
        self.centre = c
        hx, hy = self.dirt_half
        # Dustpan: frame at the middle of its opening line; the pan extends to -y.
        self.pan_origin = np.array([c[0], c[1] - hy - self.dirt_gap])
        w, dp, h, t = self.pan_width, self.pan_depth, self.wall_h, self.wall_t
        pan = [Prim("box", (w, dp, 0.002), (0, -dp / 2, 0.001), rgba=PAN_FLOOR, collide=False),
               Prim("box", (w, t, h), (0, -dp - t / 2, h / 2), rgba=PAN)]  # back wall
        for sx in (1, -1):
            pan.append(Prim("box", (t, dp, h), (sx * (w / 2 - t / 2), -dp / 2, h / 2), rgba=PAN))
        L = self.pan_handle
        pan.append(Prim("box", (BAR, L, BAR), (0, -dp - t - L / 2, BAR_Z), rgba=GREY))
        pan.append(Prim("box", (BAR, BAR, BAR_Z - h), (0, -dp - t - BAR / 2, (BAR_Z + h) / 2),
                        rgba=GREY))  # the post that carries the bar over the wall
        # Broom and pan are held by friction alone (no weld): both fingers close across a
        # bar, and neither tool carries a load that twists it out of the hand.
        scene.add_body(BodySpec("dustpan", [Link("base", pan, mass=0.3)],
                                (*self.pan_origin, TABLE_Z + 0.0005)))
        # Broom: frame at the head's centre on the table.
        kx, ky, kz = self.head
        self.head_xy0 = np.array([c[0], c[1] + hy + self.head_gap + ky / 2])
        B = self.broom_handle
        broom = [Prim("box", (kx, ky, kz), (0, 0, kz / 2), rgba=BRISTLE),
                 Prim("box", (BAR, B, BAR), (0, ky / 2 + B / 2, BAR_Z), rgba=WOOD),
                 Prim("box", (BAR, BAR, BAR_Z - kz), (0, ky / 2 + BAR / 2, (BAR_Z + kz) / 2),
                      rgba=WOOD)]
        scene.add_body(BodySpec("broom", [Link("base", broom, mass=0.2)],
                                (*self.head_xy0, TABLE_Z + 0.0005)))
        self.dirt = [f"dirt{i}" for i in range(NUM_DIRT)]
        pts = sample_separated(self.rng, NUM_DIRT, 0.025, (c[0] - hx, c[0] + hx),
                               (c[1] - hy, c[1] + hy))
        for name, p in zip(self.dirt, pts, strict=True):
            scene.add_body(BodySpec(name, [Link("base", [Prim(
                "box", (DIRT_SIZE,) * 3, rgba=DIRT)], mass=0.01)],
                (p[0], p[1], TABLE_Z + DIRT_SIZE / 2), friction=0.5, graspable=False))

    # ----------------------------------------------------------------------- success
    def in_pan(self, scene: BimanualScene, name: str) -> bool:
        """A dirt piece between the pan's walls and down on its floor (not above it)."""
        p = scene.body_pose(name).position
        o = scene.body_pose("dustpan").position
        rel = p - o
        w, dp, t = self.pan_width, self.pan_depth, self.wall_t
        return bool(abs(rel[0]) < w / 2 - t and -dp < rel[1] < 0.0
                    and rel[2] < self.wall_h)

    def dirt_in_pan(self, scene: BimanualScene) -> int:
        return sum(self.in_pan(scene, n) for n in self.dirt)

    def pan_on_table(self, scene: BimanualScene) -> bool:
        """The dustpan flat on the table (dirt 'in' a lifted or tipped pan does not count)."""
        p = scene.body_pose("dustpan")
        x, y, _z, _w = p.orientation_xyzw
        level = 1 - 2 * (x * x + y * y) > np.cos(np.radians(10))
        return bool(level and p.position[2] < TABLE_Z + 0.01)

    def success(self, scene: BimanualScene) -> bool:
        return self.pan_on_table(scene) and self.dirt_in_pan(scene) >= self.required

    def report(self, scene: BimanualScene) -> str:
        return f"in_pan={self.dirt_in_pan(scene)} pan_on_table={self.pan_on_table(scene)}"

    # ----------------------------------------------------------------------- expert
    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        ky = self.head[1]
        hb = scene.body_pose("broom").position
        # yaw pi/2: fingers close along x, across the bars that run along y.
        broom_grip = top_down((hb[0], hb[1] + ky / 2 + 0.6 * self.broom_handle,
                               TABLE_Z + BAR_Z), yaw=np.pi / 2)
        po = scene.body_pose("dustpan").position
        dp, t = self.pan_depth, self.wall_t
        pan_grip = top_down((po[0], po[1] - dp - t - 0.6 * self.pan_handle,
                             TABLE_Z + BAR_Z), yaw=np.pi / 2)
        # Sweep: the head's front face from where it lies to sweep_in past the opening.
        travel = (hb[1] - ky / 2) - (po[1] - self.sweep_in)
        kb = KeyposeBuilder(scene)
        kb.add(offset(broom_grip, dz=0.1), offset(pan_grip, dz=0.1))
        kb.add(broom_grip, pan_grip)
        kb.add(None, None, left_open=False, right_open=False)
        lifted = offset(broom_grip, dz=0.003)  # bristles just off the table
        kb.add(lifted)
        kb.add(offset(lifted, dy=-travel / 2))
        kb.add(offset(lifted, dy=-travel))
        kb.add(offset(lifted, dy=-travel + 0.01, dz=0.08))  # broom up, the pan stays put
        return kb.keyposes
