"""The baseline bench_timing.py measures the planner's toppra parameterisation against: the
hand-written rest-to-rest trapezoid that bi3d.planning.trajectory used before.

Each segment of the checked polyline is traversed rest-to-rest with a trapezoidal (or
triangular) profile of the path parameter s in [0, 1], shared by all joints: the joints stay
on the checked segment and arrive together, stopping at every vertex. Kept here, out of the
product, only as a baseline; ``TrapezoidPlanner`` is a BimanualPlanner that uses it, so
that an episode can run with the old trajectories and everything else the same.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from bi3d.planning import BimanualPlanner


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
class TrapezoidPath:
    """Rest-to-rest segments; sample it with ``sample`` (a TimeParameterisedPath)."""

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


def parameterize_trapezoid(
    path: np.ndarray, vel_limit: np.ndarray, acc_limit: np.ndarray
) -> TrapezoidPath:
    """Waypoints (K, D) -> TrapezoidPath with |qd| <= vel_limit (D,), |qdd| <= acc_limit (D,)."""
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
    return TrapezoidPath(tuple(segments), path[-1].copy())


class TrapezoidPlanner(BimanualPlanner):
    """BimanualPlanner with the old parameterisation: stops at every path vertex."""

    def parameterise(self, path: np.ndarray, resolution: float) -> TrapezoidPath:
        return parameterize_trapezoid(path, self.vel_limit, self.acc_limit)
