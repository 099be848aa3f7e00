"""Validate and execute ``JointTrajectoryData`` (both arms + fingers) in a scene.

Validation happens before anything moves, so a rejected trajectory leaves the scene as
it was. Finger joints are optional; where present, a finger target above half the open
width commands that gripper open.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum

import numpy as np

from bi3d import robot
from bi3d.sim.expert import GRIPPER_FRAMES, SETTLE_MAX_FRAMES, STOP_VELOCITY
from bi3d.sim.scene import BimanualScene
from bi3d.types import JointTrajectoryData

_LIMIT_SLACK = 1e-3  # rad: numerical slack on joint limits
_FINGER_UPPER = robot.FINGER_OPEN_WIDTH + 1e-3
MAX_DURATION = 120.0  # s: a keypose motion is seconds long; bounds the work one request asks


class TrajectoryErrorCode(IntEnum):
    OK = 0
    BAD_JOINT_NAMES = 1
    BAD_SHAPE = 2
    NOT_FINITE = 3
    BEYOND_LIMITS = 4
    BAD_TIMES = 5


class TrajectoryError(ValueError):
    """A trajectory the simulator refuses; ``code`` says which check failed."""

    def __init__(self, code: TrajectoryErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code


def validate_trajectory(traj: JointTrajectoryData) -> None:
    """Raise ``TrajectoryError`` unless ``traj`` is executable (names, shapes, values, limits)."""
    names = list(traj.joint_names)
    arm, fingers = robot.arm_joint_names(), robot.finger_joint_names()
    missing = [n for n in arm if n not in names]
    unknown = [n for n in names if n not in arm + fingers]
    if missing or unknown or len(set(names)) != len(names):
        raise TrajectoryError(TrajectoryErrorCode.BAD_JOINT_NAMES,
                              f"joint names must contain all 14 arm joints {arm} (fingers "
                              f"optional), once each; missing {missing}, unknown {unknown}")
    pos = np.asarray(traj.positions, dtype=np.float64)
    times = np.asarray(traj.times, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != len(names) or pos.shape[0] < 1 \
            or times.shape != (pos.shape[0],):
        raise TrajectoryError(TrajectoryErrorCode.BAD_SHAPE,
                              f"positions must be (T, {len(names)}) and times (T,), got "
                              f"{pos.shape} and {times.shape}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(times))):
        raise TrajectoryError(TrajectoryErrorCode.NOT_FINITE, "positions or times hold NaN/inf")
    if times[0] < 0 or np.any(np.diff(times) <= 0):
        raise TrajectoryError(TrajectoryErrorCode.BAD_TIMES,
                              "times must start at >= 0 and increase strictly")
    if times[-1] - times[0] > MAX_DURATION:
        raise TrajectoryError(TrajectoryErrorCode.BAD_TIMES,
                              f"trajectory lasts {times[-1] - times[0]:.1f} s; at most "
                              f"{MAX_DURATION:.0f} s per keypose motion")
    idx = [names.index(n) for n in arm]
    q = pos[:, idx]
    lo, hi = np.tile(robot.JOINT_LOWER, 2), np.tile(robot.JOINT_UPPER, 2)
    bad = np.where((q < lo - _LIMIT_SLACK) | (q > hi + _LIMIT_SLACK))
    if bad[0].size:
        t, j = int(bad[0][0]), int(bad[1][0])
        raise TrajectoryError(TrajectoryErrorCode.BEYOND_LIMITS,
                              f"{arm[j]} = {q[t, j]:.4f} at point {t} is outside "
                              f"[{lo[j]:.4f}, {hi[j]:.4f}]")
    fidx = [names.index(n) for n in fingers if n in names]
    if fidx:
        f = pos[:, fidx]
        if np.any(f < -1e-3) or np.any(f > _FINGER_UPPER):
            raise TrajectoryError(TrajectoryErrorCode.BEYOND_LIMITS,
                                  f"finger positions must lie in [0, {robot.FINGER_OPEN_WIDTH}]")


def execute_trajectory(scene: BimanualScene, traj: JointTrajectoryData,
                       on_frame: Callable[[], None] | None = None) -> int:
    """Validate, then track ``traj`` at the control rate and wait until the arms stop.

    Positions are linearly interpolated at frame times; velocities come from the
    trajectory when given, else from finite differences. Returns frames executed.
    """
    validate_trajectory(traj)
    names = list(traj.joint_names)
    pos = np.asarray(traj.positions, dtype=np.float64)
    times = np.asarray(traj.times, dtype=np.float64) - float(traj.times[0])
    q_idx = [names.index(n) for n in robot.arm_joint_names()]
    f_names = robot.finger_joint_names()
    dt = scene.config.frame_dt
    t_frames = np.arange(1, int(np.ceil(times[-1] / dt)) + 1) * dt if times[-1] > 0 else \
        np.array([0.0])
    q = np.stack([np.interp(t_frames, times, pos[:, i]) for i in q_idx], axis=1)
    qd = np.gradient(np.vstack([pos[0, q_idx], q]), dt, axis=0)[1:]
    # Gripper commands per arm per frame (None: keep the current command).
    grip: list[np.ndarray | None] = []
    for a in range(2):
        cols = [names.index(n) for n in f_names[2 * a:2 * a + 2] if n in names]
        if cols:
            w = np.interp(t_frames, times, pos[:, cols].mean(axis=1))
            grip.append(w > robot.FINGER_OPEN_WIDTH / 2)
        else:
            grip.append(None)
    n = 0
    last_change = -GRIPPER_FRAMES
    for k in range(len(t_frames)):
        for a in range(2):
            g = grip[a]
            if g is not None and bool(g[k]) != scene.gripper_open[a]:
                scene.set_gripper(a, bool(g[k]))
                last_change = k
        scene.set_arm_targets(q[k], qd[k] if k < len(t_frames) - 1 else None)
        scene.step_frame()
        n += 1
        if on_frame is not None:
            on_frame()
    # Hold still until the arms stop and a late gripper command has finished.
    for _ in range(SETTLE_MAX_FRAMES + GRIPPER_FRAMES):
        speed = float(np.max(np.abs(scene.joint_velocities())))
        if speed < STOP_VELOCITY and n - last_change >= GRIPPER_FRAMES:
            break
        scene.step_frame()
        n += 1
        if on_frame is not None:
            on_frame()
    return n


def demo_to_trajectory(joint_positions: np.ndarray, gripper_open: np.ndarray,
                       frame_dt: float) -> JointTrajectoryData:
    """A dense demo segment (T, 14) + (T, 2) gripper states as a 18-joint trajectory."""
    q = np.asarray(joint_positions, dtype=np.float64)
    g = np.asarray(gripper_open, dtype=bool)
    w = np.where(g, robot.FINGER_OPEN_WIDTH, robot.FINGER_CLOSED_WIDTH)
    fingers = np.repeat(w, 2, axis=1)
    return JointTrajectoryData(robot.all_joint_names(), np.arange(len(q)) * frame_dt,
                               np.concatenate([q, fingers], axis=1))
