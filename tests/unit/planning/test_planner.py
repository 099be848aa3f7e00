"""BimanualPlanner: valid paths after simplification, limits, gripper placement, failure codes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import HOME14, OPEN_FINGERS, keypose
from scipy.spatial.transform import Rotation

from bi3d import robot
from bi3d.planning import BimanualPlanner, PlannerConfig, PlanStatusCode
from bi3d.planning.holding import set_scene
from bi3d.planning.rrt import interpolate, ompl_seed
from bi3d.types import Attachment, Pose, Primitive, PrimitiveShape, SceneObjectState

REPO = Path(__file__).resolve().parents[3]


def wall(name="wall", center=(0.6, 0.25, 0.75), size=(0.8, 0.02, 0.25)) -> SceneObjectState:
    """A low wall between the left hand at home and the table centre."""
    return SceneObjectState(
        name,
        Pose(np.array(center), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, size, Pose.identity())],
    )


BEHIND_WALL = keypose((0.5, 0.05, 0.75), (0.45, -0.45, 1.0))


def assert_trajectory_valid(planner, result, objects, ignore=(False, False)):
    traj = result.trajectory
    assert traj.joint_names == robot.all_joint_names()
    assert traj.times[0] == 0.0 and np.all(np.diff(traj.times) > 0)
    assert traj.positions.shape == (len(traj.times), 18) == traj.velocities.shape
    set_scene(planner.world, objects, traj.positions[0, :14], planner.world.fingers)
    planner.world.set_ignore_collision(*ignore)
    # Every point of the path interpolated at the checking resolution, and every
    # trajectory point, is collision-free.
    dense = interpolate(result.path, planner.config.checking_resolution)
    assert all(planner.world.is_valid(q) for q in dense)
    assert all(planner.world.is_valid(q) for q in traj.positions[:, :14])
    steps = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    assert steps.max() <= planner.config.checking_resolution + 1e-9
    # Limits: velocity from the samples, acceleration from finite differences.
    vmax = np.tile(robot.JOINT_VELOCITY_LIMIT, 2) * planner.config.velocity_scaling
    assert np.all(np.abs(traj.velocities[:, :14]) <= vmax + 1e-9)
    fd = np.diff(traj.positions[:, :14], axis=0) / np.diff(traj.times)[:, None]
    assert np.all(np.abs(fd) <= vmax * 1.001)
    amax = np.tile(robot.JOINT_ACCELERATION_LIMIT, 2)
    assert np.all(np.abs(traj.accelerations[:, :14]) <= amax + 1e-9)
    np.testing.assert_allclose(traj.positions[-1, :14], result.goal_q)


def test_plan_around_obstacle_path_valid_after_simplification(planner):
    objects = [wall()]
    r = planner.plan(HOME14, OPEN_FINGERS, BEHIND_WALL, objects)
    assert r.ok, r.message
    assert not r.direct  # the straight line hits the wall: RRTConnect had to work
    assert len(r.path) >= 3
    assert_trajectory_valid(planner, r, objects)
    assert r.timing.total > 0 and r.timing.solve > 0 and r.timing.ik > 0


def test_direct_motion_and_tcp_reaches_keypose(planner):
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert r.ok and r.direct
    assert_trajectory_valid(planner, r, [])
    for i, arm in enumerate(robot.ARMS):
        t = planner.ik[arm].kin.tcp_transform(r.trajectory.positions[-1, 7 * i : 7 * i + 7])
        assert np.linalg.norm(t[:3, 3] - kp.poses[i].position) < 1e-3


def test_velocity_scaling_slows_the_trajectory():
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85))
    fast = BimanualPlanner(PlannerConfig(velocity_scaling=1.0))
    slow = BimanualPlanner(PlannerConfig(velocity_scaling=0.25))
    try:
        rf, rs = (p.plan(HOME14, OPEN_FINGERS, kp, []) for p in (fast, slow))
        assert rf.ok and rs.ok and rs.duration > 1.5 * rf.duration
        assert_trajectory_valid(slow, rs, [])
    finally:
        fast.close()
        slow.close()


def test_gripper_closes_after_arrival(planner):
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85), gripper_open=(False, True))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert r.ok
    traj = r.trajectory
    arrive = np.flatnonzero(np.all(np.isclose(traj.positions[:, :14], r.goal_q), axis=1))[0]
    # Fingers hold while the arms move, then close at the goal; the right stays open.
    assert np.allclose(traj.positions[: arrive + 1, 14:], OPEN_FINGERS)
    assert np.allclose(traj.positions[-1, 14:16], robot.FINGER_CLOSED_WIDTH)
    assert np.allclose(traj.positions[-1, 16:], robot.FINGER_OPEN_WIDTH)
    assert traj.times[-1] - traj.times[arrive] == pytest.approx(planner.config.gripper_duration)
    assert np.allclose(traj.positions[arrive:, :14], r.goal_q)


def test_no_gripper_phase_when_state_unchanged(planner):
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert np.allclose(r.trajectory.positions[:, 14:], OPEN_FINGERS)
    assert np.allclose(r.trajectory.positions[-2, :14], r.goal_q) is False


def test_held_object_and_ignore_flag(planner):
    """Grasp pose inside an object: colliding unless that arm's ignore flag is set."""
    cube = SceneObjectState(
        "cube",
        Pose(np.array([0.5, 0.25, 0.9]), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, (0.05, 0.05, 0.05), Pose.identity())],
    )
    kp = keypose((0.5, 0.25, 0.86), (0.5, -0.25, 0.85))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [cube])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert ("cube", "left_arm") in r.colliding_bodies and "cube" in r.message
    kp_ignore = keypose((0.5, 0.25, 0.86), (0.5, -0.25, 0.85), ignore_collision=(True, False))
    r = planner.plan(HOME14, OPEN_FINGERS, kp_ignore, [cube])
    assert r.ok, r.message


# ---------------------------------------------------------------- failure codes


def test_status_values_equal_plan_status_msg():
    text = (REPO / "msgs" / "msg" / "PlanStatus.msg").read_text()
    consts = {m[0]: int(m[1]) for m in re.findall(r"^uint16 (\w+)=(\d+)", text, re.M)}
    assert consts == {c.name: c.value for c in PlanStatusCode}


@pytest.mark.parametrize(
    "q, fingers, kp",
    [
        (
            np.where(np.arange(14) == 3, np.nan, HOME14),
            OPEN_FINGERS,
            keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85)),
        ),
        (
            HOME14,
            OPEN_FINGERS,
            keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85), left_quat=np.zeros(4)),
        ),
        (HOME14, OPEN_FINGERS, keypose((np.nan, 0.25, 0.85), (0.5, -0.25, 0.85))),
        (HOME14[:7], OPEN_FINGERS, keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85))),
        (
            np.where(np.arange(14) == 3, 0.5, HOME14),
            OPEN_FINGERS,
            keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85)),
        ),
    ],
    ids=["nan_joint", "zero_quaternion", "nan_position", "wrong_shape", "outside_limits"],
)
def test_invalid_input(planner, q, fingers, kp):
    r = planner.plan(q, fingers, kp, [])
    assert r.status == PlanStatusCode.INVALID_INPUT and r.trajectory is None
    assert r.message


def test_invalid_object_is_invalid_input(planner):
    bad = SceneObjectState(
        "bad", Pose.identity(), [Primitive(PrimitiveShape.BOX, (0.1, -1.0, 0.1), Pose.identity())]
    )
    r = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85)), [bad])
    assert r.status == PlanStatusCode.INVALID_INPUT and "bad" in r.message


def test_ik_failed_names_the_arm(planner):
    r = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.25, 0.85), (2.5, -0.25, 0.85)), [])
    assert r.status == PlanStatusCode.IK_FAILED and r.failed_arms == ("right",)
    assert "right arm" in r.message and r.trajectory is None


def test_goal_in_collision_names_bodies(planner):
    # Both hands at the same point: the goal pair collides with each other.
    r = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.0, 0.85), (0.5, 0.0, 0.85)), [])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert ("left_arm", "right_arm") in r.colliding_bodies
    assert "left_arm" in r.message and "right_arm" in r.message


def test_start_in_collision(planner):
    start = HOME14.copy()
    # Left arm leaning ~12 cm into the table: far deeper than start_contact_depth (1 cm),
    # so the allowance for resting start contacts does not apply.
    start[1], start[3] = 1.6, -0.5
    r = planner.plan(start, OPEN_FINGERS, keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85)), [])
    assert r.status == PlanStatusCode.START_IN_COLLISION
    assert r.colliding_bodies == [("left_arm", "table")] and "table" in r.message


def test_no_path_within_time_budget():
    tiny = BimanualPlanner(PlannerConfig(time_budget=1e-6))
    try:
        r = tiny.plan(HOME14, OPEN_FINGERS, BEHIND_WALL, [wall()])
        assert r.status == PlanStatusCode.NO_PATH and "time budget" in r.message
        assert r.trajectory is None
    finally:
        tiny.close()


def test_internal_error_is_unknown_not_raised(planner):
    r = planner.plan(HOME14, OPEN_FINGERS, None, [])  # type: ignore[arg-type]
    assert r.status == PlanStatusCode.UNKNOWN and "internal planner error" in r.message


def test_held_object_attachment_in_plan(planner):
    """A tray held by the left hand is carried; the plan stays valid with it attached."""
    t = planner.ik["left"].kin.tcp_transform(robot.JOINT_HOME)
    tray = SceneObjectState(
        "held",
        Pose(t[:3, 3], np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, (0.04, 0.04, 0.04), Pose.identity())],
        Attachment.LEFT,
    )
    kp = keypose((0.5, 0.3, 0.95), (0.5, -0.25, 0.85), gripper_open=(False, True))
    r = planner.plan(HOME14, np.array([0.02, 0.02, 0.04, 0.04]), kp, [tray])
    assert r.ok, r.message
    assert_trajectory_valid(planner, r, [tray])


# ---------------------------------------------------------------- config


def test_a_planner_asking_for_another_seed_in_this_process_is_refused(planner):
    """OMPL takes a seed only before its first sample: a second seed would be ignored, so it
    is refused with a message that says what to do; the process's own seed is fine."""
    seed = ompl_seed()
    assert seed == planner.config.seed  # the first planner of the process set it
    with pytest.raises(ValueError, match=f"seeded with seed={seed}.*use seed={seed}"):
        BimanualPlanner(PlannerConfig(seed=seed + 1))
    BimanualPlanner(PlannerConfig(seed=seed, time_budget=0.5)).close()


@pytest.mark.parametrize(
    "kwargs, hint",
    [
        ({"time_budget": 0.0}, "time_budget"),
        ({"checking_resolution": 0.5}, "0.04 recommended"),
        ({"velocity_scaling": 1.5}, "fraction"),
        ({"seed": -1}, "non-negative"),
        ({"ik_restarts": 1.5}, "integer"),
        ({"blend_tolerance": -0.1}, "0 stops at every path vertex"),
    ],
)
def test_config_validation_says_how_to_fix(kwargs, hint):
    with pytest.raises(ValueError, match=hint):
        PlannerConfig(**kwargs)


# ---------------------------------------------------------------- contact-rich keyposes


def test_resting_start_contact_is_allowed_up_to_start_contact_depth(planner):
    """A hand resting 5 mm deep on the table (after a press) may lift off; with the
    allowance off (start_contact_depth=0) the same start is START_IN_COLLISION."""
    start = HOME14.copy()
    start[1], start[3] = 1.4544, -0.5  # fingers ~5 mm into the table top
    planner.world.set_objects([], start)
    depth = -min(c.distance for c in planner.world.contacts(start))
    assert 0.002 < depth < 0.009
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85))
    r = planner.plan(start, OPEN_FINGERS, kp, [])
    assert r.ok, r.message
    strict = BimanualPlanner(PlannerConfig(start_contact_depth=0.0))
    try:
        r = strict.plan(start, OPEN_FINGERS, kp, [])
        assert r.status == PlanStatusCode.START_IN_COLLISION
        assert r.colliding_bodies == [("left_arm", "table")]
    finally:
        strict.close()


def test_friction_grasp_not_reported_is_carried(planner):
    """A stick between the closed left fingers, not reported as attached, is inferred held:
    lifting it is planned; with the fingers open the same stick blocks the way."""
    t = planner.ik["left"].kin.tcp_transform(robot.JOINT_HOME)
    quat = Rotation.from_matrix(t[:3, :3]).as_quat()
    stick = SceneObjectState(
        "stick",
        Pose(t[:3, 3], quat),
        [Primitive(PrimitiveShape.BOX, (0.03, 0.02, 0.06), Pose.identity())],
    )
    kp = keypose((0.45, 0.35, 1.0), (0.5, -0.25, 0.85), gripper_open=(False, True))
    closed = np.array([0.01, 0.01, 0.04, 0.04])
    r = planner.plan(HOME14, closed, kp, [stick])
    assert r.ok, r.message
    assert planner.world.holders == {"stick": ("left",)}
    assert_trajectory_valid(planner, r, [stick])


def test_ignore_collision_lets_the_hand_touch_the_table(planner):
    """A grasp low over the table (fingertips 1 cm into it): GOAL_IN_COLLISION unless that
    arm's ignore flag is set (the flag covers the table, as in PerAct2/RLBench)."""
    low = (0.5, 0.25, robot.TABLE_TOP_HEIGHT + 0.0)
    r = planner.plan(HOME14, OPEN_FINGERS, keypose(low, (0.5, -0.25, 0.85)), [])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert ("left_arm", "table") in r.colliding_bodies
    kp = keypose(low, (0.5, -0.25, 0.85), ignore_collision=(True, False))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert r.ok, r.message


def test_closed_gripper_holds_its_command_not_its_measured_width(planner):
    """Fingers closed on a 4.1 cm cube read 0.0205 m, above half the open width: holding
    that width would command "open" to a binary gripper and drop the cube mid-motion."""
    kp = keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85), gripper_open=(True, False))
    r = planner.plan(HOME14, np.array([0.04, 0.04, 0.0205, 0.0205]), kp, [])
    assert r.ok, r.message
    f = r.trajectory.positions[:, 14:]
    assert np.allclose(f[:, :2], robot.FINGER_OPEN_WIDTH)
    assert np.allclose(f[:, 2:], robot.FINGER_CLOSED_WIDTH)  # closed throughout
    assert r.trajectory.times[-1] == pytest.approx(r.duration)
    assert np.allclose(r.trajectory.positions[-1, :14], r.goal_q)


def _tcp_gap(planner, goal_q) -> float:
    """Distance (m) between the two TCPs at a 14-D configuration."""
    left = planner.ik["left"].kin.tcp_transform(goal_q[:7])[:3, 3]
    right = planner.ik["right"].kin.tcp_transform(goal_q[7:])[:3, 3]
    return float(np.linalg.norm(left - right))


def test_goal_separation_frees_hands_that_meet_by_a_centimetre(planner):
    """Two hands 19 cm apart side by side touch (each hand is ~20 cm across its fingers):
    planned as given (goal_separation 0), GOAL_IN_COLLISION; by default the goal is planned
    with the targets moved apart by the least 5 mm step that frees it, and the result says
    by how much."""
    kp = keypose((0.5, 0.095, 0.9), (0.5, -0.095, 0.9))
    assert planner.config.goal_separation == 0.05  # the default
    exact = BimanualPlanner(PlannerConfig(goal_separation=0.0))
    try:
        assert exact.plan(HOME14, OPEN_FINGERS, kp, []).status == (
            PlanStatusCode.GOAL_IN_COLLISION)
    finally:
        exact.close()
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert r.ok, r.message
    assert r.goal_separation in [pytest.approx(d) for d in (0.005, 0.01, 0.015, 0.02)]
    assert "further apart" in r.message
    assert _tcp_gap(planner, r.goal_q) == pytest.approx(0.19 + r.goal_separation, abs=2e-3)
    assert_trajectory_valid(planner, r, [])
    # A goal that is free as given is planned as given.
    free = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.25, 0.85), (0.5, -0.25, 0.85)),
                        [])
    assert free.ok and free.goal_separation == 0.0 and free.message == "ok"
    # The next plan starts from its own targets again: the same touching pair, same answer.
    again = planner.plan(HOME14, OPEN_FINGERS, kp, [])
    assert again.ok and again.goal_separation == pytest.approx(r.goal_separation)
    # Hands 10 cm too close stay refused: 5 cm is the most the targets move.
    near = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.05, 0.9), (0.5, -0.05, 0.9)), [])
    assert near.status == PlanStatusCode.GOAL_IN_COLLISION
    assert "up to 5.0 cm further apart collided too" in near.message


def test_goal_separation_leaves_collisions_with_objects_alone(planner):
    """A hand inside an object is not the arms meeting: no target is moved."""
    cube = SceneObjectState(
        "cube",
        Pose(np.array([0.5, 0.25, 0.9]), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, (0.05, 0.05, 0.05), Pose.identity())],
    )
    r = planner.plan(HOME14, OPEN_FINGERS, keypose((0.5, 0.25, 0.86), (0.5, -0.25, 0.85)),
                     [cube])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert "further apart" not in r.message and r.goal_separation == 0.0


def test_goal_separation_stops_where_the_targets_leave_the_reach(planner):
    """Hands 4 cm apart in x near the right arm's reach: moving them apart pushes the
    right hand out of reach first, and the failure says so (not that 5 cm collided)."""
    r = planner.plan(HOME14, OPEN_FINGERS, keypose((0.62, 0.0, 0.85), (0.66, 0.0, 0.85)), [])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert r.message.endswith("0.5 cm further apart they were out of reach"), r.message
    assert "collided too" not in r.message


def test_hands_that_meet_inside_an_object_move_no_target(planner):
    """The touching hands of the test above, the left one inside a box as well: every IK
    pair collides with the box too, so moving the hands apart is not tried."""
    box = SceneObjectState(
        "box", Pose(np.array([0.5, 0.095, 0.9]), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, (0.12, 0.12, 0.12), Pose.identity())])
    kp = keypose((0.5, 0.095, 0.9), (0.5, -0.095, 0.9))
    r = planner.plan(HOME14, OPEN_FINGERS, kp, [box])
    assert r.status == PlanStatusCode.GOAL_IN_COLLISION
    assert "box" in r.message and "further apart" not in r.message


def test_separation_steps_reach_the_farthest_exactly():
    from bi3d.planning.goal_separation import separation_steps

    assert separation_steps(0.0) == []
    assert separation_steps(0.012) == [0.005, 0.01, 0.012]
    assert separation_steps(0.05)[-1] == 0.05 and len(separation_steps(0.05)) == 10
    assert separation_steps(0.003) == [0.003]


def test_goal_separation_is_validated():
    with pytest.raises(ValueError, match="goal_separation"):
        PlannerConfig(goal_separation=-0.01)
    with pytest.raises(ValueError, match="goal_separation"):
        PlannerConfig(goal_separation=0.5)
