"""Validate and execute ``JointTrajectoryData`` (both arms + fingers) in a scene.

Validation happens before anything moves, so a rejected trajectory leaves the scene as
it was. Finger joints are optional; where present, a finger target above half the open
width commands that gripper open.

What is checked, in this order, each failure a ``TrajectoryError`` whose ``code``
(``bi3d.codes.TrajectoryErrorCode``) names the check and whose text says by how much:

* joint names: the 14 arm joints once each, finger joints optional, nothing else. The
  order is free: like ros2_control's joint_trajectory_controller, columns are mapped by
  name, so a permuted trajectory is the same motion;
* shapes, finite values, times (start >= 0, strictly increasing, at most MAX_DURATION);
* joint limits (arms; fingers within their stroke);
* the first point against the arms' current joints (``start``), within
  ``start_tolerance`` rad per joint: the sim jumps to no point, so a far first point would
  be a step in the motor targets (issue 15: one 1 rad away was executed);
* velocity: the executed motion is the linear interpolation of the points, so each
  segment's velocity (dq / dt) and every given velocity must stay within the Panda's
  limits (``bi3d.robot``) times 1 + LIMIT_TOLERANCE;
* acceleration: every given acceleration, and the change of segment velocity between
  neighbouring segments over the time between their midpoints, starting and ending at
  rest (the sim waits at rest for a trajectory and settles after it). For any motion
  whose true acceleration is within A, that difference quotient is within A as well (the
  segment velocities are means of q' over their segments), so sampling never makes a
  valid trajectory fail; a sparse one with a jump in velocity fails, as it should.

Fingers are not held to the arm limits: the sim's grippers are binary (open above half
the width), and recorded demos switch them in one frame.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bi3d import robot
from bi3d.codes import TrajectoryErrorCode
from bi3d.sim.expert import GRIPPER_FRAMES, SETTLE_MAX_FRAMES, STOP_VELOCITY
from bi3d.sim.scene import BimanualScene
from bi3d.types import JointTrajectoryData

__all__ = [
    "LIMIT_TOLERANCE",
    "MAX_DURATION",
    "START_TOLERANCE",
    "TrajectoryError",
    "TrajectoryErrorCode",
    "demo_to_trajectory",
    "execute_trajectory",
    "request_problem",
    "validate_trajectory",
]

_LIMIT_SLACK = 1e-3  # rad: numerical slack on joint limits
_FINGER_UPPER = robot.FINGER_OPEN_WIDTH + 1e-3
MAX_DURATION = 120.0  # s: a keypose motion is seconds long; bounds the work one request asks
# rad per arm joint between the first point and the current joints. The planner starts
# from the observation's joints, clamped onto the joint limits by at most 0.01 rad
# (planning.validation.START_LIMIT_SLACK); replayed expert segments started within
# 0.001 rad of where the sim stood. A 1 rad jump is what this is for.
START_TOLERANCE = 0.05
# Relative slack on the velocity and acceleration limits. The planner's trajectories at
# full limits reach them to within 5e-7 (30 queries of bench/data/planning_suite.json,
# times rounded to the nanoseconds of a Duration); 1% covers that rounding and float error.
LIMIT_TOLERANCE = 0.01
_VEL = np.tile(robot.JOINT_VELOCITY_LIMIT, 2)
_ACC = np.tile(robot.JOINT_ACCELERATION_LIMIT, 2)


class TrajectoryError(ValueError):
    """A trajectory the simulator refuses; ``code`` says which check failed."""

    def __init__(self, code: TrajectoryErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code


def _worst(ratio: np.ndarray) -> tuple[int, int]:
    """(point, joint) of the largest entry of a (T, 14) array."""
    t, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return int(t), int(j)


def _check_limit(values: np.ndarray, limit: np.ndarray, code: TrajectoryErrorCode,
                 what: str, unit: str, where: Callable[[int], str]) -> None:
    """Raise ``code`` when any |values| (T, 14) exceeds ``limit`` (14,) beyond the tolerance."""
    if values.size == 0:
        return
    ratio = np.abs(values) / limit
    t, j = _worst(ratio)
    if ratio[t, j] > 1.0 + LIMIT_TOLERANCE:
        name = robot.arm_joint_names()[j]
        raise TrajectoryError(code, f"{what} of {name} is {abs(values[t, j]):.3f} {unit} "
                                    f"{where(t)}: {ratio[t, j]:.2f}x its limit "
                                    f"{limit[j]:.3f} {unit}")


def validate_trajectory(traj: JointTrajectoryData, start: np.ndarray | None = None,
                        start_tolerance: float = START_TOLERANCE) -> None:
    """Raise ``TrajectoryError`` unless ``traj`` is executable from the arm joints ``start``
    (14,) (names, shapes, values, limits, start, velocity, acceleration; module docstring).
    Without ``start`` the first point is not checked."""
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
    optional = {"velocities": traj.velocities, "accelerations": traj.accelerations}
    given = {k: np.asarray(v, dtype=np.float64) for k, v in optional.items() if v is not None}
    for key, values in given.items():
        if values.shape != pos.shape:
            raise TrajectoryError(TrajectoryErrorCode.BAD_SHAPE,
                                  f"{key} must be {pos.shape} like positions, got {values.shape}")
    if not all(np.all(np.isfinite(a)) for a in (pos, times, *given.values())):
        raise TrajectoryError(TrajectoryErrorCode.NOT_FINITE,
                              "positions, times, velocities or accelerations hold NaN/inf")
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
    if start is not None:
        gap = np.abs(q[0] - np.asarray(start, dtype=np.float64).reshape(len(arm)))
        j = int(np.argmax(gap))
        if gap[j] > start_tolerance:
            raise TrajectoryError(TrajectoryErrorCode.START_MISMATCH,
                                  f"the first point has {arm[j]} = {q[0, j]:.4f} but the arm "
                                  f"is at {start[j]:.4f}: {gap[j]:.4f} rad apart, more than "
                                  f"the {start_tolerance:g} rad allowed")

    def at_point(t: int) -> str:
        return f"at point {t} (t = {times[t]:.3f} s)"

    if "velocities" in given:
        _check_limit(given["velocities"][:, idx], _VEL, TrajectoryErrorCode.VELOCITY_LIMIT,
                     "given velocity", "rad/s", at_point)
    dt = np.diff(times)
    seg_v = np.diff(q, axis=0) / dt[:, None]  # (T-1, 14): what the sim executes
    _check_limit(seg_v, _VEL, TrajectoryErrorCode.VELOCITY_LIMIT, "velocity", "rad/s",
                 lambda t: f"between points {t} and {t + 1}")
    if "accelerations" in given:
        _check_limit(given["accelerations"][:, idx], _ACC,
                     TrajectoryErrorCode.ACCELERATION_LIMIT, "given acceleration", "rad/s^2",
                     at_point)
    if len(times) > 1:
        # Rest before and after: velocities (T+1, 14), midpoint spacing (T,).
        v = np.vstack([np.zeros(len(arm)), seg_v, np.zeros(len(arm))])
        half = np.concatenate([[0.0], dt / 2, [0.0]])
        acc = np.diff(v, axis=0) / (half[:-1] + half[1:])[:, None]
        _check_limit(acc, _ACC, TrajectoryErrorCode.ACCELERATION_LIMIT,
                     "acceleration (from the point spacing)", "rad/s^2", at_point)


def request_problem(running: bool, stamp_ns: int, observed_at_ns: int) -> TrajectoryError | None:
    """Why the sim bridge must not run a trajectory now, before looking at its points: no
    episode runs (NO_EPISODE), or it is stamped before the observation the episode waits on
    (STALE: a late plan for an earlier step or episode; JointTrajectory has no episode id).
    A zero stamp is unstamped and accepted (hand-made trajectories, tests)."""
    if not running:
        return TrajectoryError(TrajectoryErrorCode.NO_EPISODE,
                               "no running episode; call reset_episode")
    if 0 < stamp_ns < observed_at_ns:
        return TrajectoryError(
            TrajectoryErrorCode.STALE,
            f"stamped {(observed_at_ns - stamp_ns) * 1e-9:.3f} s before the current "
            "observation (a stale plan for an earlier step)")
    return None


def execute_trajectory(scene: BimanualScene, traj: JointTrajectoryData,
                       on_frame: Callable[[], None] | None = None,
                       start_tolerance: float = START_TOLERANCE) -> int:
    """Validate (from the scene's current arm joints), then track ``traj`` at the control
    rate and wait until the arms stop.

    Positions are linearly interpolated at frame times; velocities come from the
    trajectory when given, else from finite differences. Returns frames executed.
    """
    validate_trajectory(traj, scene.joint_positions(), start_tolerance)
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
