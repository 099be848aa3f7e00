"""take_tray_out_of_oven: the left hand swings the oven door open, the right takes the tray out.

The oven is a fixed open-fronted box whose front faces the robots (its local -x) with a
door hinged about z at its front-left (+y) edge, as the fridge's door (a side-hinged door
instead of PerAct2's drop-down one: a top-down hand follows a yaw arc, while a drop-down
door would turn the hand through 90 degrees of pitch near the arms' bases). Inside, a tray
rests on a rack; a tab standing on its front edge is what the right hand grasps from the
front, fingers closing horizontally, so the hand stays in front of the opening.

Randomisation (PerAct2's ``base_rotation_bounds`` for this task: +-45 degrees): the oven's
base is placed with ``sample_placement`` over the benchmark workspace minus its footprint
and turned about z by U(-45, 45) degrees. The oven's footprint circle (r = 0.18 m, the
base with its closed door at any yaw) is larger than half the workspace's x extent, so its
centre stays on the workspace's x midline (0.475 m) and y spans +-0.07 m; that is the
contract's rule for a large base, not a range chosen here. Placements whose door arc or
tray pull leave an arm's reach are rejected by ``Task.reset``: over train seeds 0..99, 25
of 125 draws, 17 of them turned beyond +30 degrees (the front towards the right arm) and 8
below -38 degrees left of centre; the accepted yaws still cover -45..+45 degrees (8 of 100
in 30..45, 10 in -45..-30).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from bi3d.sim.bodies import BodySpec, Link, Prim
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import TABLE_Z, KeyposeBuilder, Task, offset, side_grasp, top_down
from bi3d.sim.tasks.furniture import hinged_door, open_box, swing_door_open
from bi3d.sim.workspace import Placement, sample_placement
from bi3d.types import BimanualKeyposeData, Pose

STEEL = (0.7, 0.7, 0.72, 1.0)
GLASS = (0.2, 0.22, 0.25, 1.0)
GREY = (0.25, 0.25, 0.28, 1.0)
TRAY = (0.55, 0.3, 0.2, 1.0)
WALL = 0.015  # m, oven walls and door
YAW_BOUND = np.radians(45.0)  # PerAct2 base_rotation_bounds of take_tray_out_of_oven


class TakeTrayOutOfOven(Task):
    name = "take_tray_out_of_oven"
    # One variation, as in PerAct2: the instruction names the only tray.
    num_variations = 1
    depth, width, height = 0.22, 0.26, 0.26  # oven outer extents x, y, z
    rack_z = 0.08  # rack top above the oven's base
    tray_x, tray_y, tray_t = 0.13, 0.15, 0.008  # tray plate extents, thickness
    # The tray sits off-centre, away from the door's side: the right hand (0.2 m wide along
    # its finger axis) then keeps clear of the open door panel while it pulls the tray out.
    tray_off_y = -0.03
    tab = (0.02, 0.012, 0.03)  # the grasp tab on the tray's front edge (x, y, z)
    tray_gap = 0.02  # tray front (tab front) behind the door's inner face
    standoff = 0.08  # handle bar centre in front of the door's outer face
    handle_in = 0.06  # handle bar centre from the door's free edge
    handle_down = 0.016  # handle bar centre below the door's top
    open_angles = np.radians([22.0, 45.0, 67.0, 88.0, 98.0])  # door keyposes along the arc
    pull = 0.22  # m the tray is drawn out towards the robots
    lift = 0.1  # m it is then raised
    templates: ClassVar[list[str]] = ["take the tray out of the oven",
                                      "open the oven and take out the tray",
                                      "remove the tray from the oven"]

    def instruction_templates(self, variation: int) -> list[str]:
        return list(self.templates)

    # ---------------------------------------------------------------------- building
    def build(self, scene: BimanualScene) -> None:
        d, w, h, t = self.depth, self.width, self.height, WALL
        # Oven frame: centre of its footprint on the table, x towards the back.
        box = [*open_box(d, w, h, t, STEEL),
               Prim("box", (d - 2 * t, w - 2 * t, 0.006), (0, 0, self.rack_z - 0.003),
                    rgba=GREY)]  # the rack the tray rests on
        door = hinged_door(w, h, t, self.standoff, self.handle_in, self.handle_down, GLASS, GREY)
        half = (d / 2 + t, w / 2)
        self.base: Placement = sample_placement(self.rng, half, YAW_BOUND)
        self.quat = Rotation.from_euler("z", self.base.yaw).as_quat()
        self.hinge_local = np.array([-d / 2 - t, w / 2])
        scene.add_body(BodySpec(
            "oven", [Link("base", box, mass=10.0),
                     Link("door", door, mass=0.5, parent="base", joint="revolute",
                          origin_xyz=(-d / 2 - t, w / 2, 0.0), axis=(0, 0, 1),
                          limits=(-2.1, 0.0))],
            (*self.base.xy, TABLE_Z + 0.001), tuple(self.quat), fixed_base=True,
            attach_on_grasp=True, passive_joint_force=1.0))
        tx, ty, tt = self.tray_x, self.tray_y, self.tray_t
        kx, ky, kz = self.tab
        tray = [Prim("box", (tx, ty, tt), rgba=TRAY)]
        for sy in (1, -1):  # low rims along the sides
            tray.append(Prim("box", (tx, 0.008, 0.015), (0, sy * (ty / 2 - 0.004), 0.0075),
                             rgba=TRAY))
        tray.append(Prim("box", (kx, ky, kz), (-tx / 2 - kx / 2, 0, kz / 2), rgba=GREY))
        # Tray centre in the oven frame: its tab's front tray_gap behind the door's inside.
        self.tray_local_x = -d / 2 + self.tray_gap + kx + tx / 2
        self.tray_z0 = TABLE_Z + 0.001 + self.rack_z + tt / 2 + 0.001
        pos = self.base.to_world((self.tray_local_x, self.tray_off_y))
        # Weld fallback (attach_on_grasp) for the tray as for the door: pinched at its front
        # tab, the tray's weight twists it about the fingers' closing axis, which only the
        # pads' torsional friction resists; with friction alone it slipped out during the
        # lift (train seed 8). The door's handle is welded as the fridge's is.
        scene.add_body(BodySpec("tray", [Link("base", tray, mass=0.3)],
                                (*pos, self.tray_z0), tuple(self.quat), attach_on_grasp=True))

    # ----------------------------------------------------------------------- state
    def local(self, xy: np.ndarray) -> np.ndarray:
        """A world point (x, y) in the oven's frame."""
        c, s = np.cos(self.base.yaw), np.sin(self.base.yaw)
        dx, dy = float(xy[0]) - self.base.x, float(xy[1]) - self.base.y
        return np.array([c * dx + s * dy, -s * dx + c * dy])

    def door_angle(self, scene: BimanualScene) -> float:
        """How far the door is open (rad, 0 closed)."""
        return -scene.joint_position("oven", "door")

    def tray_out(self, scene: BimanualScene) -> bool:
        """The whole tray (tab included) in front of the oven's opening."""
        p = scene.body_pose("tray").position
        back = self.local(p[:2])[0] + self.tray_x / 2  # the tray's rear edge
        return bool(back < -self.depth / 2 - WALL)

    def tray_lifted(self, scene: BimanualScene) -> bool:
        """Held up: at least 3 cm above the rack and level within 25 degrees."""
        p = scene.body_pose("tray")
        x, y, _z, _w = p.orientation_xyzw
        level = 1 - 2 * (x * x + y * y) > np.cos(np.radians(25))
        return bool(p.position[2] > self.tray_z0 + 0.03 and level)

    def success(self, scene: BimanualScene) -> bool:
        return self.tray_out(scene) and self.tray_lifted(scene)

    # ----------------------------------------------------------------------- expert
    def handle_pose(self, angle: float) -> Pose:
        """Left TCP on the handle bar with the door open by ``angle`` (rad)."""
        c, s = np.cos(angle), np.sin(angle)
        a, b = self.standoff, self.width - self.handle_in
        # Handle at (-a, -b) in the closed door frame, rotated by -angle about z.
        xy = self.base.to_world(self.hinge_local + np.array([-a * c - b * s, a * s - b * c]))
        z = TABLE_Z + 0.001 + self.height - self.handle_down
        return top_down((*xy, z), yaw=np.pi / 2 - angle + self.base.yaw)

    def tray_grasp(self, local_x: float, dz: float = 0.0) -> Pose:
        """Right TCP on the tray's tab with the tray centre at ``local_x`` (oven frame)."""
        kx, _, kz = self.tab
        gx = local_x - self.tray_x / 2 - kx / 2
        xy = self.base.to_world((gx, self.tray_off_y))
        c, s = np.cos(self.base.yaw), np.sin(self.base.yaw)
        z = self.tray_z0 + self.tray_t / 2 + kz * 0.55 + dz
        return side_grasp((*xy, z), approach=(c, s, 0.0), finger_axis=(-s, c, 0.0))

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        handle = self.handle_pose(0.0)
        arc = [self.handle_pose(float(a)) for a in self.open_angles]
        grasp = self.tray_grasp(self.tray_local_x)
        c, s = np.cos(self.base.yaw), np.sin(self.base.yaw)
        out = (-c * self.pull, -s * self.pull)  # world shift towards the front
        pre = offset(grasp, dx=-0.12 * c, dy=-0.12 * s)
        pulled = offset(grasp, dx=out[0], dy=out[1], dz=0.012)
        # Grippers close and open in keyposes of their own, at rest (see fridge.py).
        kb = KeyposeBuilder(scene)
        swing_door_open(kb, handle, arc)
        kb.add(offset(arc[-1], dz=0.1), pre)
        kb.add(None, grasp)
        kb.add(None, None, right_open=False)
        kb.add(None, offset(grasp, dz=0.012))  # off the rack before it slides
        kb.add(None, pulled)
        kb.add(None, offset(pulled, dz=self.lift))
        return kb.keyposes
