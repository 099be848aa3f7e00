"""bi3d_ros.conversions: round trips of every type and clear errors for bad messages."""

from __future__ import annotations

import numpy as np
import pytest

from bi3d.robot import all_joint_names
from bi3d.samples import sample_keypose, sample_observation
from bi3d.types import JointTrajectoryData
from bi3d_ros import conversions as conv


def test_observation_round_trip_keeps_every_field():
    obs = sample_observation(seed=3, index=1, image_size=32)
    back = conv.observation_from_msg(conv.observation_to_msg(obs))
    assert (back.episode_id, back.step, back.task, back.variation, back.instruction) == (
        obs.episode_id, obs.step, obs.task, obs.variation, obs.instruction)
    assert back.stamp == pytest.approx(obs.stamp)
    for a, b in zip(obs.cameras, back.cameras, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_allclose(a.intrinsics, b.intrinsics)
        np.testing.assert_allclose(a.pose.position, b.pose.position)
        np.testing.assert_allclose(a.pose.orientation_xyzw, b.pose.orientation_xyzw)
    np.testing.assert_allclose(back.joint_state.positions, obs.joint_state.positions)
    assert back.joint_state.names == obs.joint_state.names
    assert back.gripper_open == obs.gripper_open
    assert [o.name for o in back.objects] == [o.name for o in obs.objects]
    assert back.objects[0].attached_to == obs.objects[0].attached_to
    assert back.objects[0].primitives[1].dimensions == pytest.approx(
        obs.objects[0].primitives[1].dimensions)


def test_keypose_round_trip():
    kp = sample_keypose(seed=5)
    back = conv.keypose_from_msg(conv.keypose_to_msg(kp))
    for a, b in zip(kp.poses, back.poses, strict=True):
        np.testing.assert_allclose(a.position, b.position)
        np.testing.assert_allclose(a.orientation_xyzw, b.orientation_xyzw)
    assert (back.gripper_open, back.ignore_collision, back.policy_name, back.step) == (
        kp.gripper_open, kp.ignore_collision, kp.policy_name, kp.step)


def test_trajectory_round_trip():
    names = all_joint_names()
    traj = JointTrajectoryData(names, np.array([0.0, 0.5, 1.25]),
                               np.random.default_rng(0).normal(size=(3, len(names))),
                               np.zeros((3, len(names))))
    back = conv.trajectory_from_msg(conv.trajectory_to_msg(traj, stamp=1.0))
    np.testing.assert_allclose(back.times, traj.times)
    np.testing.assert_allclose(back.positions, traj.positions)
    assert back.joint_names == names


def test_nan_and_zero_quaternion_keyposes_are_rejected():
    msg = conv.keypose_to_msg(sample_keypose(seed=1))
    msg.left_pose.position.x = float("nan")
    with pytest.raises(conv.MessageError, match="left_pose: position is not finite"):
        conv.keypose_from_msg(msg)
    msg = conv.keypose_to_msg(sample_keypose(seed=1))
    msg.right_pose.orientation.x = msg.right_pose.orientation.y = 0.0
    msg.right_pose.orientation.z = msg.right_pose.orientation.w = 0.0
    with pytest.raises(conv.MessageError, match="zero quaternion"):
        conv.keypose_from_msg(msg)


def test_bad_images_are_rejected_with_the_reason():
    msg = conv.observation_to_msg(sample_observation(seed=0, image_size=16))
    msg.cameras[1].depth.encoding = "16UC1"
    with pytest.raises(conv.MessageError, match=r"left_shoulder.*encoding"):
        conv.observation_from_msg(msg)
    msg = conv.observation_to_msg(sample_observation(seed=0, image_size=16))
    msg.cameras[0].rgb.data = bytes(10)
    with pytest.raises(conv.MessageError, match="data bytes"):
        conv.observation_from_msg(msg)
    msg = conv.observation_to_msg(sample_observation(seed=0, image_size=16))
    msg.cameras[2].info.height = 8
    with pytest.raises(conv.MessageError, match="camera_info is 8x16"):
        conv.observation_from_msg(msg)


def test_bad_trajectories_are_rejected_with_the_reason():
    names = all_joint_names()
    good = JointTrajectoryData(names, np.array([0.0, 1.0]), np.zeros((2, len(names))))
    msg = conv.trajectory_to_msg(good, 0.0)
    msg.points[1].positions = msg.points[1].positions[:-1]
    with pytest.raises(conv.MessageError, match="point 1 has 17 positions for 18 joints"):
        conv.trajectory_from_msg(msg)
    msg = conv.trajectory_to_msg(good, 0.0)
    msg.points[0].positions[3] = float("nan")
    with pytest.raises(conv.MessageError, match="NaN"):
        conv.trajectory_from_msg(msg)
    msg = conv.trajectory_to_msg(good, 0.0)
    msg.points[1].time_from_start = msg.points[0].time_from_start
    with pytest.raises(conv.MessageError, match="strictly increasing"):
        conv.trajectory_from_msg(msg)
