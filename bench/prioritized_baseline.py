"""The baseline bench_planning_suite.py measures BimanualPlanner against: prioritised planning.

One arm is planned first in 7-D with the other standing at its start, then the other arm
in 7-D around it, with the first arm standing at its goal; the two motions run one after
the other, so both checks together cover the whole motion and arm-arm contacts are checked
(unlike decoupled_baseline.py, whose arms ignore each other while planned). Both orders are
tried, left first, then right first. Prioritised planning is incomplete where the arms
must move at once (each arm's goal blocks the other's path), which is what the joint 14-D
search is for.

It is not part of the product planner; it reuses the planner's stages (``prepare``,
``simplify_checked``, the planner's time parameterisation) so that only the motion differs.
"""

from __future__ import annotations

import time

import numpy as np

from bi3d import robot
from bi3d.planning import BimanualPlanner, PlanResult, PlanStatusCode, PlanTiming
from bi3d.planning.planner import PlanFailedError, Sampled
from bi3d.planning.rrt import RRTConnectPlanner, motion_valid

N = robot.NUM_ARM_JOINTS


class PrioritizedBaseline:
    """``planner.plan_with(baseline.motion, ...)``: the same inputs and result type as
    ``BimanualPlanner.plan``; only the motion differs (one arm, then the other)."""

    def __init__(self, planner: BimanualPlanner) -> None:
        self.planner = planner
        self._rrt: dict[int, RRTConnectPlanner] = {}  # 7-D planners per arm, lazily
        self._check = lambda q7: True  # routed per call: the arm planned, the other fixed

    def _checker(self, q7: np.ndarray) -> bool:
        return self._check(q7)

    def _arm_path(self, i: int, fixed: np.ndarray, a: np.ndarray, b: np.ndarray,
                  timing: PlanTiming) -> np.ndarray | None:
        """Arm i's 7-D path (K, 7) from a to b with the whole robot at ``fixed`` (14,) but
        arm i; None when none is found within the time budget."""
        p, res = self.planner, self.planner.config.checking_resolution

        def check(q7: np.ndarray) -> bool:
            q = fixed.copy()
            q[i * N:(i + 1) * N] = q7
            return p.world.is_valid(q)

        self._check = check
        t = time.perf_counter()
        if motion_valid(a, b, check, res):
            raw = np.stack([a, b])
        else:
            if i not in self._rrt:
                self._rrt[i] = RRTConnectPlanner(robot.JOINT_LOWER, robot.JOINT_UPPER,
                                                 self._checker, res, p.config.seed)
            raw = self._rrt[i].solve(a, b, p.config.time_budget)
        timing.solve += time.perf_counter() - t
        if raw is None:
            return None
        t = time.perf_counter()
        try:
            path = p.simplify_checked(raw, check, res)
        except PlanFailedError:
            path = None
        timing.simplify += time.perf_counter() - t
        return path

    def _in_order(self, first: int, start: np.ndarray, goal: np.ndarray,
                  timing: PlanTiming) -> np.ndarray | None:
        """The 14-D path (K, 14): arm ``first`` moves, then the other; None if either fails."""
        second = 1 - first
        sl = [slice(i * N, (i + 1) * N) for i in range(2)]
        path_a = self._arm_path(first, start, start[sl[first]], goal[sl[first]], timing)
        if path_a is None:
            return None
        after = start.copy()
        after[sl[first]] = goal[sl[first]]
        path_b = self._arm_path(second, after, start[sl[second]], goal[sl[second]], timing)
        if path_b is None:
            return None
        rows = []
        for q7 in path_a:
            q = start.copy()
            q[sl[first]] = q7
            rows.append(q)
        for q7 in path_b[1:]:
            q = after.copy()
            q[sl[second]] = q7
            rows.append(q)
        return np.array(rows)

    def motion(self, start: np.ndarray, goal: np.ndarray,
               timing: PlanTiming) -> tuple[np.ndarray, Sampled, bool]:
        """Left first, else right first; (path (K, 14), sampled (times, q, qd, qdd), False)."""
        p = self.planner
        for first in (0, 1):
            path = self._in_order(first, start, goal, timing)
            if path is not None:
                t = time.perf_counter()
                sampled = p.parameterise(path, p.config.checking_resolution).sample(
                    p.config.sample_period)
                timing.parameterise += time.perf_counter() - t
                return path, sampled, False
        raise PlanFailedError(PlanResult(
            PlanStatusCode.NO_PATH, "prioritised: no path with either arm first in time"))
