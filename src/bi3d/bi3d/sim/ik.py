"""Inverse kinematics of both Pandas in a private kinematic-only PyBullet client.

PyBullet's IK starts from the body's current joint state, so it runs on copies of the
arms in a second DIRECT client (seeded per call) and never disturbs the simulation.
Without null-space arrays PyBullet ignores joint limits (FIELD-NOTES); we clamp and
re-solve from the clamped configuration, which converges for reachable targets.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pybullet_data

from bi3d import robot
from bi3d.geometry import quaternion_angle
from bi3d.types import Pose


class IKError(RuntimeError):
    """A target pose could not be reached within tolerance."""


class PandaIK:
    """IK/FK for the left (0) and right (1) arm, TCP link ``robot.URDF_TCP_LINK``."""

    def __init__(self, iterations: int = 200, restarts: int = 6,
                 tolerance_m: float = 3e-3, tolerance_rad: float = 0.02) -> None:
        self.iterations = iterations
        self.restarts = restarts
        self.tolerance_m = tolerance_m
        self.tolerance_rad = tolerance_rad
        self.client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        self.arm_ids = tuple(
            pb.loadURDF("franka_panda/panda.urdf", robot.ARM_BASE_POSITIONS[a],
                        robot.ARM_BASE_ORIENTATION_XYZW, useFixedBase=True,
                        physicsClientId=self.client) for a in robot.ARMS)

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def _set(self, arm: int, q: np.ndarray) -> None:
        for j, qj in zip(robot.URDF_ARM_JOINT_INDICES, q, strict=True):
            pb.resetJointState(self.arm_ids[arm], j, float(qj), physicsClientId=self.client)

    def fk(self, arm: int, q7: np.ndarray) -> Pose:
        """TCP pose of ``arm`` at joint positions ``q7`` (7,)."""
        self._set(arm, q7)
        st = pb.getLinkState(self.arm_ids[arm], robot.URDF_TCP_LINK,
                             computeForwardKinematics=True, physicsClientId=self.client)
        return Pose(np.array(st[4]), np.array(st[5]))

    def solve(self, arm: int, target: Pose, seed_q7: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Joint positions (7,) within limits reaching ``target`` from ``seed_q7``.

        Returns (q, position error m, rotation error rad) of the best solution found.
        """
        q = np.clip(np.asarray(seed_q7, dtype=np.float64), robot.JOINT_LOWER, robot.JOINT_UPPER)
        best = (q, np.inf, np.inf)
        for _ in range(self.restarts):
            self._set(arm, q)
            sol = pb.calculateInverseKinematics(
                self.arm_ids[arm], robot.URDF_TCP_LINK, target.position.tolist(),
                target.orientation_xyzw.tolist(), maxNumIterations=self.iterations,
                residualThreshold=1e-6, physicsClientId=self.client)
            q = np.clip(np.array(sol[:7]), robot.JOINT_LOWER, robot.JOINT_UPPER)
            reached = self.fk(arm, q)
            ep = float(np.linalg.norm(reached.position - target.position))
            er = float(quaternion_angle(reached.orientation_xyzw, target.orientation_xyzw))
            if ep + 0.1 * er < best[1] + 0.1 * best[2]:
                best = (q, ep, er)
            if ep < self.tolerance_m and er < self.tolerance_rad:
                break
        return best

    def solve_or_raise(self, arm: int, target: Pose, seed_q7: np.ndarray) -> np.ndarray:
        """Like ``solve``, retrying from the home posture; ``IKError`` if still off."""
        q, ep, er = self.solve(arm, target, seed_q7)
        if ep > self.tolerance_m or er > self.tolerance_rad:
            q2, ep2, er2 = self.solve(arm, target, robot.JOINT_HOME)
            if ep2 + 0.1 * er2 < ep + 0.1 * er:
                q, ep, er = q2, ep2, er2
        if ep > self.tolerance_m or er > self.tolerance_rad:
            raise IKError(f"{robot.ARMS[arm]} arm cannot reach {np.round(target.position, 3)}: "
                          f"error {ep * 1000:.1f} mm, {np.degrees(er):.1f} deg")
        return q
