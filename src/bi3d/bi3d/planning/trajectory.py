"""Time parameterisation of the planner's piecewise-linear joint path with TOPP-RA (toppra),
blending through the vertices, and the gripper phase appended after the arms arrive.

Why this construction. The planner checked the path as straight segments between vertices
(rrt.motion_valid / first_invalid_point at ``checking_resolution``). Stopping at every vertex
keeps the motion on those segments but spends a full stop per vertex; a spline through the
vertices (toppra's usual input) passes them exactly but bulges between them by an amount
nobody bounds. Here each interior vertex V gets a blend from P_a = V - d u_in to
P_b = V + d u_out (u: unit segment directions) whose tangent turns smoothly from u_in to
u_out (``_blend_coeffs``), so that

* the curve leaves the checked polyline only inside the blends; each blend lies in the
  triangle (P_a, V, P_b) and its middle passes ``(3/16) d |u_out - u_in| <= tolerance`` from
  V, which bounds its distance from the polyline by construction (``tolerance`` rad,
  Euclidean in joint space); the joint box is convex, so joint limits hold;
* every blend is re-checked densely (points at most ``resolution`` apart) with the caller's
  collision checker; one that collides is retried at a quarter of the tolerance and then
  dropped: that vertex becomes an exact stop (rest-to-rest on the checked segments, the
  exact-polyline parameterisation), so no unchecked geometry is ever returned;
* the path is C2 (unit-speed lines; blends with zero curvature at their ends), so toppra's
  time-optimal parameterisation under the joint velocity and acceleration limits moves
  through blended vertices without stopping. Both arms are one 14-D path with one path
  parameter s(t), so they stay synchronised exactly as before.

toppra enforces its constraints at grid points (piece junctions are grid points). Between
them, on a blend, velocity and acceleration can exceed what the grid points see by a little,
so a run with blends gets the limits times LIMIT_MARGIN, and every run is evaluated at
PROBES_PER_INTERVAL points per grid interval and slowed uniformly by any excess over the
limits it was given (velocities scale by 1/k, accelerations by 1/k^2). On a single straight
line toppra is exact and gets the full limits: the old trapezoid's time-optimal profile.

The simulator interpolates linearly between the samples; on a blend those chords cut the
curve slightly (bench/bench_timing.py measures by how much), and the planner re-checks
every sample it sends.

Why toppra and not ruckig: ruckig's community edition plans state to state; intermediate
waypoints need Ruckig Pro or its cloud API (the PyPI build's default: a network request per
trajectory, which the planner must not depend on), and ruckig's waypoint motions leave the
segments with no deviation bound either way. toppra has no jerk limit; neither had the
trapezoid. The old rest-to-rest trapezoid lives on only as the benchmark's baseline
(bench/trapezoid_baseline.py).
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
from toppra.interpolator import AbstractGeometricPath

from bi3d import robot
from bi3d.types import JointTrajectoryData

FINGER_CHANGE = 1e-3  # m: a smaller finger change needs no gripper phase
BLEND_TOLERANCE = 0.1  # rad (Euclidean, joint space): default farthest a blend passes from V
# Blend tolerances tried per vertex, as fractions of the tolerance asked for; after the last
# the vertex is an exact stop. A quarter keeps a blend where a tight corner is near contact.
BLEND_RETRIES = (1.0, 0.25)
# rad of path length between toppra grid points; on bench/data/planning_queries.json, 0.02
# shortened the durations by 0.01% and took 1.5x the compute.
GRID_STEP = 0.04
# Grid intervals per path piece, at least. On a blend the curvature rises and falls again
# (h'(tau) = 6 tau (1 - tau)) and toppra sees it only at grid points: with 4 per blend the
# acceleration between them was up to 1% over what toppra was given (a short blend of a
# crossed-arm path). On a short line the switch from accelerating to braking falls between
# grid points: 4 per line made a 1 cm motion 0.6% slower than the time-optimal one, 16 0.08%.
MIN_PIECE_INTERVALS = 16
PROBES_PER_INTERVAL = 8  # points per grid interval where the result is checked
# toppra gets the limits times this and the result is checked against the same, between
# grid points too, so that what even that check misses stays under the real limits. On the
# paths of bench/data/planning_queries.json, sampled at 2 kHz: without margin or check up
# to 1.3% over, with the check and no margin up to 0.003% over.
LIMIT_MARGIN = 0.999
MAX_GRID_POINTS = 2000  # per rest-to-rest run: bounds toppra's work on very long paths
_STRAIGHT = 1e-9  # |u_out - u_in| below this: the vertex is not a corner
_REVERSAL = 1e-6  # |u_out + u_in| below this: the path doubles back, stop there

Checker = Callable[[np.ndarray], bool]

# toppra logs a warning per numerical retry of its forward pass; the result is verified here.
logging.getLogger("toppra").setLevel(logging.ERROR)


class TimeParameterisedPath(Protocol):
    """What the planner and the benchmarks use of a time-parameterised path."""

    @property
    def duration(self) -> float: ...

    def sample(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def position_at(self, t: float) -> np.ndarray: ...


class PolynomialPath(AbstractGeometricPath):
    """A path q(s) made of polynomial pieces, in toppra's geometric-path interface.

    breaks (P+1,): piece boundaries in s; coeffs (P, n+1, D): piece i is
    q(s) = sum_j coeffs[i, j] (s - breaks[i])^j for s in [breaks[i], breaks[i+1]].
    """

    def __init__(self, breaks: np.ndarray, coeffs: np.ndarray) -> None:
        self.breaks = np.asarray(breaks, dtype=np.float64)
        self.coeffs = np.asarray(coeffs, dtype=np.float64)

    @property
    def dof(self) -> int:
        return int(self.coeffs.shape[2])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.breaks[0], self.breaks[-1]])

    @property
    def waypoints(self) -> tuple[np.ndarray, np.ndarray]:
        return self.breaks, self(self.breaks)

    def __call__(self, path_positions: float | np.ndarray, order: int = 0) -> np.ndarray:
        """q (order 0), dq/ds (1), d2q/ds2 (2)...: (D,) for a scalar s, else (n, D)."""
        scalar = np.ndim(path_positions) == 0
        s = np.atleast_1d(np.asarray(path_positions, dtype=np.float64))
        i = np.clip(np.searchsorted(self.breaks, s, side="right") - 1, 0, len(self.coeffs) - 1)
        x = (s - self.breaks[i])[:, None]
        c = self.coeffs[i]  # (n, deg+1, D)
        for _ in range(order):  # differentiate the coefficients
            c = c[:, 1:] * np.arange(1, c.shape[1])[None, :, None]
        out = np.zeros((len(s), self.dof))
        for j in range(c.shape[1] - 1, -1, -1):  # Horner
            out = out * x + c[:, j]
        return out[0] if scalar else out


def _blend_coeffs(v: np.ndarray, u_in: np.ndarray, u_out: np.ndarray, d: float) -> np.ndarray:
    """(5, D) coefficients of the blend at vertex v (D,), from P_a = v - d u_in to
    P_b = v + d u_out over s-length L = 2d. Its tangent turns smoothly,
    dq/ds = (1 - h) u_in + h u_out with h(tau) = 3 tau^2 - 2 tau^3, tau = (s - s_a) / L, so
    dq/ds is u_in then u_out at the ends and d2q/ds2 is 0 there: the path is C2 with the
    lines around it (toppra evaluates curvature at grid points, and a jump at a junction
    would leave one side unconstrained). |dq/ds| <= 1, the curve lies in the triangle
    (P_a, v, P_b), and its middle passes (3/16) d |u_out - u_in| from v."""
    du = u_out - u_in
    big_l = 2.0 * d
    zero = np.zeros_like(v)
    return np.array([v - d * u_in, u_in, zero, du / big_l**2, -du / (2.0 * big_l**3)])


BLEND_APPROACH = 3.0 / 16.0  # closest approach to the vertex / (d |u_out - u_in|)


def _blended_run(vertices: np.ndarray, d: np.ndarray) -> PolynomialPath:
    """Vertices (K, D) of one run, blend half-widths d (K,) (> 0 inside, ends ignored) ->
    the lines between the blends and the blends (``_blend_coeffs``) as one PolynomialPath."""
    breaks, coeffs = [0.0], []
    seg = np.diff(vertices, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    units = seg / lengths[:, None]
    zero = np.zeros(vertices.shape[1])
    for k in range(len(seg)):
        start_cut = d[k] if k > 0 else 0.0
        end_cut = d[k + 1] if k + 1 < len(seg) else 0.0
        line = lengths[k] - start_cut - end_cut
        if line > 1e-12:
            coeffs.append([vertices[k] + start_cut * units[k], units[k], zero, zero, zero])
            breaks.append(breaks[-1] + line)
        if k + 1 < len(seg):  # the blend at vertex k + 1
            coeffs.append(_blend_coeffs(vertices[k + 1], units[k], units[k + 1], d[k + 1]))
            breaks.append(breaks[-1] + 2.0 * d[k + 1])
    return PolynomialPath(np.array(breaks), np.array(coeffs))


def _gridpoints(path: PolynomialPath) -> np.ndarray:
    """Grid points: every piece junction, pieces split into steps of at most GRID_STEP."""
    lengths = np.diff(path.breaks)
    n = np.maximum(MIN_PIECE_INTERVALS, np.ceil(lengths / GRID_STEP)).astype(int)
    if n.sum() + 1 > MAX_GRID_POINTS:  # a very long path: coarser, junctions kept
        n = np.maximum(MIN_PIECE_INTERVALS, (n * MAX_GRID_POINTS / n.sum()).astype(int))
    parts = [b0 + (b1 - b0) * np.arange(k) / k
             for b0, b1, k in zip(path.breaks[:-1], path.breaks[1:], n, strict=True)]
    return np.concatenate([*parts, path.breaks[-1:]])


@dataclass(frozen=True)
class _Run:
    """One rest-to-rest piece of the trajectory: toppra's s(t) over a C1 PolynomialPath.

    s (N+1,) grid points; sd (N+1,) ds/dt there; t (N+1,) times from the run's start;
    u (N,) constant d2s/dt2 per grid interval; t0 absolute start time.
    """

    path: PolynomialPath
    s: np.ndarray
    sd: np.ndarray
    t: np.ndarray
    u: np.ndarray
    t0: float

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (n, D) at absolute ``times`` (n,), clamped to the run."""
        tau = np.clip(np.asarray(times, dtype=np.float64) - self.t0, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, len(self.u) - 1)
        dt = tau - self.t[i]
        u = self.u[i]
        sd = np.maximum(self.sd[i] + u * dt, 0.0)
        s = np.minimum(self.s[i] + self.sd[i] * dt + 0.5 * u * dt**2, self.s[-1])
        dq, ddq = self.path(s, 1), self.path(s, 2)
        return self.path(s), dq * sd[:, None], ddq * (sd**2)[:, None] + dq * u[:, None]

    def scaled(self, k: float) -> _Run:
        """The same motion k >= 1 times slower: qd / k, qdd / k^2."""
        return _Run(self.path, self.s, self.sd / k, self.t * k, self.u / k**2, self.t0)

    def at(self, t0: float) -> _Run:
        return _Run(self.path, self.s, self.sd, self.t, self.u, t0)


@dataclass(frozen=True)
class TimedPath:
    """Rest-to-rest runs, each through blended vertices; sample it with ``sample``.

    vertices (K, D): the polyline asked for; end (D,): its last vertex, reached exactly.
    stops: interior vertex indices where the motion stops exactly on the vertex (a blend
    there collided, or the path doubles back); blend_tolerance (K,): the tolerance each
    vertex's blend was built with (0 at stops and at the ends); deviation: the largest
    distance (rad) of the curve from the polyline, 0 when every vertex is a stop.
    """

    runs: tuple[_Run, ...]
    vertices: np.ndarray
    end: np.ndarray
    stops: tuple[int, ...]
    blend_tolerance: np.ndarray
    deviation: float

    @property
    def duration(self) -> float:
        return self.runs[-1].t0 + self.runs[-1].duration if self.runs else 0.0

    def _evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.asarray(times, dtype=np.float64)
        q = np.tile(self.end, (len(times), 1))
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        starts = np.array([r.t0 for r in self.runs])
        which = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(self.runs) - 1)
        for k, run in enumerate(self.runs):
            sel = (which == k) & (times <= run.t0 + run.duration)
            if sel.any():
                q[sel], qd[sel], qdd[sel] = run.evaluate(times[sel])
        return q, qd, qdd

    def sample(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """times (T,), q (T, D), qd (T, D), qdd (T, D): every ``period`` s or less, each
        run's end (the stops) included, the last point exactly at the end and at rest."""
        times = [np.zeros(1)]
        for run in self.runs:
            n = max(1, math.ceil(run.duration / period))
            times.append(run.t0 + run.duration * np.arange(1, n + 1) / n)
        times_arr = np.concatenate(times)
        q, qd, qdd = self._evaluate(times_arr)
        q[-1], qd[-1], qdd[-1] = self.end, 0.0, 0.0  # exact arrival, at rest
        return times_arr, q, qd, qdd

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (D,), at time t; at rest at the end after the duration."""
        if t >= self.duration:
            zero = np.zeros_like(self.end)
            return self.end.copy(), zero, zero.copy()
        q, qd, qdd = self._evaluate(np.array([t]))
        return q[0], qd[0], qdd[0]

    def position_at(self, t: float) -> np.ndarray:
        """q (D,) at time t (clamped to [0, duration])."""
        return self.state_at(t)[0]


def _distinct(path: np.ndarray) -> np.ndarray:
    """The path without repeated vertices (a zero-length segment has no direction)."""
    keep = [0] + [k for k in range(1, len(path))
                  if np.linalg.norm(path[k] - path[k - 1]) > 1e-12]
    return path[keep]


def _blend_widths(vertices: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Half-widths d (K,) of the blends whose closest approach to V is ``tol`` (K,),
    capped at half of each adjacent segment so neighbouring blends never overlap; 0 at the
    ends, where tol is 0, and where the path doubles back (no C1 blend turns through 180 deg)."""
    d = np.zeros(len(vertices))
    seg = np.diff(vertices, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    units = seg / lengths[:, None]
    for k in range(1, len(vertices) - 1):
        turn = float(np.linalg.norm(units[k] - units[k - 1]))
        if tol[k] <= 0 or np.linalg.norm(units[k] + units[k - 1]) < _REVERSAL:
            continue
        cap = 0.5 * min(lengths[k - 1], lengths[k])
        d[k] = cap if turn < _STRAIGHT else min(tol[k] / (BLEND_APPROACH * turn), cap)
    return d


def _blend_valid(vertices: np.ndarray, k: int, d: float, is_valid: Checker,
                 resolution: float) -> bool:
    """Every point of vertex k's blend of half-width d, at most ``resolution`` apart, passes
    ``is_valid``. |dq/ds| <= 1 on a blend (a convex combination of two unit vectors), so
    points ``resolution`` apart in s are at most that far apart in joint space."""
    u_in, u_out = (vertices[k] - vertices[k - 1], vertices[k + 1] - vertices[k])
    u_in, u_out = u_in / np.linalg.norm(u_in), u_out / np.linalg.norm(u_out)
    blend = PolynomialPath(np.array([0.0, 2.0 * d]),
                           _blend_coeffs(vertices[k], u_in, u_out, d)[None])
    n = max(2, math.ceil(2.0 * d / resolution) + 1)
    return all(is_valid(q) for q in blend(np.linspace(0.0, 2.0 * d, n)))


@functools.lru_cache(maxsize=8)
def _constraints(vel_limit: tuple[float, ...], acc_limit: tuple[float, ...]) -> tuple:
    """toppra's joint velocity and acceleration constraints, built once per set of limits
    (they hold no path state, and building one formats its limits: ~1 ms each)."""
    return (toppra.constraint.JointVelocityConstraint(np.array(vel_limit)),
            toppra.constraint.JointAccelerationConstraint(np.array(acc_limit)))


def _toppra_run(vertices: np.ndarray, d: np.ndarray, vel_limit: np.ndarray,
                acc_limit: np.ndarray) -> _Run | None:
    """toppra's time-optimal rest-to-rest s(t) over one blended run; None if it fails."""
    path = _blended_run(vertices, d)
    grid = _gridpoints(path)
    # A single line needs no margin: there toppra's constraints hold exactly between grid
    # points (constant joint acceleration per interval, monotone speed).
    margin = LIMIT_MARGIN if len(path.coeffs) > 1 else 1.0
    vel_limit, acc_limit = vel_limit * margin, acc_limit * margin
    constraints = _constraints(tuple(vel_limit.tolist()), tuple(acc_limit.tolist()))
    algo = toppra.algorithm.TOPPRA(list(constraints), path, gridpoints=grid,
                                   solver_wrapper="seidel")
    algo.compute_parameterization(0.0, 0.0)
    sd = algo.problem_data.sd_vec
    if algo.problem_data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok \
            or sd is None or not np.all(np.isfinite(sd)):
        return None
    sd = np.maximum(np.asarray(sd, dtype=np.float64), 0.0)
    ds = np.diff(grid)
    speed = sd[:-1] + sd[1:]
    if np.any(speed <= 0):
        return None
    # u and t from the velocities (toppra clips x slightly after its solve), so s(t) is
    # continuous and hits every grid point at its time.
    u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    t = np.concatenate([[0.0], np.cumsum(2.0 * ds / speed)])
    run = _Run(path, grid, sd, t, u, 0.0)
    # Limits where toppra does not enforce them exactly: slow down by the excess.
    frac = (np.arange(PROBES_PER_INTERVAL) / PROBES_PER_INTERVAL)[:, None]
    probe = np.concatenate([(t[:-1] + frac * np.diff(t)).ravel(), t[-1:]])
    _, qd, qdd = run.evaluate(probe)
    excess = max(float(np.max(np.abs(qd) / vel_limit)),
                 math.sqrt(float(np.max(np.abs(qdd) / acc_limit))))
    return run.scaled(excess) if excess > 1.0 else run


def parameterize(
    path: np.ndarray,
    vel_limit: np.ndarray,
    acc_limit: np.ndarray,
    is_valid: Checker,
    resolution: float,
    tolerance: float = BLEND_TOLERANCE,
) -> TimedPath:
    """Waypoints (K, D) -> TimedPath with |qd| <= vel_limit (D,), |qdd| <= acc_limit (D,).

    ``path`` is a polyline whose straight segments the caller has collision-checked;
    ``is_valid`` (D,) -> bool is the same checker and ``resolution`` (rad) its spacing, used
    to check the blends, which leave the segments by at most ``tolerance`` rad. A blend that
    fails is retried smaller, then replaced by an exact stop at its vertex (module
    docstring). Starts and ends at rest exactly at path[0] and path[-1].
    Raises RuntimeError when toppra cannot parameterise even the exact polyline.
    """
    vertices = _distinct(np.asarray(path, dtype=np.float64))
    end = np.asarray(path, dtype=np.float64)[-1].copy()
    k_all = len(vertices)
    tol = np.zeros(k_all)
    d = np.zeros(k_all)
    if k_all < 2:  # no motion: at rest on the goal
        return TimedPath((), vertices, end, (), tol, 0.0)
    for k in range(1, k_all - 1):
        for frac in BLEND_RETRIES:
            if tolerance <= 0:
                break
            t_k = np.zeros(k_all)
            t_k[k] = tolerance * frac
            dk = _blend_widths(vertices, t_k)[k]
            if dk <= 0:
                break  # a reversal: stop there
            if _blend_valid(vertices, k, dk, is_valid, resolution):
                tol[k], d[k] = tolerance * frac, dk
                break
    runs = _runs(vertices, d, vel_limit, acc_limit)
    if runs is None:  # toppra failed on a blended run: the exact polyline, rest to rest
        d[:] = 0.0
        tol[:] = 0.0
        runs = _runs(vertices, d, vel_limit, acc_limit)
        if runs is None:
            raise RuntimeError("toppra could not time-parameterise the exact polyline")
    seg = np.diff(vertices, axis=0)
    units = seg / np.linalg.norm(seg, axis=1)[:, None] if len(seg) else seg
    deviation = max((BLEND_APPROACH * d[k] * float(np.linalg.norm(units[k] - units[k - 1]))
                     for k in range(1, k_all - 1)), default=0.0)
    stops = tuple(k for k in range(1, k_all - 1) if d[k] == 0.0)
    return TimedPath(tuple(runs), vertices, end, stops, tol, deviation)


def _runs(vertices: np.ndarray, d: np.ndarray, vel_limit: np.ndarray,
          acc_limit: np.ndarray) -> list[_Run] | None:
    """The rest-to-rest runs between stops (vertices with d = 0), placed one after another."""
    cuts = [0] + [k for k in range(1, len(vertices) - 1) if d[k] == 0.0] + [len(vertices) - 1]
    runs: list[_Run] = []
    t0 = 0.0
    for a, b in itertools.pairwise(cuts):
        run = _toppra_run(vertices[a : b + 1], d[a : b + 1], vel_limit, acc_limit)
        if run is None:
            return None
        runs.append(run.at(t0))
        t0 += run.duration
    return runs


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
