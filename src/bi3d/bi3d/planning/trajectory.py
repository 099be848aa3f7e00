"""Time parameterisation of a piecewise-linear joint path within velocity/acceleration limits,
and the gripper phase appended after the arms arrive.

Each segment is traversed rest-to-rest with a trapezoidal (or triangular) profile of the
path parameter s in [0, 1], shared by all joints: the joints stay on the straight segment
that was collision-checked and arrive together (synchronised). Why not blend through
vertices (TOPP-RA, parabolic blends)? Blends leave the checked segments, toppra is not
installed, and simplified paths have few vertices, so stopping at each costs little.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from bi3d import robot
from bi3d.types import JointTrajectoryData

FINGER_CHANGE = 1e-3  # m: a smaller finger change needs no gripper phase


@dataclass(frozen=True)
class _Segment:
    start: np.ndarray  # (D,)
    delta: np.ndarray  # (D,)
    t0: float
    t_acc: float  # seconds accelerating (= decelerating)
    t_cruise: float
    sd_peak: float  # peak ds/dt, 1/s
    sdd: float  # |d2s/dt2|, 1/s^2

    @property
    def duration(self) -> float:
        return 2 * self.t_acc + self.t_cruise

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (D,), at absolute time t inside the segment."""
        tau = min(max(t - self.t0, 0.0), self.duration)
        ta, tc, a, v = self.t_acc, self.t_cruise, self.sdd, self.sd_peak
        if tau < ta:
            s, sd, sdd = 0.5 * a * tau**2, a * tau, a
        elif tau < ta + tc:
            s, sd, sdd = 0.5 * a * ta**2 + v * (tau - ta), v, 0.0
        else:
            r = self.duration - tau
            s, sd, sdd = 1.0 - 0.5 * a * r**2, a * r, -a
        return self.start + s * self.delta, sd * self.delta, sdd * self.delta


@dataclass(frozen=True)
class TimedPath:
    """Rest-to-rest segments; sample it with ``sample``."""

    segments: tuple[_Segment, ...]
    end: np.ndarray  # (D,) final configuration

    @property
    def duration(self) -> float:
        return self.segments[-1].t0 + self.segments[-1].duration if self.segments else 0.0

    def sample(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """times (T,), q (T, D), qd (T, D), qdd (T, D): every ``period`` s and each segment end."""
        times = [0.0]
        for seg in self.segments:
            n = max(1, math.ceil(seg.duration / period))
            times.extend(seg.t0 + seg.duration * np.arange(1, n + 1) / n)
        times_arr = np.array(times)
        q, qd, qdd = (np.empty((len(times_arr), len(self.end))) for _ in range(3))
        k = 0
        for i, t in enumerate(times_arr):
            while (
                k < len(self.segments) - 1 and t > self.segments[k].t0 + self.segments[k].duration
            ):
                k += 1
            if self.segments:
                q[i], qd[i], qdd[i] = self.segments[k].at(t)
            else:
                q[i], qd[i], qdd[i] = self.end, 0.0, 0.0
        q[-1], qd[-1] = self.end, 0.0  # exact arrival, at rest
        if self.segments:
            qdd[-1] = 0.0
        return times_arr, q, qd, qdd

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (D,), at time t; at rest at the end after the duration."""
        for seg in self.segments:
            if t <= seg.t0 + seg.duration:
                return seg.at(t)
        zero = np.zeros_like(self.end)
        return self.end.copy(), zero, zero.copy()

    def position_at(self, t: float) -> np.ndarray:
        """q (D,) at time t (clamped to [0, duration])."""
        return self.state_at(t)[0]


def parameterize(path: np.ndarray, vel_limit: np.ndarray, acc_limit: np.ndarray) -> TimedPath:
    """Waypoints (K, D) -> TimedPath with |qd| <= vel_limit (D,), |qdd| <= acc_limit (D,)."""
    path = np.asarray(path, dtype=np.float64)
    segments, t0 = [], 0.0
    for a, b in itertools.pairwise(path):
        delta = b - a
        moving = np.abs(delta) > 1e-12
        if not moving.any():
            continue
        sd_max = float(np.min(vel_limit[moving] / np.abs(delta[moving])))
        sdd_max = float(np.min(acc_limit[moving] / np.abs(delta[moving])))
        if sd_max**2 / sdd_max >= 1.0:  # never reaches cruise speed: triangular profile
            t_acc, t_cruise = math.sqrt(1.0 / sdd_max), 0.0
            sd_peak = sdd_max * t_acc
        else:
            t_acc = sd_max / sdd_max
            t_cruise = (1.0 - sd_max * t_acc) / sd_max
            sd_peak = sd_max
        seg = _Segment(a.copy(), delta, t0, t_acc, t_cruise, sd_peak, sdd_max)
        segments.append(seg)
        t0 += seg.duration
    return TimedPath(tuple(segments), path[-1].copy())


def with_gripper_phase(
    times: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    closed: np.ndarray,
    gripper_open: tuple[bool, bool],
    gripper_duration: float,
    sample_period: float,
) -> JointTrajectoryData:
    """Arms times (T,), q/qd/qdd (T, 14) -> the trajectory over robot.all_joint_names().

    As in PerAct/RLBench, each gripper holds its current command while the arms move (fully
    closed where ``closed`` (2,) says so, else open), then moves to ``gripper_open`` in
    ``gripper_duration`` s with the arms at rest, sampled every ``sample_period`` s.
    """
    target = np.repeat(
        [robot.FINGER_OPEN_WIDTH if o else robot.FINGER_CLOSED_WIDTH for o in gripper_open], 2
    )
    # Hold a closed gripper at the closed width, not at the measured one: on an object
    # wider than half the open width (a 4 cm cube) the measured width reads as "open" to
    # a binary gripper (the sim's threshold), which would drop the object mid-motion;
    # a position-controlled gripper also stops squeezing at its measured width.
    fingers = np.repeat(np.where(closed, robot.FINGER_CLOSED_WIDTH, robot.FINGER_OPEN_WIDTH), 2)
    f_pos = np.tile(fingers, (len(times), 1))
    f_zero = np.zeros_like(f_pos)
    positions = np.hstack([q, f_pos])
    velocities = np.hstack([qd, f_zero])
    accelerations = np.hstack([qdd, f_zero])
    if np.max(np.abs(target - fingers)) > FINGER_CHANGE:
        n = max(1, int(np.ceil(gripper_duration / sample_period)))
        s = np.arange(1, n + 1) / n
        g_times = times[-1] + s * gripper_duration
        g_f = fingers + s[:, None] * (target - fingers)
        g_fd = np.tile((target - fingers) / gripper_duration, (n, 1))
        g_fd[-1] = 0.0
        arms = np.tile(q[-1], (n, 1))
        zeros = np.zeros_like(arms)
        times = np.concatenate([times, g_times])
        positions = np.vstack([positions, np.hstack([arms, g_f])])
        velocities = np.vstack([velocities, np.hstack([zeros, g_fd])])
        accelerations = np.vstack([accelerations, np.zeros((n, positions.shape[1]))])
    return JointTrajectoryData(
        joint_names=robot.all_joint_names(),
        times=times,
        positions=positions,
        velocities=velocities,
        accelerations=accelerations,
    )
