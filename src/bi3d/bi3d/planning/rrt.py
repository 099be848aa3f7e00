"""Joint-space path planning: OMPL RRTConnect, fine motion checks, shortcut simplification.

Paths are ``(K, D)`` arrays of waypoints joined by straight joint-space segments; a segment
is valid when every point at most ``resolution`` apart (Euclidean, rad) along it is.

OMPL's RNG is process-wide and ``ou.RNG.setSeed`` only takes effect before the first sample
(FIELD-NOTES), so the seed is a property of the process: ``seed_ompl`` sets it once (every
planner calls it with its seed) and refuses a different seed later, instead of silently
ignoring it. A process that repeats the same calls repeats the same plans. Shortcutting
uses its own numpy seed per call.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

Checker = Callable[[np.ndarray], bool]

_process_seed: int | None = None  # the seed OMPL's RNG got in this process


def ompl_seed() -> int | None:
    """The seed of this process's OMPL RNG, None before the first planner."""
    return _process_seed


def seed_ompl(seed: int) -> None:
    """Seed OMPL's process-wide RNG with ``seed`` (>= 0) before its first sample.

    Again with the same seed: nothing to do. With another seed: ValueError, because OMPL
    would ignore it (its RNG takes a seed only before sampling) and plans would not be
    those of the seed asked for.
    """
    global _process_seed
    if _process_seed is None:
        ou.setLogLevel(ou.LOG_WARN)
        ou.RNG.setSeed(int(seed) + 1)  # OMPL rejects seed 0
        _process_seed = int(seed)
    elif int(seed) != _process_seed:
        raise ValueError(
            f"OMPL's random generator was seeded with seed={_process_seed} by the first planner "
            f"of this process and cannot be re-seeded, so seed={seed} would not be honoured: "
            f"use seed={_process_seed} for every planner in this process, or a new process"
        )


def _bisection_order(n: int) -> np.ndarray:
    """Indices 1..n in coarse-to-fine order, so a collision mid-segment is found early."""
    order, seen, step = [], set(), 1 << max(0, math.ceil(math.log2(max(n, 1))))
    while step >= 1:
        for i in range(step, n + 1, step):
            if i not in seen:
                seen.add(i)
                order.append(i)
        step //= 2
    return np.array(order, dtype=np.int64)


def segment_points(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """Points (n, D) along a->b, excluding a, including b, at most ``resolution`` apart."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))
    t = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
    return a + t * (b - a)


def motion_valid(a: np.ndarray, b: np.ndarray, is_valid: Checker, resolution: float) -> bool:
    """True when every point of a->b (a excluded) at ``resolution`` is valid."""
    pts = segment_points(a, b, resolution)
    return all(is_valid(pts[i - 1]) for i in _bisection_order(len(pts)))


def interpolate(path: np.ndarray, resolution: float) -> np.ndarray:
    """Path (K, D) -> dense path (M, D) with consecutive points at most ``resolution`` apart."""
    parts = [path[:1]]
    for a, b in itertools.pairwise(path):
        parts.append(segment_points(a, b, resolution))
    return np.concatenate(parts)


def first_invalid_point(path: np.ndarray, is_valid: Checker, resolution: float) -> int | None:
    """Index into ``interpolate(path)`` of the first invalid point, or None: the re-check."""
    for i, q in enumerate(interpolate(path, resolution)):
        if not is_valid(q):
            return i
    return None


class RRTConnectPlanner:
    """OMPL RRTConnect over a box of joint limits, D = len(lower).

    ``seed`` goes to ``seed_ompl`` (process-wide; ValueError when it conflicts).
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        is_valid: Checker,
        resolution: float,
        seed: int,
    ) -> None:
        seed_ompl(seed)
        self.dim = len(lower)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.space = ob.RealVectorStateSpace(self.dim)
        bounds = ob.RealVectorBounds(self.dim)
        for i in range(self.dim):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        dim = self.dim

        def check(state: object) -> bool:
            q = np.fromiter((state[i] for i in range(dim)), dtype=np.float64, count=dim)
            return bool(is_valid(q))  # OMPL's nanobind checker needs a Python bool

        self._check = check
        self.si.setStateValidityChecker(check)
        # OMPL's resolution is a fraction of the space's extent; convert from radians.
        self.si.setStateValidityCheckingResolution(resolution / self.si.getMaximumExtent())
        self.si.setup()

    def _state(self, q: np.ndarray) -> object:
        s = self.si.allocState()
        for i, v in enumerate(q):
            s[i] = float(v)
        return s

    def solve(self, start: np.ndarray, goal: np.ndarray, time_budget: float) -> np.ndarray | None:
        """Waypoints (K, D) from start to goal, or None when no exact solution in time."""
        pdef = ob.ProblemDefinition(self.si)
        pdef.setStartAndGoalStates(self._state(start), self._state(goal))
        planner = og.RRTConnect(self.si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        planner.solve(float(time_budget))  # OMPL 2.0 wants a float
        if not pdef.hasExactSolution():
            return None
        states = pdef.getSolutionPath().getStates()
        path = np.array([[s[i] for i in range(self.dim)] for s in states])
        path[0], path[-1] = start, goal  # exact endpoints (OMPL copies them, bit-equal anyway)
        return path


def simplify(
    path: np.ndarray,
    is_valid: Checker,
    resolution: float,
    shortcuts: int,
    seed: int,
) -> np.ndarray:
    """Shorten a valid path (K, D): greedy vertex reduction, then random shortcuts.

    Greedy: from each kept vertex jump to the farthest later vertex it sees directly.
    Shortcuts: join two random points on different segments when the straight line is valid.
    """
    if len(path) <= 2:
        return path.copy()
    kept, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not motion_valid(path[i], path[j], is_valid, resolution):
            j -= 1
        kept.append(path[j])
        i = j
    out = np.array(kept)
    rng = np.random.default_rng(seed)
    for _ in range(shortcuts):
        if len(out) <= 2:
            break
        seg_len = np.linalg.norm(np.diff(out, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        s1, s2 = np.sort(rng.uniform(0.0, cum[-1], size=2))
        k1, k2 = np.searchsorted(cum, [s1, s2], side="right") - 1
        k1, k2 = min(k1, len(out) - 2), min(k2, len(out) - 2)
        if k1 == k2:
            continue
        p1 = out[k1] + (s1 - cum[k1]) / max(seg_len[k1], 1e-12) * (out[k1 + 1] - out[k1])
        p2 = out[k2] + (s2 - cum[k2]) / max(seg_len[k2], 1e-12) * (out[k2 + 1] - out[k2])
        if motion_valid(p1, p2, is_valid, resolution):
            out = np.concatenate([out[: k1 + 1], [p1, p2], out[k2 + 1 :]])
    # Drop vertices that the shortcuts made collinear or coincident.
    keep = [0]
    for k in range(1, len(out) - 1):
        a, b, c = out[keep[-1]], out[k], out[k + 1]
        ab, bc = b - a, c - b
        if np.linalg.norm(ab) < 1e-9:
            continue
        cos = float(ab @ bc) / max(np.linalg.norm(ab) * np.linalg.norm(bc), 1e-12)
        if cos < 1.0 - 1e-9:
            keep.append(k)
    keep.append(len(out) - 1)
    return out[keep]
