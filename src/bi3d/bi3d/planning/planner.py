"""BimanualPlanner: one keypose pair -> one collision-free trajectory for both arms and grippers.

Pipeline of ``plan``: validate input -> mirror the scene in the collision world (holding
inferred, ignore-collision flags per arm) -> check the start, allowing the robot's existing
contacts with objects and the table up to ``start_contact_depth`` -> IK per arm
(collision-free goal over a few IK solutions) -> straight-line attempt, else OMPL
RRTConnect in 14-D -> simplify -> re-check every interpolated point ->
time-parameterise -> append the gripper action. As in PerAct/RLBench, the gripper action of
a keypose runs once the arms have arrived: each gripper holds its current command while the
arms move (fully closed when its fingers are closed, e.g. on a held object; else open),
then opens or closes at the goal. Every failure comes back as a PlanResult, never raised.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from bi3d import robot
from bi3d.planning.collision_world import CollisionWorld
from bi3d.planning.config import PlannerConfig
from bi3d.planning.holding import closed_grippers, set_scene
from bi3d.planning.ik import IKFailure, IKSolution, PandaIK
from bi3d.planning.rrt import (
    RRTConnectPlanner,
    first_invalid_point,
    interpolate,
    motion_valid,
    seed_ompl_once,
    simplify,
)
from bi3d.planning.trajectory import TimedPath, parameterize
from bi3d.types import BimanualKeyposeData, JointTrajectoryData, PrimitiveShape, SceneObjectState

N = robot.NUM_ARM_JOINTS
LOWER14 = np.concatenate([robot.JOINT_LOWER, robot.JOINT_LOWER])
UPPER14 = np.concatenate([robot.JOINT_UPPER, robot.JOINT_UPPER])
# Joint states a hair outside the limits (sensor noise, sim overshoot) are clamped; beyond
# this they are rejected as invalid input.
START_LIMIT_SLACK = 0.01  # rad
FINGER_CHANGE = 1e-3  # m: a smaller finger change needs no gripper phase


class PlanStatusCode(IntEnum):
    """Values equal bi3d_msgs/PlanStatus error-code constants."""

    NONE = 0
    INVALID_INPUT = 1
    IK_FAILED = 2
    GOAL_IN_COLLISION = 3
    START_IN_COLLISION = 4
    NO_PATH = 5
    NO_JOINT_STATE = 6
    UNKNOWN = 99


@dataclass
class PlanTiming:
    """Wall seconds per stage; ``check`` is the baseline's pair check (0 for plan())."""

    ik: float = 0.0
    solve: float = 0.0
    simplify: float = 0.0
    parameterise: float = 0.0
    check: float = 0.0

    @property
    def total(self) -> float:
        return self.ik + self.solve + self.simplify + self.parameterise + self.check


@dataclass
class PlanResult:
    """Outcome of one plan: a trajectory when ``status`` is NONE, else the failure.

    path: (K, 14) simplified waypoints; goal_q: (14,) IK goal; failed_arms: arms whose IK
    failed; colliding_bodies: body pairs at the failing start or goal configuration.
    """

    status: PlanStatusCode
    message: str = ""
    trajectory: JointTrajectoryData | None = None
    timing: PlanTiming = field(default_factory=PlanTiming)
    path: np.ndarray | None = None
    goal_q: np.ndarray | None = None
    failed_arms: tuple[str, ...] = ()
    colliding_bodies: list[tuple[str, str]] = field(default_factory=list)
    direct: bool = False  # solved by the straight line, RRTConnect not needed
    collision_checks: int = 0

    @property
    def ok(self) -> bool:
        return self.status == PlanStatusCode.NONE

    @property
    def duration(self) -> float:
        return float(self.trajectory.times[-1]) if self.trajectory is not None else 0.0


class _PlanFailedError(Exception):
    """Internal early exit carrying a finished PlanResult."""

    def __init__(self, result: PlanResult) -> None:
        super().__init__(result.message)
        self.result = result


class BimanualPlanner:
    """Plans both Pandas together in 14-D (left 7 joints, then right 7)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        seed_ompl_once(self.config.seed + 1)  # OMPL rejects seed 0
        self.world = CollisionWorld(contact_tolerance=self.config.contact_tolerance)
        self.ik = {arm: PandaIK(arm) for arm in robot.ARMS}
        res = self.config.checking_resolution
        self.rrt = RRTConnectPlanner(LOWER14, UPPER14, self.world.is_valid, res)
        self._fine_rrt: RRTConnectPlanner | None = None  # for thin-obstacle retries, lazily
        self._arm_rrt: dict[str, RRTConnectPlanner] = {}  # baseline's 7-D planners, lazily
        self.vel_limit = np.tile(robot.JOINT_VELOCITY_LIMIT, 2) * self.config.velocity_scaling
        self.acc_limit = (
            np.tile(robot.JOINT_ACCELERATION_LIMIT, 2) * self.config.acceleration_scaling
        )
        self._calls = 0

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ public API
    def plan(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: list[SceneObjectState],
    ) -> PlanResult:
        """Plan from the current joints to the keypose; never raises.

        joint_state_14: (14,) arm joints, left then right (robot.arm_joint_names()).
        finger_state: (4,) finger joints, left f1 f2, right f1 f2 (robot.finger_joint_names()).
        keypose: TCP targets, gripper open flags and ignore-collision flags per arm.
        objects: the scene's collision objects (held ones with their Attachment; holding the
            sim does not report, e.g. friction or two-handed grasps, is inferred from the
            fingers, see bi3d.planning.holding).
        The start may touch objects or the table it already touches (up to
        ``config.start_contact_depth`` deep): the motion may keep or leave those contacts,
        not deepen them. Only arm-arm and self-collision at the start, or deeper contacts,
        give START_IN_COLLISION.
        Returns a PlanResult whose trajectory has joint_names = robot.all_joint_names().
        """
        timing = PlanTiming()
        self._calls += 1
        try:
            return self._plan(joint_state_14, finger_state, keypose, objects, timing)
        except _PlanFailedError as f:
            f.result.timing = timing
            f.result.collision_checks = self.world.checks
            return f.result
        except Exception as e:  # a planner bug must not take the node down
            return PlanResult(
                PlanStatusCode.UNKNOWN,
                f"internal planner error: {type(e).__name__}: {e}\n{traceback.format_exc()}",
                timing=timing,
            )

    def plan_decoupled(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: list[SceneObjectState],
    ) -> PlanResult:
        """Baseline: plan each arm alone (other arm ignored), run both at once, check the pair.

        Fails with NO_PATH when the combined motion collides; same inputs as ``plan``.
        """
        timing = PlanTiming()
        try:
            return self._plan(joint_state_14, finger_state, keypose, objects, timing, True)
        except _PlanFailedError as f:
            f.result.timing = timing
            f.result.collision_checks = self.world.checks
            return f.result
        except Exception as e:
            return PlanResult(
                PlanStatusCode.UNKNOWN,
                f"internal planner error: {type(e).__name__}: {e}\n{traceback.format_exc()}",
                timing=timing,
            )

    # ------------------------------------------------------------------ stages
    def _plan(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: list[SceneObjectState],
        timing: PlanTiming,
        decoupled: bool = False,
    ) -> PlanResult:
        cfg = self.config
        self.world.checks = 0
        t = time.perf_counter()
        try:
            start, goal, fingers = self._prepare(joint_state_14, finger_state, keypose, objects)
        finally:
            timing.ik = time.perf_counter() - t

        direct = False
        if decoupled:
            path, sampled = self._decoupled_motion(start, goal, timing)
            t = time.perf_counter()
        else:
            # Thin obstacles can slip between checks ~resolution apart (a 2 cm wall vs. a
            # hand moving ~4 cm per 0.04 rad); every output point is checked too, and a
            # motion failing that is planned again at a quarter of the resolution.
            for refine, res in enumerate((cfg.checking_resolution, cfg.checking_resolution / 4)):
                path, direct = self._motion(start, goal, res, refine > 0, timing)
                t = time.perf_counter()
                sampled = parameterize(path, self.vel_limit, self.acc_limit).sample(
                    cfg.sample_period
                )
                if all(self.world.is_valid(q) for q in sampled[1]):
                    break
                timing.parameterise += time.perf_counter() - t
            else:
                raise _PlanFailedError(
                    PlanResult(
                        PlanStatusCode.NO_PATH,
                        "every path found collided between checks; lower checking_resolution",
                        goal_q=goal,
                    )
                )
        traj = self._trajectory(*sampled, fingers, keypose.gripper_open)
        timing.parameterise += time.perf_counter() - t
        return PlanResult(
            PlanStatusCode.NONE,
            "ok",
            trajectory=traj,
            timing=timing,
            path=path,
            goal_q=goal,
            direct=direct,
            collision_checks=self.world.checks,
        )

    def _motion(
        self, start: np.ndarray, goal: np.ndarray, res: float, fine: bool, timing: PlanTiming
    ) -> tuple[np.ndarray, bool]:
        """Straight line or RRTConnect at resolution ``res``, then simplified and re-checked."""
        cfg = self.config
        t = time.perf_counter()
        direct = motion_valid(start, goal, self.world.is_valid, res)
        if direct:
            raw = np.stack([start, goal])
        else:
            if fine and self._fine_rrt is None:
                self._fine_rrt = RRTConnectPlanner(LOWER14, UPPER14, self.world.is_valid, res)
            raw = (self._fine_rrt if fine else self.rrt).solve(start, goal, cfg.time_budget)
        timing.solve += time.perf_counter() - t
        if raw is None:
            raise _PlanFailedError(
                PlanResult(
                    PlanStatusCode.NO_PATH,
                    f"RRTConnect found no path within the time budget of {cfg.time_budget} s",
                    goal_q=goal,
                )
            )
        t = time.perf_counter()
        path = self._simplify_checked(raw, resolution=res)
        timing.simplify += time.perf_counter() - t
        return path, direct

    def _prepare(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: list[SceneObjectState],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validate, mirror the scene, check the start, IK: start, goal (14,), fingers (4,)."""
        start, fingers, targets = self._validate(joint_state_14, finger_state, keypose, objects)
        try:
            set_scene(self.world, objects, start, fingers)  # holding inferred at the start
        except ValueError as e:
            raise _PlanFailedError(PlanResult(PlanStatusCode.INVALID_INPUT, str(e))) from e
        self.world.set_ignore_collision(*keypose.ignore_collision)
        # The robot's resting contacts at the start (a hand on the object it just pushed,
        # a held object on the table) may persist along the motion but not deepen.
        if self.world.allow_start_contacts(start, self.config.start_contact_depth):
            raise _PlanFailedError(
                PlanResult(
                    PlanStatusCode.START_IN_COLLISION,
                    f"start configuration in collision: {self.world.describe(start)}",
                    colliding_bodies=self.world.collisions(start),
                )
            )
        goal = self._goal(start, targets)
        return start, goal, fingers

    def _validate(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: list[SceneObjectState],
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """Checked (start (14,), fingers (4,), [(position (3,), unit xyzw (4,))] per arm)."""

        def bad(text: str) -> _PlanFailedError:
            return _PlanFailedError(PlanResult(PlanStatusCode.INVALID_INPUT, text))

        try:
            q = np.asarray(joint_state_14, dtype=np.float64).reshape(2 * N)
            f = np.asarray(finger_state, dtype=np.float64).reshape(2 * robot.NUM_FINGER_JOINTS)
        except (ValueError, TypeError) as e:
            raise bad(f"joint state must be 14 arm joints and 4 finger joints: {e}") from e
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(f))):
            raise bad("joint state contains NaN or infinite values")
        names = robot.arm_joint_names()
        out = (q < LOWER14 - START_LIMIT_SLACK) | (q > UPPER14 + START_LIMIT_SLACK)
        if out.any():
            detail = ", ".join(f"{names[i]}={q[i]:.3f}" for i in np.flatnonzero(out))
            raise bad(f"joint state outside the joint limits: {detail}")
        q = np.clip(q, LOWER14, UPPER14)
        f = np.clip(f, robot.FINGER_CLOSED_WIDTH, robot.FINGER_OPEN_WIDTH)
        targets = []
        if len(keypose.poses) != 2 or len(keypose.gripper_open) != 2:
            raise bad("keypose must have a pose and a gripper flag per arm (left, right)")
        for arm, pose in zip(robot.ARMS, keypose.poses, strict=True):
            pos = np.asarray(pose.position, dtype=np.float64)
            quat = np.asarray(pose.orientation_xyzw, dtype=np.float64)
            if not np.all(np.isfinite(pos)):
                raise bad(f"{arm} keypose position contains NaN or infinite values")
            norm = float(np.linalg.norm(quat)) if np.all(np.isfinite(quat)) else float("nan")
            if not np.isfinite(norm) or norm < 1e-6:
                raise bad(f"{arm} keypose orientation is a zero or non-finite quaternion")
            targets.append((pos, quat / norm))
        for obj in objects:
            if not (
                np.all(np.isfinite(obj.pose.position))
                and np.all(np.isfinite(obj.pose.orientation_xyzw))
            ):
                raise bad(f"object {obj.name!r} pose contains NaN or infinite values")
            if float(np.linalg.norm(obj.pose.orientation_xyzw)) < 1e-6:
                raise bad(f"object {obj.name!r} has a zero quaternion")
            for prim in obj.primitives:
                need = {PrimitiveShape.BOX: 3, PrimitiveShape.SPHERE: 1, PrimitiveShape.CYLINDER: 2}
                dims = np.asarray(prim.dimensions, dtype=np.float64)
                if (
                    prim.shape not in need
                    or len(dims) < need[prim.shape]
                    or not np.all(np.isfinite(dims))
                    or np.any(dims[: need[prim.shape]] <= 0)
                ):
                    raise bad(
                        f"object {obj.name!r}: primitive {prim.shape!r} has invalid dimensions "
                        f"{tuple(prim.dimensions)}"
                    )
        return q, f, targets

    def _goal(self, start: np.ndarray, targets: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """A collision-free 14-D goal: IK per arm, trying a few solutions per arm if needed."""
        cfg = self.config
        gens = [
            self.ik[arm].solutions(
                pos, quat, start[i * N : (i + 1) * N], cfg.ik_restarts, cfg.seed * 2 + i
            )
            for i, (arm, (pos, quat)) in enumerate(zip(robot.ARMS, targets, strict=True))
        ]
        sols: list[list[np.ndarray]] = [[], []]
        exhausted: list[IKFailure | None] = [None, None]

        def more(i: int) -> bool:
            """Fetch the next IK solution of arm i; False when there is none."""
            if exhausted[i] is not None or len(sols[i]) >= cfg.ik_solutions:
                return False
            r = next(gens[i])
            if isinstance(r, IKSolution):
                sols[i].append(r.q)
                return True
            exhausted[i] = r
            return False

        for i in range(2):
            more(i)
        failed = [i for i in range(2) if not sols[i]]
        if failed:
            msgs = [exhausted[i].message for i in failed if exhausted[i] is not None]
            raise _PlanFailedError(
                PlanResult(
                    PlanStatusCode.IK_FAILED,
                    "; ".join(msgs),
                    failed_arms=tuple(robot.ARMS[i] for i in failed),
                )
            )
        first = np.concatenate([sols[0][0], sols[1][0]])
        tried: set[tuple[int, int]] = set()
        # Widen the pool of IK solutions of the arms in collision until a pair is free.
        while True:
            involved: set[int] = set()
            for a in range(len(sols[0])):
                for b in range(len(sols[1])):
                    if (a, b) in tried:
                        continue
                    tried.add((a, b))
                    goal = np.concatenate([sols[0][a], sols[1][b]])
                    if self.world.is_valid(goal):
                        return goal
                    bodies = {n for pair in self.world.collisions(goal) for n in pair}
                    involved |= {i for i, arm in enumerate(robot.ARMS) if f"{arm}_arm" in bodies}
            grown = [more(i) for i in sorted(involved or {0, 1})]
            if not any(grown) and not (involved and any(more(i) for i in (0, 1))):
                break
        raise _PlanFailedError(
            PlanResult(
                PlanStatusCode.GOAL_IN_COLLISION,
                f"goal configuration in collision ({len(tried)} IK solution pairs tried): "
                f"{self.world.describe(first)}",
                goal_q=first,
                colliding_bodies=self.world.collisions(first),
            )
        )

    def _simplify_checked(self, raw: np.ndarray, checker=None, resolution=None) -> np.ndarray:
        """Simplified path, re-checked point by point; the raw path when that fails."""
        check = checker or self.world.is_valid
        res = resolution or self.config.checking_resolution
        path = simplify(raw, check, res, self.config.simplify_shortcuts, self.config.seed)
        if first_invalid_point(path, check, res) is None:
            return path
        if first_invalid_point(raw, check, res) is None:
            return raw
        raise _PlanFailedError(
            PlanResult(
                PlanStatusCode.NO_PATH, "path failed the collision re-check at fine resolution"
            )
        )

    def _trajectory(
        self,
        times: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        fingers: np.ndarray,
        gripper_open: tuple[bool, bool],
    ) -> JointTrajectoryData:
        """Arms: times (T,), q/qd/qdd (T, 14); fingers (4,) measured, held at the current
        command while the arms move, then the gripper phase."""
        cfg = self.config
        target = np.repeat(
            [robot.FINGER_OPEN_WIDTH if o else robot.FINGER_CLOSED_WIDTH for o in gripper_open], 2
        )
        # Hold a closed gripper at the closed width, not at the measured one: on an object
        # wider than half the open width (a 4 cm cube) the measured width reads as "open" to
        # a binary gripper (the sim's threshold), which would drop the object mid-motion;
        # a position-controlled gripper also stops squeezing at its measured width.
        closed = np.array(list(closed_grippers(fingers).values()))  # left, right
        fingers = np.repeat(np.where(closed, robot.FINGER_CLOSED_WIDTH, robot.FINGER_OPEN_WIDTH), 2)
        f_pos = np.tile(fingers, (len(times), 1))
        f_zero = np.zeros_like(f_pos)
        positions = np.hstack([q, f_pos])
        velocities = np.hstack([qd, f_zero])
        accelerations = np.hstack([qdd, f_zero])
        if np.max(np.abs(target - fingers)) > FINGER_CHANGE:
            n = max(1, int(np.ceil(cfg.gripper_duration / cfg.sample_period)))
            s = np.arange(1, n + 1) / n
            g_times = times[-1] + s * cfg.gripper_duration
            g_f = fingers + s[:, None] * (target - fingers)
            g_fd = np.tile((target - fingers) / cfg.gripper_duration, (n, 1))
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

    # ------------------------------------------------------------------ baseline
    def _decoupled_motion(
        self, start: np.ndarray, goal: np.ndarray, timing: PlanTiming
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Each arm planned alone in 7-D (arm-arm contacts ignored), then both run at once
        from t = 0 and the pair is checked in 14-D. Returns (dense path (M, 14), samples)."""
        cfg = self.config
        res = cfg.checking_resolution
        timed_arms: list[TimedPath] = []
        for i, arm in enumerate(robot.ARMS):
            base = start.copy()

            def check(q7: np.ndarray, i: int = i, base: np.ndarray = base) -> bool:
                q = base.copy()
                q[i * N : (i + 1) * N] = q7
                return self.world.is_valid(q)

            self.world.check_arm_arm = False
            self._arm_check = check
            try:
                t = time.perf_counter()
                a, b = start[i * N : (i + 1) * N], goal[i * N : (i + 1) * N]
                if motion_valid(a, b, check, res):
                    raw = np.stack([a, b])
                else:
                    if arm not in self._arm_rrt:
                        self._arm_rrt[arm] = RRTConnectPlanner(
                            robot.JOINT_LOWER, robot.JOINT_UPPER, self._arm_checker, res
                        )
                    raw = self._arm_rrt[arm].solve(a, b, cfg.time_budget)
                timing.solve += time.perf_counter() - t
                if raw is None:
                    raise _PlanFailedError(
                        PlanResult(PlanStatusCode.NO_PATH, f"{arm} arm alone: no path in time")
                    )
                t = time.perf_counter()
                path = self._simplify_checked(raw, check, res)
                timing.simplify += time.perf_counter() - t
            finally:
                self.world.check_arm_arm = True
            t = time.perf_counter()
            timed_arms.append(parameterize(path, self.vel_limit[:N], self.acc_limit[:N]))
            timing.parameterise += time.perf_counter() - t
        # Both at once: sample so that consecutive 14-D points are at most ``res`` apart.
        t = time.perf_counter()
        duration = max(tp.duration for tp in timed_arms)
        step = res / float(np.linalg.norm(self.vel_limit))
        n = max(2, int(np.ceil(duration / step)) + 1)
        dense = np.array(
            [
                np.concatenate([timed_arms[0].position_at(s), timed_arms[1].position_at(s)])
                for s in np.linspace(0.0, duration, n)
            ]
        )
        bad = first_invalid_point(dense, self.world.is_valid, res)
        timing.check = time.perf_counter() - t
        if bad is not None:
            q_bad = interpolate(dense, res)[bad]
            raise _PlanFailedError(
                PlanResult(
                    PlanStatusCode.NO_PATH,
                    f"arms planned alone collide when run together: {self.world.describe(q_bad)}",
                    colliding_bodies=self.world.collisions(q_bad),
                )
            )
        t = time.perf_counter()
        n_out = max(2, int(np.ceil(duration / cfg.sample_period)) + 1)
        times = np.linspace(0.0, duration, n_out)
        states = [[tp.state_at(s) for s in times] for tp in timed_arms]
        q, qd, qdd = (
            np.array([np.concatenate([states[0][k][c], states[1][k][c]]) for k in range(n_out)])
            for c in range(3)
        )
        timing.parameterise += time.perf_counter() - t
        return dense, (times, q, qd, qdd)

    def _arm_checker(self, q7: np.ndarray) -> bool:
        """The 7-D planners' checker: routes to the arm being planned (set per call)."""
        return self._arm_check(q7)
