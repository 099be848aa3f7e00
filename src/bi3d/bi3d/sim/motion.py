"""Motion generators: scene state + next keypose -> dense joint path for both arms.

The interface is deliberately small so the planner library (IK + RRTConnect) can replace
the straight-line Cartesian generator used until it lands.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from bi3d.geometry import quaternion_angle
from bi3d.robot import ARMS
from bi3d.sim.ik import IKError, PandaIK
from bi3d.types import BimanualKeyposeData, Pose


@dataclass
class MotionSegment:
    """Dense joint motion to one keypose.

    positions, velocities: (T, 14) at the scene's control rate (one row per frame).
    gripper_open: (2,) gripper command applied once the arms arrive.
    """

    positions: np.ndarray
    velocities: np.ndarray
    gripper_open: tuple[bool, bool]


class MotionGenerator(Protocol):
    def plan(self, start_q: np.ndarray, keypose: BimanualKeyposeData,
             frame_dt: float) -> MotionSegment:
        """Dense motion from ``start_q`` (14,) to ``keypose`` sampled every ``frame_dt`` s."""
        ...


def min_jerk(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk phase s (n,) in (0, 1] and ds/dtau (n,), tau = (1..n)/n."""
    tau = np.arange(1, n + 1) / n
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = 30 * tau**2 - 60 * tau**3 + 30 * tau**4
    return s, ds


@dataclass
class CartesianIKMotion:
    """Straight TCP lines (slerped orientation) under a min-jerk profile, IK per frame.

    Speeds are peak TCP speeds; the duration is set by the slower of both arms.
    """

    ik: PandaIK
    linear_speed: float = 0.3  # m/s peak
    angular_speed: float = 1.2  # rad/s peak
    min_duration: float = 0.4  # s
    waypoint_tolerance_m: float = 0.015
    waypoint_tolerance_m: float = 0.015

    def duration(self, starts: tuple[Pose, Pose], goals: tuple[Pose, Pose]) -> float:
        pairs = list(zip(starts, goals, strict=True))
        d = max(float(np.linalg.norm(g.position - s.position)) for s, g in pairs)
        r = max(float(quaternion_angle(s.orientation_xyzw, g.orientation_xyzw)) for s, g in pairs)
        # Peak min-jerk speed is 1.875x the mean speed.
        return max(self.min_duration, 1.875 * d / self.linear_speed,
                   1.875 * r / self.angular_speed)

    def plan(self, start_q: np.ndarray, keypose: BimanualKeyposeData,
             frame_dt: float) -> MotionSegment:
        """Straight TCP lines; where an arm cannot follow its line (large reorientations),
        that arm moves in joint space to the goal's IK solution instead."""
        start_q = np.asarray(start_q, dtype=np.float64).reshape(14)
        starts = (self.ik.fk(0, start_q[:7]), self.ik.fk(1, start_q[7:]))
        n = max(2, int(np.ceil(self.duration(starts, keypose.poses) / frame_dt)))
        s, _ = min_jerk(n)
        q = np.zeros((n, 14))
        for a in range(2):
            sl = slice(7 * a, 7 * a + 7)
            try:
                q[:, sl] = self._line(a, starts[a], keypose.poses[a], start_q[sl], s)
            except IKError:
                goal = self.ik.solve_or_raise(a, keypose.poses[a], start_q[sl])
                q[:, sl] = start_q[sl] + s[:, None] * (goal - start_q[sl])
        qd = np.gradient(np.vstack([start_q, q]), frame_dt, axis=0)[1:]
        qd[-1] = 0.0
        return MotionSegment(q, qd, keypose.gripper_open)

    def _line(self, a: int, start: Pose, goal: Pose, seed: np.ndarray,
              s: np.ndarray) -> np.ndarray:
        p0, p1 = start.position, goal.position
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(
            [start.orientation_xyzw, goal.orientation_xyzw]))
        quats = slerp(s).as_quat()
        out = np.zeros((len(s), 7))
        for t in range(len(s)):
            target = Pose(p0 + s[t] * (p1 - p0), quats[t])
            if t == len(s) - 1:
                seed = self.ik.solve_or_raise(a, target, seed)
            else:  # waypoints only guide the path; a few mm off the line is fine
                seed, ep, er = self.ik.solve(a, target, seed)
                if ep > self.waypoint_tolerance_m or er > 0.1:
                    raise IKError(f"{ARMS[a]} arm leaves its straight line by "
                                  f"{ep * 1000:.0f} mm near {np.round(target.position, 3)}")
            if t > 0 and np.max(np.abs(seed - out[t - 1])) > 0.3:
                raise IKError(f"{ARMS[a]} arm's IK jumps between waypoints")
            out[t] = seed
        return out
