"""Inverse kinematics of one Panda to a TCP pose, within joint limits: the one IK of bi3d.

Damped least squares on the geometric Jacobian with the joints clamped to their limits
after every step (PyBullet's own IK ignores limits, FIELD-NOTES), first from the seed
(the current joints, so the answer stays near them), then from random restarts drawn with
an explicit seed. Every answer is verified by forward kinematics before it is returned.

The planner and the scripted expert (``bi3d.sim.motion``) both use it, so a keypose the
expert reaches is one the planner accepts: ``solve``/``solutions`` hold the planner's
tolerance; ``track`` is the best-effort variant for the expert's Cartesian guide waypoints.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from bi3d import robot
from bi3d.geometry import matrix_to_pose, normalize_quaternion, quaternion_to_matrix
from bi3d.planning.kinematics import PandaKinematics
from bi3d.types import Pose

# Converged: 0.1 mm and 0.06 deg, an order of magnitude inside the sub-mm / sub-degree contract.
POSITION_TOLERANCE = 1e-4  # m
ORIENTATION_TOLERANCE = 1e-3  # rad
# Keep solutions a hair inside the limits so the planner's bounds never reject them.
LIMIT_MARGIN = 1e-4  # rad
# Farthest the TCP gets from joint 2 (sum of the link offsets, rounded up): a target beyond
# it fails at once instead of spending every restart.
REACH_FROM_SHOULDER = 0.96  # m
SHOULDER_HEIGHT = 0.333  # m above the base


@dataclass(frozen=True)
class IKSolution:
    """A verified IK answer: joints q (7,), residuals from forward kinematics."""

    arm: str
    q: np.ndarray
    position_error: float  # m
    orientation_error: float  # rad
    iterations: int
    attempts: int
    ok: bool = True


@dataclass(frozen=True)
class IKFailure:
    """No solution within tolerance: the best residuals found over all attempts."""

    arm: str
    position_error: float  # m, best attempt
    orientation_error: float  # rad, best attempt
    attempts: int
    best_q: np.ndarray | None = None
    ok: bool = False

    @property
    def message(self) -> str:
        if self.attempts == 0:
            return (
                f"IK failed for the {self.arm} arm: target is {self.position_error * 1000:.0f} mm "
                "beyond the arm's reach"
            )
        return (
            f"IK failed for the {self.arm} arm after {self.attempts} attempts: best residual "
            f"{self.position_error * 1000:.1f} mm, {np.degrees(self.orientation_error):.2f} deg "
            "(target out of reach or outside the joint limits)"
        )


def _rotation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) in world taking r to r_target (log map of r_target r^T)."""
    re = r_target @ r.T
    v = 0.5 * np.array([re[2, 1] - re[1, 2], re[0, 2] - re[2, 0], re[1, 0] - re[0, 1]])
    s = np.linalg.norm(v)  # sin(angle)
    c = 0.5 * (np.trace(re) - 1.0)  # cos(angle)
    angle = np.arctan2(s, c)
    if s < 1e-9:
        if c > 0:
            return v
        # 180 deg: take the axis from the symmetric part.
        axis = np.sqrt(np.maximum((np.diag(re) + 1.0) / 2.0, 0.0))
        return angle * axis
    return v * (angle / s)


class PandaIK:
    """IK for one arm ("left" or "right"). Shapes: q (7,), position (3,), quaternion xyzw (4,)."""

    def __init__(
        self,
        arm: str,
        max_iterations: int = 150,
        damping: float = 0.02,
        max_step: float = 0.3,
    ) -> None:
        self.arm = arm
        self.kin = PandaKinematics(arm)
        self.max_iterations = max_iterations
        self.damping = damping
        self.max_step = max_step  # rad, largest joint-space step per iteration
        self.lower = robot.JOINT_LOWER + LIMIT_MARGIN
        self.upper = robot.JOINT_UPPER - LIMIT_MARGIN

    def fk(self, q: np.ndarray) -> Pose:
        """TCP pose (world) of joints q (7,)."""
        return Pose(*matrix_to_pose(self.kin.tcp_transform(q)))

    def residual(
        self, q: np.ndarray, position: np.ndarray, quat_xyzw: np.ndarray
    ) -> tuple[float, float]:
        """(position error m, orientation error rad) of q against the target, by FK."""
        t = self.kin.tcp_transform(q)
        r_target = quaternion_to_matrix(quat_xyzw)
        pos_err = float(np.linalg.norm(np.asarray(position) - t[:3, 3]))
        return pos_err, float(np.linalg.norm(_rotation_error(r_target, t[:3, :3])))

    def _descend(
        self, q0: np.ndarray, position: np.ndarray, r_target: np.ndarray
    ) -> tuple[np.ndarray, float, float, int]:
        """Clamped damped least squares from q0; returns (q, pos err, rot err, iterations)."""
        q = np.clip(q0, self.lower, self.upper)
        lam2 = self.damping**2
        pos_err = rot_err = np.inf
        for it in range(1, self.max_iterations + 1):
            t, jac = self.kin.tcp_and_jacobian(q)
            e = np.empty(6)
            e[:3] = position - t[:3, 3]
            e[3:] = _rotation_error(r_target, t[:3, :3])
            pos_err, rot_err = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if pos_err < POSITION_TOLERANCE and rot_err < ORIENTATION_TOLERANCE:
                return q, pos_err, rot_err, it
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), e)
            norm = np.linalg.norm(dq)
            if norm > self.max_step:
                dq *= self.max_step / norm
            q = np.clip(q + dq, self.lower, self.upper)
        return q, pos_err, rot_err, self.max_iterations

    def solutions(
        self,
        position: np.ndarray,
        quat_xyzw: np.ndarray,
        seed_q: np.ndarray,
        restarts: int,
        seed: int,
    ) -> Iterator[IKSolution | IKFailure]:
        """Yield each verified solution in turn (seed first, then restarts), then an IKFailure.

        The caller stops early when a solution suits it (e.g. is collision-free); the final
        IKFailure carries the best residual seen, so exhausting means "no usable solution".
        """
        position = np.asarray(position, dtype=np.float64).reshape(3)
        quat = normalize_quaternion(np.asarray(quat_xyzw, dtype=np.float64).reshape(4))
        r_target = quaternion_to_matrix(quat)
        bx, by, bz = robot.ARM_BASE_POSITIONS[self.arm]
        shoulder = np.array([bx, by, bz + SHOULDER_HEIGHT])
        reach = float(np.linalg.norm(position - shoulder))
        if reach > REACH_FROM_SHOULDER:
            yield IKFailure(self.arm, reach - REACH_FROM_SHOULDER, np.nan, 0)
            return
        rng = np.random.default_rng(seed)
        best: tuple[float, float, np.ndarray | None] = (np.inf, np.inf, None)
        for attempt in range(restarts + 1):
            q0 = (
                np.asarray(seed_q, dtype=np.float64)
                if attempt == 0
                else rng.uniform(robot.JOINT_LOWER, robot.JOINT_UPPER)
            )
            q, _, _, iters = self._descend(q0, position, r_target)
            pos_err, rot_err = self.residual(q, position, quat)  # independent FK check
            if pos_err < POSITION_TOLERANCE and rot_err < ORIENTATION_TOLERANCE:
                yield IKSolution(self.arm, q, pos_err, rot_err, iters, attempt + 1)
            elif pos_err + 0.1 * rot_err < best[0] + 0.1 * best[1]:
                best = (pos_err, rot_err, q)
        yield IKFailure(self.arm, best[0], best[1], restarts + 1, best[2])

    def solve(
        self,
        position: np.ndarray,
        quat_xyzw: np.ndarray,
        seed_q: np.ndarray,
        restarts: int = 20,
        seed: int = 0,
    ) -> IKSolution | IKFailure:
        """The first verified solution, or an IKFailure with the arm and best residual."""
        return next(iter(self.solutions(position, quat_xyzw, seed_q, restarts, seed)))

    def track(
        self, position: np.ndarray, quat_xyzw: np.ndarray, seed_q: np.ndarray
    ) -> tuple[np.ndarray, float, float]:
        """Best effort: (q, position error m, orientation error rad) of one descent from seed_q.

        No restarts and no tolerance: the answer stays on the seed's branch, so a sequence
        of nearby targets, each seeded with the previous answer, gives a continuous joint
        path (the expert's Cartesian guide waypoints, which may be a few mm off). The
        residuals are FK's at the returned q; the caller decides what is close enough.
        """
        position = np.asarray(position, dtype=np.float64).reshape(3)
        quat = normalize_quaternion(np.asarray(quat_xyzw, dtype=np.float64).reshape(4))
        q, pos_err, rot_err, iters = self._descend(
            np.asarray(seed_q, dtype=np.float64), position, quaternion_to_matrix(quat)
        )
        if iters == self.max_iterations:
            # Not converged: the descent's residuals predate its last step; measure q itself.
            # (Converged ones were measured at q; waypoints are ~1000 per demo, so skip it.)
            pos_err, rot_err = self.residual(q, position, quat)
        return q, pos_err, rot_err
