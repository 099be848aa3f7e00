"""planner_node at topic level: a keypose in, a collision-free trajectory out; bad input
gets an error code on plan_status and the node keeps serving."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from bi3d import robot
from bi3d.geometry import matrix_to_quaternion
from bi3d.planning import CollisionWorld
from bi3d.planning.kinematics import PandaKinematics
from bi3d.types import BimanualKeyposeData, JointStateData, Pose
from bi3d_msgs.msg import BimanualKeypose, PlanStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until

from .probe import TopicProbe

HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])


def _reachable_keypose(step: int) -> BimanualKeyposeData:
    """TCP poses of a configuration near home: reachable and collision-free."""
    q = HOME14 + np.tile([0.2, 0.15, 0.0, 0.2, 0.0, -0.1, 0.0], 2)
    poses = []
    for i, arm in enumerate(robot.ARMS):
        t = PandaKinematics(arm).tcp_transform(q[7 * i:7 * i + 7])
        poses.append(Pose(t[:3, 3], matrix_to_quaternion(t[:3, :3])))
    return BimanualKeyposeData(tuple(poses), (False, True), (False, False),
                               episode_id="planner-test", step=step, policy_name="test")


@pytest.fixture
def planner(tmp_path):
    node = NodeProcess("planner", ["-p", "time_budget:=5.0", "-p", "require_observation:=false"],
                       tmp_path / "planner.log")
    probe = TopicProbe()
    probe.subscribe(JointTrajectory, topics.JOINT_TRAJECTORY, qos.COMMAND)
    probe.subscribe(PlanStatus, topics.PLAN_STATUS, qos.STATUS)
    yield probe, node
    probe.close()
    assert node.stop() == 0, node.log()


def test_keypose_gives_a_collision_free_trajectory_and_bad_input_an_error(planner):
    probe, node = planner
    names = robot.all_joint_names()
    positions = np.concatenate([HOME14, np.full(4, robot.FINGER_OPEN_WIDTH)])
    joint_pub = probe.publisher(JointState, topics.JOINT_STATES, qos.SENSOR)
    keypose_pub = probe.publisher(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
    probe.wait_for_subscribers(topics.KEYPOSE)
    probe.wait_for_subscribers(topics.JOINT_STATES)

    # Sensor QoS is best effort: keep publishing the joint state, as a robot driver would.
    state_msg = conv.joint_state_to_msg(JointStateData(names, positions), 0.0)
    probe.node.create_timer(0.05, lambda: joint_pub.publish(state_msg))
    wait_until(lambda: "planner ready" in node.log(), 30, "the planner to start")

    # 1. Invalid input: NaN position -> INVALID_INPUT, no trajectory.
    bad = conv.keypose_to_msg(_reachable_keypose(step=0))
    bad.left_pose.position.x = float("nan")
    keypose_pub.publish(bad)
    status = probe.wait_for_messages(topics.PLAN_STATUS, 1)[0]
    assert status.error_code == PlanStatus.INVALID_INPUT
    assert "left_pose" in status.error_msg
    # 2. Unreachable target -> IK_FAILED naming the arm.
    far = _reachable_keypose(step=1)
    far.poses[1].position[:] = [3.0, -2.0, 2.0]
    keypose_pub.publish(conv.keypose_to_msg(far))
    status = probe.wait_for_messages(topics.PLAN_STATUS, 2, timeout=60)[1]
    assert status.error_code == PlanStatus.IK_FAILED, status.error_msg
    assert "right" in status.error_msg
    assert probe.messages(topics.JOINT_TRAJECTORY) == []
    # 3. A reachable keypose -> one trajectory, every point collision-free.
    keypose_pub.publish(conv.keypose_to_msg(_reachable_keypose(step=2)))
    status = probe.wait_for_messages(topics.PLAN_STATUS, 3, timeout=60)[2]
    assert status.error_code == PlanStatus.NONE, status.error_msg
    assert status.step == 2 and status.trajectory_duration > 0
    traj = conv.trajectory_from_msg(probe.wait_for_messages(topics.JOINT_TRAJECTORY, 1)[0])
    assert traj.joint_names == names
    np.testing.assert_allclose(traj.positions[0, :14], HOME14, atol=1e-6)
    world = CollisionWorld()
    try:
        world.set_objects([], HOME14)
        invalid = [i for i, q in enumerate(traj.positions[:, :14]) if not world.is_valid(q)]
    finally:
        world.close()
    assert invalid == []
    # The fingers close for the left arm (keypose left_open False) at the end.
    assert traj.positions[-1, 14] < 0.01 and traj.positions[-1, 16] > 0.03
    # 4. Hands side by side 19 cm apart touch: planned with the targets moved apart
    #    (goal_separation, 5 cm at most by default), and the status says by how much.
    down = np.array([1.0, 0.0, 0.0, 0.0])
    touching = BimanualKeyposeData(
        (Pose(np.array([0.5, 0.095, 0.9]), down), Pose(np.array([0.5, -0.095, 0.9]), down)),
        (True, True), (False, False), episode_id="planner-test", step=3, policy_name="test")
    keypose_pub.publish(conv.keypose_to_msg(touching))
    status = probe.wait_for_messages(topics.PLAN_STATUS, 4, timeout=60)[3]
    assert status.error_code == PlanStatus.NONE, status.error_msg
    assert "cm further apart" in status.error_msg and status.step == 3
