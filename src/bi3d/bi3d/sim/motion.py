"""Motion generators: scene state + next keypose -> dense joint path for both arms.

The scripted expert drives its demos with ``CartesianIKMotion`` (straight TCP lines). IK is
the planner's (``bi3d.planning.ik.PandaIK``, one per arm), so every keypose the expert
reaches is solved to the planner's tolerance and a demo never holds a keypose the planner
would reject. The ``MotionGenerator`` protocol is what the expert needs from a generator;
closed-loop evaluation does not use it (it executes the planner's trajectories,
``bi3d.sim.execution``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from bi3d.geometry import quaternion_angle
from bi3d.planning.ik import PandaIK
from bi3d.robot import ARMS, NUM_ARM_JOINTS
from bi3d.types import BimanualKeyposeData, Pose


class MotionError(RuntimeError):
    """No motion to a keypose: an arm cannot reach it within the IK's tolerance."""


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
        """Dense motion from ``start_q`` (14,) to ``keypose`` sampled every ``frame_dt`` s.

        Raises ``MotionError`` when an arm cannot reach its keypose.
        """
        ...


def min_jerk(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk phase s (n,) in (0, 1] and ds/dtau (n,), tau = (1..n)/n."""
    tau = np.arange(1, n + 1) / n
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = 30 * tau**2 - 60 * tau**3 + 30 * tau**4
    return s, ds


def _default_ik() -> dict[str, PandaIK]:
    return {arm: PandaIK(arm) for arm in ARMS}


@dataclass
class CartesianIKMotion:
    """Straight TCP lines (slerped orientation) under a min-jerk profile, IK per frame.

    Speeds are peak TCP speeds; the duration is set by the slower of both arms. The frames
    before the last only guide the hand along its line (best-effort IK, a few mm off is
    fine); the last frame, the keypose itself, is solved to the planner's tolerance.
    """

    ik: dict[str, PandaIK] = field(default_factory=_default_ik)  # per arm name
    linear_speed: float = 0.3  # m/s peak
    angular_speed: float = 1.2  # rad/s peak
    min_duration: float = 0.4  # s
    # A guide waypoint this far off its line (m, rad) means the arm cannot follow the line
    # (large reorientations, joint limits): that arm moves in joint space instead.
    waypoint_tolerance_m: float = 0.015
    waypoint_tolerance_rad: float = 0.1
    # Largest joint change (rad) between consecutive frames; more is an IK branch jump.
    max_joint_step: float = 0.3
    # Keypose solves: random restarts after the attempt from the current joints, and their
    # seed, as the planner's defaults (PlannerConfig), so both accept the same keyposes.
    ik_restarts: int = 20
    ik_seed: int = 0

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
        that arm moves in joint space to the keypose's IK solution instead.

        Raises ``MotionError`` when an arm's keypose has no IK solution within tolerance.
        """
        start_q = np.asarray(start_q, dtype=np.float64).reshape(2 * NUM_ARM_JOINTS)
        arm_q = [start_q[slice(7 * a, 7 * a + 7)] for a in range(2)]
        starts = (self.ik[ARMS[0]].fk(arm_q[0]), self.ik[ARMS[1]].fk(arm_q[1]))
        n = max(2, int(np.ceil(self.duration(starts, keypose.poses) / frame_dt)))
        s, _ = min_jerk(n)
        q = np.zeros((n, 2 * NUM_ARM_JOINTS))
        for a, arm in enumerate(ARMS):
            line = self._line(arm, starts[a], keypose.poses[a], arm_q[a], s)
            if line is None:
                goal = self._solve(arm, keypose.poses[a], arm_q[a])
                line = arm_q[a] + s[:, None] * (goal - arm_q[a])
            q[:, 7 * a : 7 * a + 7] = line
        qd = np.gradient(np.vstack([start_q, q]), frame_dt, axis=0)[1:]
        qd[-1] = 0.0
        return MotionSegment(q, qd, keypose.gripper_open)

    def _solve(self, arm: str, target: Pose, seed_q: np.ndarray) -> np.ndarray:
        """The keypose's joints to the planner's tolerance, from seed_q then restarts."""
        r = self.ik[arm].solve(target.position, target.orientation_xyzw, seed_q,
                               restarts=self.ik_restarts, seed=self.ik_seed)
        if not r.ok:
            raise MotionError(f"{r.message}; target {np.round(target.position, 3)}")
        return r.q

    def _line(self, arm: str, start: Pose, goal: Pose, start_q: np.ndarray,
              s: np.ndarray) -> np.ndarray | None:
        """Joints (n, 7) along the straight TCP line at phases s, or None when the arm
        cannot follow it (a waypoint too far off, an IK branch jump, the keypose unsolved
        from the line's end: the caller falls back to a joint-space motion)."""
        ik = self.ik[arm]
        p0, p1 = start.position, goal.position
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(
            [start.orientation_xyzw, goal.orientation_xyzw]))
        quats = slerp(s).as_quat()
        out = np.zeros((len(s), NUM_ARM_JOINTS))
        prev = start_q
        for t in range(len(s) - 1):
            qt, ep, er = ik.track(p0 + s[t] * (p1 - p0), quats[t], prev)
            if ep > self.waypoint_tolerance_m or er > self.waypoint_tolerance_rad:
                return None
            if np.max(np.abs(qt - prev)) > self.max_joint_step:
                return None
            out[t] = prev = qt
        r = ik.solve(goal.position, goal.orientation_xyzw, prev,
                     restarts=self.ik_restarts, seed=self.ik_seed)
        if not r.ok or np.max(np.abs(r.q - prev)) > self.max_joint_step:
            return None
        out[-1] = r.q
        return out
