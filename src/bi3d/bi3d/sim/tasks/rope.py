"""straighten_rope: both hands take the rope's ends and pull it straight.

The rope is a planar chain of box segments with revolute joints about z (joint friction
keeps its shape); each episode starts from a seeded random bend.

Placement (PerAct2: straighten_rope's base over the whole workspace, turned by the default
+-180 deg): the bent rope's centre (mean of its segment centres) uniform over the workspace
(0.35 x 0.5 m) and its heading in +-180 deg. The rope (0.45 m straight) is longer than
the workspace is deep, so its footprint is not kept inside (that would pin it to one
point); placements whose keyposes leave reach are rejected by ``Task.reset``.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from bi3d import robot
from bi3d.sim.bodies import BodySpec, Link, Prim, link_pose
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks.base import COLOURS, TABLE_Z, KeyposeBuilder, Task, offset, top_down
from bi3d.sim.workspace import sample_placement
from bi3d.types import BimanualKeyposeData, Pose

SEGMENTS = 10
SEG_LEN = 0.045
SEG_W, SEG_H = 0.02, 0.03


def _yaw(pose: Pose) -> float:
    x, y, z, w = pose.orientation_xyzw
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _wrap(angle: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _grasp_yaws(arm: int, grasp_xy: np.ndarray, pulled_xy: np.ndarray, seg_yaw: float,
                turn: float) -> tuple[float, float]:
    """Top-down yaws (grasp, pulled) of one hand taking a segment and turning it by ``turn``.

    Fingers close across the segment, and the gripper is symmetric, so the grasp yaw is
    seg_yaw + pi/2 up to pi; pick the one that keeps joint 7 inside its limits at both
    poses. Near top-down, q7 ~ q7_home - (yaw - q1) with the yaw as reached from home
    (within +-pi) and q1 the base's bearing to the hand.
    """
    base = np.asarray(robot.ARM_BASE_POSITIONS[robot.ARMS[arm]][:2])
    q7_home = float(robot.JOINT_HOME[6])

    def margin(yaw: float, xy: np.ndarray) -> float:
        q1 = float(np.arctan2(*(xy - base)[::-1]))
        q7 = q7_home - (yaw - q1)
        return min(q7 - robot.JOINT_LOWER[6], robot.JOINT_UPPER[6] - q7)

    best = None
    for k in (0, 1):
        g = _wrap(seg_yaw + np.pi / 2 + k * np.pi)
        m = min(margin(g, grasp_xy), margin(g + turn, pulled_xy))
        if best is None or m > best[0]:
            best = (m, g)
    g = best[1]  # type: ignore[index]
    return g, g + turn


FAR_REACH = 0.74  # m from the arm's base (xy) beyond which top-down grasps leave reach
LEAN = np.radians(20)


def _lean_back(arm: int, pose: Pose) -> Pose:
    """Tilt a far top-down grasp about its finger axis so the wrist comes back towards the
    base (a few cm of reach); pitching about the finger axis keeps both fingertips level."""
    base = np.asarray(robot.ARM_BASE_POSITIONS[robot.ARMS[arm]][:2])
    to_base = base - pose.position[:2]
    if np.linalg.norm(to_base) < FAR_REACH:
        return pose
    rot = Rotation.from_quat(pose.orientation_xyzw)
    m = rot.as_matrix()
    # Rotating about hand y by +a moves the wrist (at -z) along -x*sin(a): lean towards base.
    sign = 1.0 if m[:2, 0] @ to_base < 0 else -1.0
    lean = rot * Rotation.from_euler("y", sign * LEAN)
    return Pose(pose.position.copy(), lean.as_quat())


class StraightenRope(Task):
    name = "straighten_rope"
    colours = ("orange", "blue", "green", "red")
    num_variations = len(colours)
    span = (SEGMENTS - 1) * SEG_LEN  # distance of the end segments' centres when straight

    def instruction_templates(self, variation: int) -> list[str]:
        c = self.colours[variation]
        return [f"straighten the {c} rope", f"pull the {c} rope straight with both hands",
                f"grab both ends of the {c} rope and straighten it"]

    def build(self, scene: BimanualScene) -> None:
        rgba = COLOURS[self.colours[self.variation]]
        links = [Link("seg0", [Prim("box", (SEG_W, SEG_LEN, SEG_H), rgba=rgba)], mass=0.02)]
        for i in range(1, SEGMENTS):
            links.append(Link(f"seg{i}", [Prim("box", (SEG_W, SEG_LEN, SEG_H), rgba=rgba)],
                              mass=0.02, parent=f"seg{i - 1}", joint="revolute",
                              origin_xyz=(0, -SEG_LEN, 0), axis=(0, 0, 1), limits=(-1.2, 1.2)))
        # PerAct2's default base rotation, the full turn: the rope's centre anywhere on the
        # workspace, its base segment's heading in +-180 deg.
        self.placement = sample_placement(self.rng, (0.0, 0.0), np.pi)
        start = (0.45, 0.17, TABLE_Z + SEG_H / 2 + 0.001)  # moved onto the placement below
        yaw0 = self.placement.yaw
        body = scene.add_body(BodySpec("rope", links, start,
                                       tuple(pb.getQuaternionFromEuler((0, 0, yaw0))),
                                       passive_joint_force=0.05,
                                       friction=0.6))
        bend = self._sample_bend()
        for j, q in enumerate(bend):
            pb.resetJointState(body.body_id, j, float(q), physicsClientId=scene.client)
        # Recentre the bent rope (the mean of its segments) on the sampled point.
        centres = np.array([link_pose(scene.client, body, lk.name).position for lk in links])
        goal = self.placement.xy
        shift = np.append(goal - centres[:, :2].mean(axis=0), 0.0)
        pos, orn = pb.getBasePositionAndOrientation(body.body_id, physicsClientId=scene.client)
        pb.resetBasePositionAndOrientation(body.body_id, np.array(pos) + shift, orn,
                                           physicsClientId=scene.client)

    def _sample_bend(self) -> np.ndarray:
        """C- or S-shaped joint angles whose ends are < 80 % of the straight span apart."""
        s_shape = np.where(np.arange(SEGMENTS - 1) < (SEGMENTS - 1) // 2, 1.0, -1.0)
        while True:
            shape = np.ones(SEGMENTS - 1) if self.rng.uniform() < 0.5 else s_shape
            bend = shape * self.rng.uniform(0.12, 0.3) * (1 if self.rng.uniform() < 0.5 else -1)
            heading = np.concatenate([[0.0], np.cumsum(bend)])
            ends = np.sum(np.stack([np.sin(heading[1:]), np.cos(heading[1:])]), axis=1)
            if np.linalg.norm(ends) * SEG_LEN < 0.8 * self.span:
                return bend

    def end_distance(self, scene: BimanualScene) -> float:
        body = scene.bodies["rope"]
        a = link_pose(scene.client, body, "seg0").position
        b = link_pose(scene.client, body, f"seg{SEGMENTS - 1}").position
        return float(np.linalg.norm(a[:2] - b[:2]))

    def success(self, scene: BimanualScene) -> bool:
        return self.end_distance(scene) > 0.93 * self.span

    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        body = scene.bodies["rope"]
        ends = [link_pose(scene.client, body, "seg0"),
                link_pose(scene.client, body, f"seg{SEGMENTS - 1}")]
        swapped = ends[0].position[1] < ends[1].position[1]
        if swapped:
            ends.reverse()  # the left hand takes the end with the larger y
        # Straight from the left hand to the right one, every segment has yaw 0 (seg0 on
        # the left) or pi; each held end turns by the shortest rotation to get there.
        target_yaw = np.pi if swapped else 0.0
        z = TABLE_Z + SEG_H - 0.008
        mid = (ends[0].position[:2] + ends[1].position[:2]) / 2
        half = self.span / 2 - 0.003
        pulled_xy = [(mid[0], mid[1] + half), (mid[0], mid[1] - half)]
        grasp, pulled = [], []
        for a, e in enumerate(ends):
            turn = float(_wrap(target_yaw - _yaw(e)))
            g, p = _grasp_yaws(a, e.position[:2], np.asarray(pulled_xy[a]), _yaw(e), turn)
            grasp.append(_lean_back(a, top_down((*e.position[:2], z), g)))
            pulled.append(top_down((*pulled_xy[a], z + 0.03), p))
        kb = KeyposeBuilder(scene)
        kb.add(offset(grasp[0], dz=0.1), offset(grasp[1], dz=0.1))
        kb.add(grasp[0], grasp[1], False, False)
        kb.add(offset(grasp[0], dz=0.03), offset(grasp[1], dz=0.03))
        kb.add(*pulled)
        kb.add(offset(pulled[0], dz=-0.028), offset(pulled[1], dz=-0.028), True, True)
        kb.add(offset(pulled[0], dz=0.1), offset(pulled[1], dz=0.1))
        return kb.keyposes
