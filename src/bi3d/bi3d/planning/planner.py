"""BimanualPlanner: one keypose pair -> one collision-free trajectory for both arms and grippers.

Pipeline of ``plan``: validate input -> mirror the scene in the collision world (holding
inferred, ignore-collision flags per arm) -> check the start, allowing the robot's existing
contacts with objects and the table up to ``start_contact_depth`` -> IK per arm
(collision-free goal over a few IK solutions; where only the two arms meet, the hands'
targets moved apart up to ``goal_separation``) -> straight-line attempt, else OMPL
RRTConnect in 14-D -> simplify -> re-check every interpolated point ->
time-parameterise (toppra, blending through vertices where the blend is collision-free)
-> append the gripper action. As in PerAct/RLBench, the gripper action of
a keypose runs once the arms have arrived: each gripper holds its current command while the
arms move (fully closed when its fingers are closed, e.g. on a held object; else open),
then opens or closes at the goal. Every failure comes back as a PlanResult, never raised.

``run`` (failures as results) and the stages ``prepare``, ``simplify_checked`` and
``trajectory`` are public for planners built from the same parts (the plan-each-arm-alone
baseline of bench/decoupled_baseline.py).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from bi3d import robot
from bi3d.codes import PlanStatusCode  # shared with the nodes and the evaluator
from bi3d.planning.collision_world import CollisionWorld
from bi3d.planning.config import PlannerConfig
from bi3d.planning.goal_separation import (
    between_arms_only,
    separated,
    separation_note,
    separation_steps,
)
from bi3d.planning.holding import closed_grippers, set_scene
from bi3d.planning.ik import IKFailure, IKSolution, PandaIK
from bi3d.planning.rrt import (
    Checker,
    RRTConnectPlanner,
    first_invalid_point,
    motion_valid,
    seed_ompl,
    simplify,
)
from bi3d.planning.trajectory import TimeParameterisedPath, parameterize, with_gripper_phase
from bi3d.planning.validation import LOWER14, UPPER14, InvalidInputError, Target, validate_request
from bi3d.types import BimanualKeyposeData, JointTrajectoryData, SceneObjectState

N = robot.NUM_ARM_JOINTS
# A time-parameterised path sampled at the control period: times (T,), q, qd, qdd (T, 14).
Sampled = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass
class PlanTiming:
    """Wall seconds per stage; ``check`` is the decoupled baseline's pair check (0 for plan())."""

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
    # m the hands' targets were moved apart to free a goal where the arms met
    # (PlannerConfig.goal_separation); 0 when the keypose was planned as given.
    goal_separation: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == PlanStatusCode.NONE

    @property
    def duration(self) -> float:
        return float(self.trajectory.times[-1]) if self.trajectory is not None else 0.0


@dataclass(frozen=True)
class PreparedGoal:
    """What ``prepare`` makes of a request: the configurations a motion connects."""

    start: np.ndarray  # (14,) arm joints, left then right
    goal: np.ndarray  # (14,) collision-free IK goal
    fingers: np.ndarray  # (4,) finger joints at the start
    separation: float = 0.0  # m the hands' targets were moved apart (see _separated_goal)


# A motion stage: (start (14,), goal (14,), timing) -> (path (K, 14), sampled, direct).
Motion = Callable[[np.ndarray, np.ndarray, "PlanTiming"], tuple[np.ndarray, Sampled, bool]]


class PlanFailedError(Exception):
    """A stage's early exit carrying its finished PlanResult; ``run`` returns that result."""

    def __init__(self, result: PlanResult) -> None:
        super().__init__(result.message)
        self.result = result


class GoalInCollisionError(PlanFailedError):
    """GOAL_IN_COLLISION from the IK goal search; ``arms_meet``: some IK solution pair
    collided only arm against arm (what moving the hands apart can free)."""

    def __init__(self, result: PlanResult, arms_meet: bool) -> None:
        super().__init__(result)
        self.arms_meet = arms_meet


class BimanualPlanner:
    """Plans both Pandas together in 14-D (left 7 joints, then right 7)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        """Raises ValueError when another planner of this process seeded OMPL differently
        (OMPL's RNG is process-wide and takes a seed only once, see PlannerConfig.seed)."""
        self.config = config or PlannerConfig()
        seed_ompl(self.config.seed)  # first: refuse a conflicting seed before taking resources
        self.world = CollisionWorld(contact_tolerance=self.config.contact_tolerance)
        self.ik = {arm: PandaIK(arm) for arm in robot.ARMS}
        res = self.config.checking_resolution
        self.rrt = RRTConnectPlanner(LOWER14, UPPER14, self.world.is_valid, res, self.config.seed)
        self._fine_rrt: RRTConnectPlanner | None = None  # for thin-obstacle retries, lazily
        self.vel_limit = np.tile(robot.JOINT_VELOCITY_LIMIT, 2) * self.config.velocity_scaling
        self.acc_limit = (
            np.tile(robot.JOINT_ACCELERATION_LIMIT, 2) * self.config.acceleration_scaling
        )

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ public API
    def plan(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: Sequence[SceneObjectState],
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
        return self.plan_with(self._checked_motion, joint_state_14, finger_state, keypose,
                              objects)

    def plan_with(
        self,
        motion: Motion,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: Sequence[SceneObjectState],
    ) -> PlanResult:
        """``plan`` with another motion stage (e.g. a benchmark's baseline); never raises.

        Validation, scene, start check and IK goal (``prepare``), then ``motion(start, goal,
        timing)`` -> (path (K, 14), (times, q, qd, qdd) sampled, direct), then the trajectory
        with its gripper phase (``solved``). A PlanFailedError raised anywhere becomes its
        result (with the timing and checks so far), any other exception an UNKNOWN result:
        a planner bug must not take the node down.
        """
        timing = PlanTiming()
        self.world.checks = 0
        try:
            prepared = self.prepare(joint_state_14, finger_state, keypose, objects, timing)
            path, sampled, direct = motion(prepared.start, prepared.goal, timing)
            result = self.solved(sampled, prepared.fingers, keypose, path, prepared.goal,
                                 timing, direct)
            if prepared.separation:
                result.goal_separation = prepared.separation
                result.message = (f"ok, with the hands' targets {100 * prepared.separation:.1f}"
                                  " cm further apart: at the keypose the arms collided")
            return result
        except PlanFailedError as f:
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
    def _checked_motion(
        self, start: np.ndarray, goal: np.ndarray, timing: PlanTiming
    ) -> tuple[np.ndarray, Sampled, bool]:
        """The product motion: straight line or RRTConnect, simplified, every sample checked."""
        cfg = self.config
        # Thin obstacles can slip between checks ~resolution apart (a 2 cm wall vs. a hand
        # moving ~4 cm per 0.04 rad); every output point is checked too, and a motion
        # failing that is planned again at a quarter of the resolution.
        for refine, res in enumerate((cfg.checking_resolution, cfg.checking_resolution / 4)):
            path, direct = self._motion(start, goal, res, refine > 0, timing)
            t = time.perf_counter()
            sampled = self.parameterise(path, res).sample(cfg.sample_period)
            if all(self.world.is_valid(q) for q in sampled[1]):
                break
            timing.parameterise += time.perf_counter() - t
        else:
            raise PlanFailedError(
                PlanResult(
                    PlanStatusCode.NO_PATH,
                    "every path found collided between checks; lower checking_resolution",
                    goal_q=goal,
                )
            )
        timing.parameterise += time.perf_counter() - t
        return path, sampled, direct

    def parameterise(self, path: np.ndarray, resolution: float) -> TimeParameterisedPath:
        """The checked path (K, 14) in time: toppra through collision-checked blends at the
        vertices (trajectory.parameterize, with this planner's world and limits). A method so
        that a benchmark's baseline planner can put another parameterisation in its place
        (bench/trapezoid_baseline.py, the old stop-at-every-vertex trapezoid)."""
        return parameterize(path, self.vel_limit, self.acc_limit, self.world.is_valid,
                            resolution, self.config.blend_tolerance)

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
                self._fine_rrt = RRTConnectPlanner(
                    LOWER14, UPPER14, self.world.is_valid, res, cfg.seed
                )
            raw = (self._fine_rrt if fine else self.rrt).solve(start, goal, cfg.time_budget)
        timing.solve += time.perf_counter() - t
        if raw is None:
            raise PlanFailedError(
                PlanResult(
                    PlanStatusCode.NO_PATH,
                    f"RRTConnect found no path within the time budget of {cfg.time_budget} s",
                    goal_q=goal,
                )
            )
        t = time.perf_counter()
        path = self.simplify_checked(raw, self.world.is_valid, res)
        timing.simplify += time.perf_counter() - t
        return path, direct

    def prepare(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: Sequence[SceneObjectState],
        timing: PlanTiming,
    ) -> PreparedGoal:
        """Validate, mirror the scene, check the start, IK (``plan``'s arguments). Adds its
        time to ``timing.ik``; raises PlanFailedError."""
        t = time.perf_counter()
        try:
            return self._prepare(joint_state_14, finger_state, keypose, objects)
        finally:
            timing.ik += time.perf_counter() - t

    def _prepare(
        self,
        joint_state_14: np.ndarray,
        finger_state: np.ndarray,
        keypose: BimanualKeyposeData,
        objects: Sequence[SceneObjectState],
    ) -> PreparedGoal:
        try:
            start, fingers, targets = validate_request(
                joint_state_14, finger_state, keypose, objects
            )
        except InvalidInputError as e:
            raise PlanFailedError(PlanResult(PlanStatusCode.INVALID_INPUT, str(e))) from e
        try:
            set_scene(self.world, objects, start, fingers)  # holding inferred at the start
        except ValueError as e:  # the world refuses an object (a duplicate name, no shape)
            raise PlanFailedError(PlanResult(PlanStatusCode.INVALID_INPUT, str(e))) from e
        self.world.set_ignore_collision(*keypose.ignore_collision)
        # The robot's resting contacts at the start (a hand on the object it just pushed,
        # a held object on the table) may persist along the motion but not deepen.
        if self.world.allow_start_contacts(start, self.config.start_contact_depth):
            raise PlanFailedError(
                PlanResult(
                    PlanStatusCode.START_IN_COLLISION,
                    f"start configuration in collision: {self.world.describe(start)}",
                    colliding_bodies=self.world.collisions(start),
                )
            )
        goal, separation = self._separated_goal(start, targets)
        return PreparedGoal(start, goal, fingers, separation)

    def _separated_goal(self, start: np.ndarray,
                        targets: list[Target]) -> tuple[np.ndarray, float]:
        """``_goal`` and 0; but where some IK solution pair collided only arm against arm,
        the goal of the targets moved apart (``separated``) by the least of
        ``separation_steps`` that frees it, and that distance. A learned policy's two hands
        meet a centimetre or two too close where the demos pass near each other (a
        handover, both hands at one box): the nearest free goal serves the intent better
        than stopping. Otherwise the first failure stands, its message saying what the
        separations met."""
        try:
            return self._goal(start, targets), 0.0
        except GoalInCollisionError as failure:
            if not failure.arms_meet:
                raise
            original = failure
        distances = separation_steps(self.config.goal_separation)
        if not distances:
            raise original
        collided = 0.0
        for distance in distances:
            try:
                return self._goal(start, separated(targets, distance)), distance
            except GoalInCollisionError:
                collided = distance
            except PlanFailedError:  # out of reach: further apart is no better
                original.result.message += separation_note(collided, distance)
                raise original from None
        original.result.message += separation_note(collided)
        raise original

    def _goal(self, start: np.ndarray, targets: list[Target]) -> np.ndarray:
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
            raise PlanFailedError(
                PlanResult(
                    PlanStatusCode.IK_FAILED,
                    "; ".join(msgs),
                    failed_arms=tuple(robot.ARMS[i] for i in failed),
                )
            )
        first = np.concatenate([sols[0][0], sols[1][0]])
        tried: set[tuple[int, int]] = set()
        arms_meet = False  # some pair collided only arm against arm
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
                    pairs = self.world.collisions(goal)
                    arms_meet = arms_meet or between_arms_only(pairs)
                    bodies = {n for pair in pairs for n in pair}
                    involved |= {i for i, arm in enumerate(robot.ARMS) if f"{arm}_arm" in bodies}
            grown = [more(i) for i in sorted(involved or {0, 1})]
            if not any(grown) and not (involved and any(more(i) for i in (0, 1))):
                break
        raise GoalInCollisionError(
            PlanResult(
                PlanStatusCode.GOAL_IN_COLLISION,
                f"goal configuration in collision ({len(tried)} IK solution pairs tried): "
                f"{self.world.describe(first)}",
                goal_q=first,
                colliding_bodies=self.world.collisions(first),
            ),
            arms_meet,
        )

    def simplify_checked(self, raw: np.ndarray, is_valid: Checker, resolution: float) -> np.ndarray:
        """Simplified ``raw`` (K, D) path, re-checked point by point at ``resolution`` with
        ``is_valid``; the raw path when the simplified one fails; PlanFailedError if both do."""
        path = simplify(raw, is_valid, resolution, self.config.simplify_shortcuts, self.config.seed)
        if first_invalid_point(path, is_valid, resolution) is None:
            return path
        if first_invalid_point(raw, is_valid, resolution) is None:
            return raw
        raise PlanFailedError(
            PlanResult(
                PlanStatusCode.NO_PATH, "path failed the collision re-check at fine resolution"
            )
        )

    def solved(
        self,
        sampled: Sampled,
        fingers: np.ndarray,
        keypose: BimanualKeyposeData,
        path: np.ndarray,
        goal: np.ndarray,
        timing: PlanTiming,
        direct: bool = False,
    ) -> PlanResult:
        """The successful result of a motion: ``sampled`` = (times (T,), q, qd, qdd (T, 14))
        of the arms, ``fingers`` (4,) measured at the start. The trajectory runs over
        robot.all_joint_names(), with the keypose's gripper phase after arrival
        (with_gripper_phase); building it counts as time parameterisation."""
        t = time.perf_counter()
        closed = np.array(list(closed_grippers(fingers).values()))  # left, right
        cfg = self.config
        trajectory = with_gripper_phase(*sampled, closed, keypose.gripper_open,
                                        cfg.gripper_duration, cfg.sample_period)
        timing.parameterise += time.perf_counter() - t
        return PlanResult(PlanStatusCode.NONE, "ok", trajectory=trajectory, timing=timing,
                          path=path, goal_q=goal, direct=direct,
                          collision_checks=self.world.checks)
