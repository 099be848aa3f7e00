"""trajectory.parameterize (toppra through collision-checked blends) and with_gripper_phase.

The reference durations are the old rest-to-rest trapezoid's, in closed form here
(``rest_to_rest_duration``) so that the tests do not depend on the benchmark's copy of it.
The collision checkers are fakes: functions of the joint vector that say where an
obstacle would be, named as such.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from bi3d import robot
from bi3d.planning.trajectory import BLEND_TOLERANCE, parameterize, with_gripper_phase

V14 = np.tile(robot.JOINT_VELOCITY_LIMIT, 2)
A14 = np.tile(robot.JOINT_ACCELERATION_LIMIT, 2)
HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])
RES = 0.04
DENSE = 1e-3  # s between the dense samples the limits are checked at


def fake_checker_accepting_everything(q: np.ndarray) -> bool:
    """Fake collision checker: free space everywhere."""
    return True


def rest_to_rest_duration(path: np.ndarray, v: np.ndarray, a: np.ndarray) -> float:
    """The old trapezoid: each segment time-optimally from rest to rest, joints synchronised."""
    total = 0.0
    for p, q in itertools.pairwise(path):
        delta = np.abs(q - p)
        moving = delta > 1e-12
        if not moving.any():
            continue
        sd = float(np.min(v[moving] / delta[moving]))
        sdd = float(np.min(a[moving] / delta[moving]))
        total += 2.0 / math.sqrt(sdd) if sd**2 / sdd >= 1.0 else 1.0 / sd + sd / sdd
    return total


def random_path(seed: int, vertices: int = 6, step: float = 0.5) -> np.ndarray:
    """A seeded 14-D polyline of ``vertices`` points around home, inside the joint limits."""
    rng = np.random.default_rng(seed)
    lo, hi = np.tile(robot.JOINT_LOWER, 2), np.tile(robot.JOINT_UPPER, 2)
    pts = [HOME14]
    for _ in range(vertices - 1):
        pts.append(np.clip(pts[-1] + rng.normal(0.0, step / math.sqrt(14), 14), lo, hi))
    return np.array(pts)


def distance_to_polyline(q: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (n,) of each point q (n, D) to the polyline path (K, D)."""
    best = np.full(len(q), np.inf)
    for a, b in itertools.pairwise(path):
        ab = b - a
        t = np.clip((q - a) @ ab / (ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * ab), axis=1))
    return best


def dense_states(timed) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    times = np.arange(0.0, timed.duration, DENSE)
    q, qd, qdd = (np.array(x) for x in zip(*(timed.state_at(t) for t in times), strict=True))
    return times, q, qd, qdd


@pytest.mark.parametrize("seed", range(4))
def test_limits_hold_at_dense_samples(seed):
    path = random_path(seed)
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
    _, _, qd, qdd = dense_states(timed)
    assert np.all(np.abs(qd) <= V14 * (1 + 1e-9))
    assert np.all(np.abs(qdd) <= A14 * (1 + 1e-9))
    # The limits are used, not just respected: some joint runs at or near one of them.
    assert np.max(np.abs(qd) / V14) > 0.9 or np.max(np.abs(qdd) / A14) > 0.9
    _, _, s_qd, s_qdd = timed.sample(0.02)
    assert np.all(np.abs(s_qd) <= V14 * (1 + 1e-9)) and np.all(np.abs(s_qdd) <= A14 * (1 + 1e-9))


def test_scaled_limits_are_respected():
    """The planner passes scaled limits (velocity_scaling); a 7-D path works the same."""
    path = random_path(7)[:, :7]
    v, a = robot.JOINT_VELOCITY_LIMIT * 0.3, robot.JOINT_ACCELERATION_LIMIT * 0.5
    timed = parameterize(path, v, a, fake_checker_accepting_everything, RES)
    _, q, qd, qdd = dense_states(timed)
    assert q.shape[1] == 7
    assert np.all(np.abs(qd) <= v * (1 + 1e-9)) and np.all(np.abs(qdd) <= a * (1 + 1e-9))


def test_starts_and_ends_at_rest_exactly_on_start_and_goal():
    path = random_path(1)
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
    times, q, qd, qdd = timed.sample(0.02)
    assert times[0] == 0.0 and times[-1] == pytest.approx(timed.duration)
    assert np.all(np.diff(times) > 0) and np.diff(times).max() <= 0.02 + 1e-12
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])
    assert np.all(qd[0] == 0) and np.all(qd[-1] == 0) and np.all(qdd[-1] == 0)
    q0, qd0, _ = timed.state_at(0.0)
    np.testing.assert_allclose(q0, path[0], atol=1e-12)
    np.testing.assert_allclose(qd0, 0.0, atol=1e-12)
    # Just before the end it is still moving towards the goal, and slowly.
    q_end, qd_end, _ = timed.state_at(timed.duration - 1e-4)
    np.testing.assert_allclose(q_end, path[-1], atol=1e-5)
    assert np.all(np.abs(qd_end) < 0.01 * V14)
    np.testing.assert_array_equal(timed.position_at(timed.duration + 1.0), path[-1])


@pytest.mark.parametrize("tolerance", [BLEND_TOLERANCE, 0.03])
def test_passes_within_tolerance_of_every_vertex_and_near_the_polyline(tolerance):
    """The 14-D motion stays within ``tolerance`` of the checked polyline (so neither arm
    runs ahead of the other along it) and passes that close to every interior vertex."""
    path = random_path(2, vertices=8)
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES, tolerance)
    assert timed.stops == ()  # free space: every vertex blended
    _, q, _, _ = dense_states(timed)
    dev = distance_to_polyline(q, path)
    assert dev.max() <= tolerance + 1e-9
    assert timed.deviation <= tolerance + 1e-12 and dev.max() <= timed.deviation + 1e-9
    for v in path[1:-1]:
        assert np.linalg.norm(q - v, axis=1).min() <= tolerance + 1e-3  # dense sampling gap
    assert dev.max() > 0.2 * tolerance  # it does cut the corners


def test_duration_shorter_than_the_rest_to_rest_trapezoid_on_multi_vertex_paths():
    for seed in range(6):
        path = random_path(seed, vertices=5)
        timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
        assert timed.duration < 0.9 * rest_to_rest_duration(path, V14, A14), seed


def test_one_straight_segment_is_the_time_optimal_trapezoid():
    """On a single segment there is nothing to blend: toppra gives the time-optimal
    profile, the old trapezoid's duration."""
    for seed in range(3):
        path = random_path(seed, vertices=2, step=1.5)
        timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
        assert timed.duration == pytest.approx(rest_to_rest_duration(path, V14, A14), rel=2e-3)


def test_zero_tolerance_stops_at_every_vertex_like_the_trapezoid():
    path = random_path(3, vertices=5)
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES, tolerance=0.0)
    assert timed.stops == (1, 2, 3) and timed.deviation == 0.0
    assert timed.duration == pytest.approx(rest_to_rest_duration(path, V14, A14), rel=2e-3)
    _, q, _, _ = dense_states(timed)
    assert distance_to_polyline(q, path).max() < 1e-9


class FakeCheckerObstacleInsideCorner:
    """Fake collision checker: the straight segments are free, everything within ``radius``
    of vertex ``k`` that is off the polyline by more than ``clearance`` collides (an
    obstacle tucked into that corner). Counts the points it was asked about."""

    def __init__(self, path: np.ndarray, k: int, radius: float, clearance: float) -> None:
        self.path, self.vertex, self.radius, self.clearance = path, path[k], radius, clearance
        self.calls = 0

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        if np.linalg.norm(q - self.vertex) > self.radius:
            return True
        return bool(distance_to_polyline(q[None], self.path)[0] <= self.clearance)


def test_colliding_blend_falls_back_to_an_exact_stop_on_the_checked_path():
    path = random_path(4, vertices=5)
    # Close enough to vertex 2 to hold its blend, too far to touch the blends at 1 and 3.
    radius = 0.4 * min(np.linalg.norm(path[2] - path[1]), np.linalg.norm(path[3] - path[2]))
    checker = FakeCheckerObstacleInsideCorner(path, k=2, radius=radius, clearance=1e-9)
    timed = parameterize(path, V14, A14, checker, RES)
    assert checker.calls > 0
    assert timed.stops == (2,)  # only the corner with the obstacle
    assert timed.blend_tolerance[1] == BLEND_TOLERANCE == timed.blend_tolerance[3]
    assert timed.blend_tolerance[2] == 0.0
    _, q, qd, _ = timed.sample(0.02)
    # The motion stops on vertex 2 exactly, and never enters the obstacle.
    at = np.flatnonzero(np.all(q == path[2], axis=1))
    assert len(at) == 1 and np.all(qd[at[0]] == 0)
    _, dense_q, _, _ = dense_states(timed)
    assert all(checker(p) for p in dense_q)
    # Still faster than stopping everywhere: the other two corners are blended.
    assert timed.duration < rest_to_rest_duration(path, V14, A14)


def test_blend_that_collides_at_full_tolerance_is_retried_smaller():
    # A right-angle corner with long legs, so the full blend reaches the full tolerance.
    e0, e2 = np.eye(14)[0], np.eye(14)[2]
    path = np.array([HOME14, HOME14 + e0, HOME14 + e0 + e2])
    # Off the polyline by more than a third of the tolerance collides near vertex 1:
    # the full blend does not fit, a quarter-tolerance one does.
    checker = FakeCheckerObstacleInsideCorner(path, k=1, radius=1.0,
                                              clearance=BLEND_TOLERANCE / 3)
    timed = parameterize(path, V14, A14, checker, RES)
    assert timed.stops == ()
    assert timed.blend_tolerance[1] == pytest.approx(BLEND_TOLERANCE / 4)
    _, dense_q, _, _ = dense_states(timed)
    assert all(checker(p) for p in dense_q)


def test_path_that_doubles_back_stops_at_the_turn():
    a = HOME14.copy()
    b = a + 0.3
    path = np.array([a, b, a + 0.1])
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
    assert timed.stops == (1,)
    _, q, _, _ = dense_states(timed)
    assert distance_to_polyline(q, path).max() < 1e-9


def test_repeated_vertices_and_no_motion():
    path = random_path(6, vertices=3)
    doubled = np.array([path[0], path[1], path[1], path[2]])
    timed = parameterize(doubled, V14, A14, fake_checker_accepting_everything, RES)
    ref = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
    assert timed.duration == pytest.approx(ref.duration)
    still = parameterize(np.array([HOME14, HOME14]), V14, A14,
                         fake_checker_accepting_everything, RES)
    times, q, qd, _ = still.sample(0.02)
    assert still.duration == 0.0 and times.tolist() == [0.0]
    np.testing.assert_array_equal(q[0], HOME14)
    assert np.all(qd == 0)


def test_gripper_phase_runs_after_the_blended_motion():
    path = random_path(0, vertices=4)
    timed = parameterize(path, V14, A14, fake_checker_accepting_everything, RES)
    sampled = timed.sample(0.02)
    traj = with_gripper_phase(*sampled, closed=np.array([False, False]),
                              gripper_open=(False, True), gripper_duration=0.5,
                              sample_period=0.02)
    assert traj.joint_names == robot.all_joint_names()
    assert np.all(np.diff(traj.times) > 0)
    assert traj.times[-1] == pytest.approx(timed.duration + 0.5)
    moving = traj.times <= timed.duration
    # Fingers held open while the arms move, then the left closes with the arms at rest.
    assert np.all(traj.positions[moving, 14:] == robot.FINGER_OPEN_WIDTH)
    after = ~moving
    np.testing.assert_array_equal(traj.positions[after, :14],
                                  np.tile(path[-1], (after.sum(), 1)))
    assert np.all(traj.velocities[after, :14] == 0)
    np.testing.assert_allclose(traj.positions[-1, 14:16], robot.FINGER_CLOSED_WIDTH)
    np.testing.assert_allclose(traj.positions[-1, 16:], robot.FINGER_OPEN_WIDTH)
