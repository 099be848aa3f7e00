"""The baseline bench_planning.py measures BimanualPlanner against: plan each arm alone.

Each arm is planned in 7-D with the other arm ignored (held at its start, arm-arm contacts
not checked), both motions are run at once from t = 0, and only then is the pair checked
in 14-D: it fails with NO_PATH when the arms collide when run together (crossed arms,
FIELD-NOTES). It is not part of the product planner; it reuses the planner's stages
(``prepare``, ``simplify_checked``, ``trajectory``) so that only the motion differs.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from bi3d import robot
from bi3d.planning import BimanualPlanner, PlanResult, PlanStatusCode, PlanTiming
from bi3d.planning.collision_world import ARM_BODY, CollisionWorld
from bi3d.planning.planner import PlanFailedError, Sampled
from bi3d.planning.rrt import RRTConnectPlanner, first_invalid_point, interpolate, motion_valid
from bi3d.planning.trajectory import TimedPath, parameterize

N = robot.NUM_ARM_JOINTS
ARM_PAIR = frozenset(ARM_BODY.values())


def valid_ignoring_the_other_arm(world: CollisionWorld, q14: np.ndarray) -> bool:
    """Collision-free at q14 (14,) except for contacts between the two arms."""
    return not any({c.body_a, c.body_b} != ARM_PAIR for c in world.contacts(q14))


class DecoupledBaseline:
    """The baseline's motion stage: ``planner.plan_with(baseline.motion, ...)`` takes the
    same inputs and gives the same PlanResult as ``BimanualPlanner.plan``; only the motion
    differs (each arm planned alone, both run at once, the pair checked); never raises."""

    def __init__(self, planner: BimanualPlanner) -> None:
        self.planner = planner
        self._arm_rrt: dict[str, RRTConnectPlanner] = {}  # 7-D planners, lazily
        # The 7-D planners' checker is fixed at construction; each call routes it to the
        # arm being planned, with the other arm at that call's start.
        self._arm_check: Callable[[np.ndarray], bool] = lambda q7: True

    def _arm_path(
        self, i: int, start: np.ndarray, goal: np.ndarray, timing: PlanTiming
    ) -> TimedPath:
        """Arm i alone in 7-D from start to goal (14,), the other arm held at its start."""
        p, arm, res = self.planner, robot.ARMS[i], self.planner.config.checking_resolution
        base = start.copy()

        def check(q7: np.ndarray) -> bool:
            q = base.copy()
            q[i * N : (i + 1) * N] = q7
            return valid_ignoring_the_other_arm(p.world, q)

        self._arm_check = check
        t = time.perf_counter()
        a, b = start[i * N : (i + 1) * N], goal[i * N : (i + 1) * N]
        if motion_valid(a, b, check, res):
            raw = np.stack([a, b])
        else:
            if arm not in self._arm_rrt:
                self._arm_rrt[arm] = RRTConnectPlanner(
                    robot.JOINT_LOWER, robot.JOINT_UPPER, self._arm_checker, res, p.config.seed
                )
            raw = self._arm_rrt[arm].solve(a, b, p.config.time_budget)
        timing.solve += time.perf_counter() - t
        if raw is None:
            raise PlanFailedError(
                PlanResult(PlanStatusCode.NO_PATH, f"{arm} arm alone: no path in time")
            )
        t = time.perf_counter()
        path = p.simplify_checked(raw, check, res)
        timing.simplify += time.perf_counter() - t
        t = time.perf_counter()
        timed = parameterize(path, p.vel_limit[:N], p.acc_limit[:N], check, res,
                             p.config.blend_tolerance)
        timing.parameterise += time.perf_counter() - t
        return timed

    def motion(
        self, start: np.ndarray, goal: np.ndarray, timing: PlanTiming
    ) -> tuple[np.ndarray, Sampled, bool]:
        """Both arms' lone motions run at once from t = 0, the pair checked in 14-D.
        Returns (dense path (M, 14), sampled (times, q, qd, qdd))."""
        p = self.planner
        res = p.config.checking_resolution
        timed_arms = [self._arm_path(i, start, goal, timing) for i in range(len(robot.ARMS))]
        # Both at once: sample so that consecutive 14-D points are at most ``res`` apart.
        t = time.perf_counter()
        duration = max(tp.duration for tp in timed_arms)
        step = res / float(np.linalg.norm(p.vel_limit))
        n = max(2, int(np.ceil(duration / step)) + 1)
        dense = np.array(
            [
                np.concatenate([timed_arms[0].position_at(s), timed_arms[1].position_at(s)])
                for s in np.linspace(0.0, duration, n)
            ]
        )
        bad = first_invalid_point(dense, p.world.is_valid, res)
        timing.check = time.perf_counter() - t
        if bad is not None:
            q_bad = interpolate(dense, res)[bad]
            raise PlanFailedError(
                PlanResult(
                    PlanStatusCode.NO_PATH,
                    f"arms planned alone collide when run together: {p.world.describe(q_bad)}",
                    colliding_bodies=p.world.collisions(q_bad),
                )
            )
        t = time.perf_counter()
        n_out = max(2, int(np.ceil(duration / p.config.sample_period)) + 1)
        times = np.linspace(0.0, duration, n_out)
        states = [[tp.state_at(s) for s in times] for tp in timed_arms]
        q, qd, qdd = (
            np.array([np.concatenate([states[0][k][c], states[1][k][c]]) for k in range(n_out)])
            for c in range(3)
        )
        timing.parameterise += time.perf_counter() - t
        return dense, (times, q, qd, qdd), False

    def _arm_checker(self, q7: np.ndarray) -> bool:
        """The 7-D planners' checker: the arm being planned by the current call."""
        return self._arm_check(q7)
