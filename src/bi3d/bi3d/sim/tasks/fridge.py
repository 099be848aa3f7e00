"""put_bottle_in_fridge: the left hand swings a fridge door open, the right puts a bottle in.

The fridge is a fixed open-fronted box facing the robots (-x) with a door hinged about z
at its front-left (+y) edge; the door's handle bar sits near its free edge.

Randomisation (PerAct2's static task: objects sampled in boundaries): the fridge, unturned,
uniformly over the workspace with its whole footprint (0.24 x 0.28 m, door closed) inside:
centre x 0.435..0.53, y -0.11..0.11 m; the bottle
uniformly in a ``BOTTLE_STRIP`` m wide strip along the fridge's right (-y) side, the
right hand's side, from the workspace's front edge to ``BESIDE_FRONT`` behind the fridge's
front face, at least ``MIN_BASE_DISTANCE`` from the
right arm's base, turned by +-180 deg. The strip reaches past the workspace's -y edge where
the fridge stands right of centre (the right arm's side); ``Task.reset`` rejects
placements out of reach.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bi3d.robot import ARM_BASE_POSITIONS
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
from bi3d.sim.tasks.furniture import hinged_door, open_box, swing_door_open
from bi3d.sim.workspace import WORKSPACE_X, WORKSPACE_Y
from bi3d.types import BimanualKeyposeData, Pose

WHITE = (0.92, 0.92, 0.9, 1.0)
DOOR = (0.78, 0.84, 0.9, 1.0)
GREY = (0.25, 0.25, 0.28, 1.0)
WALL = 0.015  # m, fridge walls and door
BOTTLE_R, BOTTLE_H, NECK_H = 0.025, 0.11, 0.04  # body radius and height, neck height
GRASP_H = 0.07  # m above the bottle's base where the fingers close
BOTTLE_STRIP = 0.15  # m, width of the strip beside the fridge the bottle is sampled in
# m from the fridge's side wall to the bottle's axis at least: the right hand, 0.2 m wide
# along its fingers' axis (y here), must pass beside the wall to close on the bottle.
BOTTLE_CLEARANCE = 0.12
# m behind the fridge's front face the bottle may stand at most. Farther back, carrying it
# out past the front needs a long pull back towards the right arm's base, which the
# straight-line expert motion cannot follow there (train seeds 4 of v4, 10 of v0).
BESIDE_FRONT = 0.05
# m (xy) from the right arm's base to the bottle at least: nearer, the horizontal approach
# (its pre-grasp 0.14 m short of the bottle) folds the arm against the table; its IK
# solves, but the arm does not get there (train seed 3 of variation 3).
MIN_BASE_DISTANCE = 0.42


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
        box = [*open_box(d, w, h, t, WHITE),
               Prim("box", (d - 2 * t, w - 2 * t, 0.006), (0, 0, h * 0.55), rgba=GREY,
                    collide=False)]  # shelf line, visual only
        # Door frame at the hinge (outer front-left corner); the door spans -y from it. The
        # handle is a horizontal bar near the top, far enough out that a top-down hand
        # closing across it keeps its inner finger off the door and its palm above the top.
        door = hinged_door(w, h, t, self.standoff, self.handle_in, self.handle_down, DOOR, GREY)
        self.fridge_xy, bottle_xy = self._sample_layout()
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
        pos = (*bottle_xy, TABLE_Z + BOTTLE_H / 2)
        orn = Rotation.from_euler("z", self.rng.uniform(-np.pi, np.pi)).as_quat()
        scene.add_body(BodySpec(self.bottle, [Link("base", bottle, mass=0.15)], pos,
                                tuple(orn), attach_on_grasp=True))

    def _sample_layout(self, max_tries: int = 1000) -> tuple[np.ndarray, np.ndarray]:
        """Fridge centre and bottle (x, y): the fridge uniform with its footprint inside the
        workspace, the bottle uniform in the strip beside it, less the part nearer than
        MIN_BASE_DISTANCE to the right arm's base (a fridge whose strip has no such part is
        drawn again)."""
        d, w, t = self.depth, self.width, WALL
        base = np.asarray(ARM_BASE_POSITIONS["right"][:2])
        for _ in range(max_tries):
            # Unturned, so its footprint's own half extents are the margin
            # (sample_placement keeps the circle any yaw needs: it would pin x to a value).
            fridge = np.array([
                self.rng.uniform(WORKSPACE_X[0] + d / 2 + t, WORKSPACE_X[1] - d / 2),
                self.rng.uniform(WORKSPACE_Y[0] + w / 2, WORKSPACE_Y[1] - w / 2)])
            y_max = fridge[1] - w / 2 - BOTTLE_CLEARANCE
            x_max = fridge[0] - d / 2 + BESIDE_FRONT
            for _ in range(20):
                xy = np.array([self.rng.uniform(WORKSPACE_X[0] + BOTTLE_R, x_max),
                               self.rng.uniform(y_max - BOTTLE_STRIP, y_max)])
                if np.linalg.norm(xy - base) >= MIN_BASE_DISTANCE:
                    return fridge, xy
        raise RuntimeError("no fridge and bottle layout found")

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

    min_open = np.radians(45)  # the door counts as open past this angle

    def success(self, scene: BimanualScene) -> bool:
        return bool(self.bottle_inside(scene) and self.door_angle(scene) > self.min_open
                    and not scene.holding(1, self.bottle))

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
        swing_door_open(kb, handle, arc)
        kb.add(offset(arc[-1], dz=0.1), offset(grasp_r, dx=-0.14))
        kb.add(None, grasp_r)
        kb.add(None, None, right_open=False)
        # Lifted and back to in front of the fridge's front before going sideways: the
        # bottle may stand beside the fridge's back half, behind its right wall's front.
        # A bottle beside the fridge's front is first drawn back (lifted, at its own y)
        # until it clears the front face, so it does not catch the right wall's corner.
        clear_x = self.hinge[0] - 0.035
        if grasp_r.position[0] > clear_x:
            kb.add(None, Pose(np.array([clear_x, grasp_r.position[1], place_r.position[2]]),
                              grasp_r.orientation_xyzw))
        kb.add(None, offset(place_r, dx=-0.16))  # lifted in front of the opening
        kb.add(None, place_r)
        kb.add(None, offset(place_r, dz=-lift + 0.004))
        kb.add(None, None, right_open=True)
        kb.add(None, offset(place_r, dx=-0.16, dz=0.02))
        return kb.keyposes
