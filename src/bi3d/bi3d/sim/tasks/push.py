"""Pushing tasks: push_box (both arms push a heavy box), push_buttons (articulated).

Randomisation follows PerAct2 (its RLBench fork): push_box is a non-static task whose base
(the box, with its target area and a distractor area in front of it) is placed uniformly on
the workspace and turned about z by +-10 deg; push_buttons is static: its three buttons are
sampled inside the workspace at least 10 cm apart, and the variation picks their colours
(3 of 18) and which two the instruction names.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import COLOURS, TABLE_Z, KeyposeBuilder, Task, offset, top_down
from bi3d.sim.workspace import Placement, sample_placement, sample_separated
from bi3d.types import BimanualKeyposeData


def _yaw(orientation_xyzw: np.ndarray) -> float:
    """Rotation about world z (rad) of an orientation that stays roughly upright."""
    return float(Rotation.from_quat(orientation_xyzw).as_euler("ZYX")[0])


class PushBox(Task):
    """Push a large box with both hands into the named one of two areas ahead of it.

    The box's centre is sampled over the whole workspace (0.35 m x 0.5 m) with yaw in
    +-10 deg (PerAct2's ``base_rotation_bounds``). Two coloured areas lie ahead of it along
    the box's own x axis, one ``push_distances[0]`` and one ``push_distances[1]`` away;
    the variation names the target's colour, and which of the two it is (near or far) and
    the other area's colour are drawn per episode, so only the instruction tells how far
    to push (PerAct2's push_box has one area; the second is this suite's distractor).

    The box's footprint is not kept inside the workspace: at 0.16 m x 0.34 m (0.19 m
    radius) it would fit only on x = 0.475 m and y within +-6 cm, so the range is the
    workspace itself and placements whose pushes the arms cannot reach are rejected on IK
    by ``Task.reset``. Both pushes are checked (``reach_keyposes``) whichever area is the
    target, so where the box stands says nothing about which one the instruction names:
    the far push ends the hands 0.16 m beyond the box's start, so box centres past
    x ~ 0.5 m are rejected (docs/results/benchmark.md gives the accepted range).
    """

    name = "push_box"
    targets = ("red", "green", "blue")  # the target area's colour, named by the instruction
    num_variations = len(targets)
    size = (0.16, 0.34, 0.1)
    area = (0.11, 0.36)  # each area's extents (m) along the box's x and y
    yaw_bound = np.deg2rad(10.0)
    push_distances = (0.12, 0.25)  # m from the box's start to the near and far area
    tolerance = 0.045  # < half the areas' spacing: a box in one area is never in the other
    hand_spread = 0.11  # m from the box's midline to each hand: 22 cm apart they clear

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.targets[variation]
        return [f"push the box to the {c} area", f"push the box onto the {c} target",
                f"use both arms to push the box to the {c} zone"]

    def build(self, scene: BimanualScene) -> None:
        c = self.targets[self.variation]
        # A point base: the box's centre takes the whole workspace (see the class doc).
        self.placement: Placement = sample_placement(self.rng, (0.0, 0.0), self.yaw_bound)
        yaw = self.placement.yaw
        others = [t for t in self.targets if t != c]
        self.distractor_colour = others[int(self.rng.integers(len(others)))]
        self.target_is_far = bool(self.rng.integers(2))
        near, far = (self.placement.to_world((d, 0.0)) for d in self.push_distances)
        self.target, self.distractor = (far, near) if self.target_is_far else (near, far)
        quat = tuple(Rotation.from_euler("z", yaw).as_quat())
        for body, colour, xy in (("target", c, self.target),
                                 ("distractor_area", self.distractor_colour, self.distractor)):
            scene.add_body(BodySpec(body, [Link("base", [Prim(
                "box", (*self.area, 0.002), rgba=COLOURS[colour], collide=False)], mass=0.0)],
                (*xy, TABLE_Z + 0.001), quat, fixed_base=True, graspable=False))
        scene.add_body(BodySpec("box", [Link("base", [Prim(
            "box", self.size, rgba=(0.6, 0.45, 0.3, 1))], mass=1.0)],
            (*self.placement.xy, TABLE_Z + self.size[2] / 2), quat, friction=0.4,
            graspable=False))

    def reach_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        """The pushes to both areas: the target's may not give away which one it is."""
        return [*self._pushes_to(scene, self.target), *self._pushes_to(scene, self.distractor)]

    def success(self, scene: BimanualScene) -> bool:
        p = scene.body_pose("box").position
        return bool(np.linalg.norm(p[:2] - self.target) < self.tolerance)

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        return self._pushes_to(scene, self.target)

    def _pushes_to(self, scene: BimanualScene, goal: np.ndarray) -> list[BimanualKeyposeData]:
        """Both hands' keyposes that push the box from where it stands to ``goal`` (x, y)."""
        pose = scene.body_pose("box")
        p, yaw = pose.position, _yaw(pose.orientation_xyzw)
        axis = np.array([np.cos(yaw), np.sin(yaw)])  # the box's own x: the push direction
        side = np.array([-axis[1], axis[0]])
        # Push the rest of the way to the goal along the box's axis (the box may have
        # settled a little off where it was placed).
        push = float((goal - p[:2]) @ axis)
        back = p[:2] - (self.size[0] / 2 + 0.015) * axis
        z = TABLE_Z + 0.04
        # The hand's yaw follows the box, so its narrow side faces the box's back face.
        left = top_down((*(back + self.hand_spread * side), z), yaw=yaw)
        right = top_down((*(back - self.hand_spread * side), z), yaw=yaw)

        def along(pose_, d: float, dz: float = 0.0):
            return offset(pose_, dx=d * axis[0], dy=d * axis[1], dz=dz)

        kb = KeyposeBuilder(scene)
        kb.add(along(left, -0.04, 0.15), along(right, -0.04, 0.15), False, False)
        kb.add(along(left, -0.04), along(right, -0.04))
        kb.add(along(left, push), along(right, push))
        kb.add(along(left, push - 0.05, 0.1), along(right, push - 0.05, 0.1))
        return kb.keyposes


# PerAct2's push-button colours (its dual_push_buttons list: RLBench's colours less red,
# which its buttons light up in, and lime); rgb as there, alpha 1.
BUTTON_COLOURS: dict[str, tuple[float, float, float, float]] = {
    "maroon": (0.5, 0.0, 0.0, 1.0), "green": (0.0, 0.5, 0.0, 1.0),
    "blue": (0.0, 0.0, 1.0, 1.0), "navy": (0.0, 0.0, 0.5, 1.0),
    "yellow": (1.0, 1.0, 0.0, 1.0), "cyan": (0.0, 1.0, 1.0, 1.0),
    "magenta": (1.0, 0.0, 1.0, 1.0), "silver": (0.75, 0.75, 0.75, 1.0),
    "gray": (0.5, 0.5, 0.5, 1.0), "orange": (1.0, 0.5, 0.0, 1.0),
    "olive": (0.5, 0.5, 0.0, 1.0), "purple": (0.5, 0.0, 0.5, 1.0),
    "teal": (0.0, 0.5, 0.5, 1.0), "azure": (0.0, 0.5, 1.0, 1.0),
    "violet": (0.5, 0.0, 1.0, 1.0), "rose": (1.0, 0.0, 0.5, 1.0),
    "black": (0.0, 0.0, 0.0, 1.0), "white": (1.0, 1.0, 1.0, 1.0),
}

# The colour combinations (three buttons' colours), fixed so variations mean the same thing
# in every release. Every colour appears in the seen ones; the last ones are held out
# (``PushButtons.unseen_variations``): seen colours, never in these combinations.
BUTTON_TRIPLES: tuple[tuple[str, str, str], ...] = (
    ("maroon", "green", "blue"), ("navy", "yellow", "cyan"),
    ("magenta", "silver", "gray"), ("orange", "olive", "purple"),
    ("teal", "azure", "violet"), ("rose", "black", "white"),
    ("maroon", "magenta", "teal"), ("green", "silver", "azure"),
    ("blue", "gray", "violet"), ("navy", "orange", "rose"),
    ("yellow", "olive", "black"), ("cyan", "purple", "white"),
    ("maroon", "yellow", "gray"), ("green", "cyan", "orange"),
    ("blue", "olive", "rose"), ("navy", "purple", "black"),
    # held out
    ("maroon", "orange", "azure"), ("blue", "silver", "white"),
    ("yellow", "teal", "rose"), ("magenta", "navy", "violet"),
)
NUM_UNSEEN_TRIPLES = 4


class PushButtons(Task):
    """Press the two named buttons of three at once, one per hand; the third is a
    distractor of another colour, so only the instruction tells which two.

    Variation ``v`` takes colour combination ``BUTTON_TRIPLES[v // 3]`` and leaves its
    ``v % 3``-th colour unnamed: each combination appears with all three named pairs, so
    the scene alone never decides the goal. Buttons (latching, prismatic) are placed
    uniformly in the workspace (0.35 m x 0.5 m, each button whole inside it) at least
    10 cm apart (PerAct2's spawn boundary with ``min_distance=0.1``), without rotation.
    """

    name = "push_buttons"
    triples = BUTTON_TRIPLES
    num_variations = 3 * len(BUTTON_TRIPLES)
    unseen_variations: ClassVar[tuple[int, ...]] = tuple(
        range(3 * (len(BUTTON_TRIPLES) - NUM_UNSEEN_TRIPLES), 3 * len(BUTTON_TRIPLES)))
    min_distance = 0.1
    base_size = (0.07, 0.07, 0.03)
    travel = 0.015
    cap_h = 0.02
    cap_r = 0.025

    @classmethod
    def colours_of(cls, variation: int) -> tuple[str, str, str]:
        """The buttons' colours in ``variation``."""
        return cls.triples[variation // 3]

    @classmethod
    def named(cls, variation: int) -> tuple[str, str]:
        """The two colours the instruction of ``variation`` names (to press)."""
        triple = cls.colours_of(variation)
        skip = variation % 3
        a, b = (c for i, c in enumerate(triple) if i != skip)
        return a, b

    def instruction_templates(self, variation: int) -> list[str]:
        a, b = self.named(variation)
        return [f"push the {a} and the {b} button", f"press the {a} and {b} buttons",
                f"push down the {b} button and the {a} button"]

    def build(self, scene: BimanualScene) -> None:
        colours = self.colours_of(self.variation)
        points = sample_separated(self.rng, len(colours), self.min_distance,
                                  margin=float(np.hypot(*self.base_size[:2]) / 2))
        self.button_xy = {c: p for c, p in zip(colours, points, strict=True)}
        self.top_z = TABLE_Z + self.base_size[2] + self.cap_h  # cap top when up
        for c in colours:
            rgba = BUTTON_COLOURS[c]
            base = Link("base", [Prim("box", self.base_size, rgba=rgba)], mass=0.2)
            cap = Link("cap", [Prim("cylinder", (self.cap_h, self.cap_r), rgba=rgba)],
                       mass=0.02, parent="base", joint="prismatic",
                       origin_xyz=(0, 0, self.base_size[2] / 2 + self.cap_h / 2),
                       axis=(0, 0, 1), limits=(-self.travel, 0.0))
            # 3 N of joint friction: a button stays where it is pushed (latching).
            scene.add_body(BodySpec(f"button_{c}", [base, cap],
                                    (*self.button_xy[c], TABLE_Z + self.base_size[2] / 2),
                                    fixed_base=True, graspable=False, passive_joint_force=3.0))

    def pressed(self, scene: BimanualScene, colour: str) -> bool:
        return scene.joint_position(f"button_{colour}", "cap") < -0.6 * self.travel

    def success(self, scene: BimanualScene) -> bool:
        want = set(self.named(self.variation))
        return all(self.pressed(scene, c) == (c in want)
                   for c in self.colours_of(self.variation))

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        a, b = (self.button_xy[c] for c in self.named(self.variation))
        # The arm on each side takes the button on its side (left: larger y).
        pl, pr = (a, b) if a[1] > b[1] else (b, a)
        d = pl - pr
        # The hands' narrow side along the line between the two buttons, so they fit side
        # by side 10 cm apart; yaw folded into (-90, 90] deg (the hand is symmetric).
        yaw = float(np.arctan2(d[1], d[0]))
        if yaw > np.pi / 2:
            yaw -= np.pi
        z = self.top_z - self.travel + 0.002
        left = top_down((*pl, z), yaw=yaw)
        right = top_down((*pr, z), yaw=yaw)
        kb = KeyposeBuilder(scene)
        if abs(d[1]) >= abs(d[0]):
            # Side by side: both hands press at once.
            kb.add(offset(left, dz=0.1), offset(right, dz=0.1), False, False)
            kb.add(left, right)
            kb.add(offset(left, dz=0.12), offset(right, dz=0.12))
            return kb.keyposes
        # One button behind the other (seen on train seeds: the arm reaching the far one
        # runs into the hand on the near one): the left presses first and goes back home
        # before the right reaches in; the buttons latch, so the order does not matter.
        home_left, _ = scene.tcp_poses()
        kb.add(offset(left, dz=0.1), None, False, False)
        kb.add(left, None)
        kb.add(offset(left, dz=0.12), None)
        kb.add(home_left, offset(right, dz=0.1))
        kb.add(None, right)
        kb.add(None, offset(right, dz=0.12))
        return kb.keyposes
