"""The sim's trajectory checks: start against the current joints, the Panda's velocity and
acceleration limits, joint names, times; each refusal names its check and by how much, and
nothing moves (issue 15: a one-point trajectory 1 rad from the joints was executed)."""

from __future__ import annotations

import numpy as np
import pytest

from bi3d import robot
from bi3d.codes import TrajectoryErrorCode
from bi3d.sim.execution import (
    LIMIT_TOLERANCE,
    START_TOLERANCE,
    TrajectoryError,
    execute_trajectory,
    request_problem,
    validate_trajectory,
)
from bi3d.types import JointTrajectoryData

HOME = np.tile(robot.JOINT_HOME, 2)
ARM = robot.arm_joint_names()
VEL = np.tile(robot.JOINT_VELOCITY_LIMIT, 2)
ACC = np.tile(robot.JOINT_ACCELERATION_LIMIT, 2)


def _ramp(joint: int, distance: float, duration: float, points: int = 61,
          start: np.ndarray = HOME) -> JointTrajectoryData:
    """Rest-to-rest motion of one joint along a smooth (cosine) profile: peak velocity
    pi d / (2 T), peak acceleration pi^2 d / (2 T^2)."""
    t = np.linspace(0.0, duration, points)
    q = np.tile(start, (points, 1))
    q[:, joint] += distance * (1 - np.cos(np.pi * t / duration)) / 2
    return JointTrajectoryData(ARM, t, q)


def _code(traj: JointTrajectoryData, start: np.ndarray | None = HOME) -> TrajectoryError:
    with pytest.raises(TrajectoryError) as err:
        validate_trajectory(traj, start)
    return err.value


def test_a_smooth_motion_within_the_limits_passes():
    validate_trajectory(_ramp(1, 0.5, 2.0), HOME)
    validate_trajectory(JointTrajectoryData(ARM, np.array([0.0]), HOME[None]), HOME)


def test_a_first_point_away_from_the_joints_is_refused_with_the_gap():
    one_point = JointTrajectoryData(ARM, np.array([0.0]), (HOME + np.eye(14)[3] * 1.0)[None])
    err = _code(one_point)
    assert err.code == TrajectoryErrorCode.START_MISMATCH
    assert "left_panda_joint4" in str(err) and "1.0000 rad apart" in str(err)
    # Within the tolerance it is the same start; without a start it is not checked.
    near = JointTrajectoryData(ARM, np.array([0.0, 1.0]),
                               np.stack([HOME + START_TOLERANCE / 2, HOME]))
    validate_trajectory(near, HOME)
    validate_trajectory(one_point, None)


def test_velocity_beyond_the_limit_is_refused_by_how_much():
    # Peak velocity pi d / (2 T): d = 1 rad in 0.5 s gives 3.14 rad/s on joint 1 (2.175).
    err = _code(_ramp(0, 1.0, 0.5, points=201))
    assert err.code == TrajectoryErrorCode.VELOCITY_LIMIT
    assert "left_panda_joint1" in str(err) and "1.44x its limit 2.175" in str(err)
    # Given velocities are checked too, even where the positions alone would pass.
    traj = _ramp(8, 0.2, 2.0)
    traj.velocities = np.zeros_like(traj.positions)
    traj.velocities[30, 8] = -3.0
    err = _code(traj)
    assert err.code == TrajectoryErrorCode.VELOCITY_LIMIT and "right_panda_joint2" in str(err)


def test_acceleration_beyond_the_limit_is_refused_by_how_much():
    # Peak acceleration pi^2 d / (2 T^2): 0.3 rad in 0.5 s -> 5.9 rad/s^2, under joint 2's
    # 7.5; the same in 0.4 s -> 9.3 rad/s^2, 1.23x (velocity 1.18 rad/s is fine).
    validate_trajectory(_ramp(1, 0.3, 0.5), HOME)
    err = _code(_ramp(1, 0.3, 0.4))
    assert err.code == TrajectoryErrorCode.ACCELERATION_LIMIT
    assert "left_panda_joint2" in str(err) and "1.23x its limit 7.500" in str(err)
    # A jump from rest: two points 0.1 rad apart in 0.05 s (2 rad/s, under the velocity
    # limit) is 80 rad/s^2 at the start.
    jump = JointTrajectoryData(ARM, np.array([0.0, 0.05]), np.stack([HOME, HOME + 0.1]))
    assert _code(jump).code == TrajectoryErrorCode.ACCELERATION_LIMIT
    traj = _ramp(1, 0.2, 2.0)
    traj.accelerations = np.zeros_like(traj.positions)
    traj.accelerations[5, 13] = 25.0
    err = _code(traj)
    assert err.code == TrajectoryErrorCode.ACCELERATION_LIMIT and "right_panda_joint7" in str(err)


def test_sampling_never_fails_a_motion_at_the_limits():
    """The difference quotients are bounded by the true maximum however the motion is
    sampled: a cosine ramp tuned to sit exactly at joint 1's acceleration limit passes at
    any spacing, even uneven, and fails 5% faster."""
    d = 0.4  # peak velocity sqrt(d A / 2) = 1.7 rad/s, under joint 1's 2.175
    duration = np.pi * np.sqrt(d / (2 * ACC[0]))  # peak acceleration = limit
    rng = np.random.default_rng(0)
    for points in (3, 7, 40, 500):
        t = np.sort(np.concatenate([[0.0, duration], rng.uniform(0, duration, points - 2)]))
        q = np.tile(HOME, (points, 1))
        q[:, 0] += d * (1 - np.cos(np.pi * t / duration)) / 2
        validate_trajectory(JointTrajectoryData(ARM, t, q), HOME)
    err = _code(_ramp(0, d, duration / 1.05, points=400))
    assert err.code == TrajectoryErrorCode.ACCELERATION_LIMIT
    assert LIMIT_TOLERANCE < 0.05


def test_joint_order_is_free_names_map_the_columns():
    traj = _ramp(2, 0.4, 2.0)
    order = np.random.default_rng(1).permutation(14)
    shuffled = JointTrajectoryData([ARM[i] for i in order], traj.times, traj.positions[:, order])
    validate_trajectory(shuffled, HOME)
    # A start mismatch is still found through the names.
    moved = shuffled.positions.copy()
    moved[:, list(order).index(5)] += 0.5
    err = _code(JointTrajectoryData(shuffled.joint_names, traj.times, moved))
    assert err.code == TrajectoryErrorCode.START_MISMATCH and "left_panda_joint6" in str(err)


@pytest.mark.parametrize(("change", "code"), [
    (dict(joint_names=[*ARM[:13], "elbow"]), TrajectoryErrorCode.BAD_JOINT_NAMES),
    (dict(joint_names=[*ARM[:13], ARM[0]]), TrajectoryErrorCode.BAD_JOINT_NAMES),
    (dict(times=np.array([0.0, 1.0, 1.0])), TrajectoryErrorCode.BAD_TIMES),
    (dict(times=np.array([0.0, 2.0, 1.0])), TrajectoryErrorCode.BAD_TIMES),
    (dict(times=np.array([-1.0, 1.0, 2.0])), TrajectoryErrorCode.BAD_TIMES),
    (dict(times=np.array([0.0, 1.0, 200.0])), TrajectoryErrorCode.BAD_TIMES),
    (dict(times=np.array([0.0, 1.0])), TrajectoryErrorCode.BAD_SHAPE),
    (dict(velocities=np.zeros((3, 13))), TrajectoryErrorCode.BAD_SHAPE),
    (dict(accelerations=np.full((3, 14), np.inf)), TrajectoryErrorCode.NOT_FINITE),
])
def test_names_shapes_and_times(change, code):
    kw = dict(joint_names=ARM, times=np.array([0.0, 1.0, 2.0]), positions=np.tile(HOME, (3, 1)))
    kw.update(change)
    assert _code(JointTrajectoryData(**kw)).code == code


def test_requests_outside_an_episode_or_stamped_before_the_observation():
    assert request_problem(False, 0, 0).code == TrajectoryErrorCode.NO_EPISODE
    stale = request_problem(True, 5 * 10**9, 7 * 10**9)
    assert stale.code == TrajectoryErrorCode.STALE and "2.000 s before" in str(stale)
    assert request_problem(True, 8 * 10**9, 7 * 10**9) is None
    assert request_problem(True, 0, 7 * 10**9) is None  # unstamped


def test_a_refused_trajectory_moves_nothing(scene):
    scene.build()
    before = scene.joint_positions()
    jump = JointTrajectoryData(ARM, np.array([0.0]), (before + 1.0 * np.eye(14)[0])[None])
    with pytest.raises(TrajectoryError) as err:
        execute_trajectory(scene, jump)
    assert err.value.code == TrajectoryErrorCode.START_MISMATCH
    assert np.array_equal(scene.joint_positions(), before)
    # From where the arms are, the same motion profile runs.
    execute_trajectory(scene, _ramp(0, 0.2, 1.0, start=before))
    assert abs(scene.joint_positions()[0] - (before[0] + 0.2)) < 0.02
