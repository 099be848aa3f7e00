"""sim_bridge_node at topic level: reset through the service, drive the episode with the
expert's joint motion as JointTrajectory messages over DDS, see episode_status report
success; bad trajectories and unknown tasks get error codes and change nothing."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory

from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d.sim.execution import demo_to_trajectory
from bi3d.types import CAMERA_NAMES
from bi3d_msgs.msg import EpisodeStatus, Observation
from bi3d_msgs.srv import ResetEpisode
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until

from .probe import TopicProbe

TASK, VARIATION, SEED = "lift_ball", 0, 3


def expert_trajectories(task: str, variation: int, seed: int):
    """The expert's dense joint motion, cut at its keyposes, as trajectories."""
    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=128)))
    try:
        demo = sim.expert_demo(task, variation, seed)
    finally:
        sim.close()
    assert demo.success, demo.error
    dt = demo.times[1] - demo.times[0]
    bounds = [0, *demo.keypose_frames]
    return [demo_to_trajectory(demo.joint_positions[a:b + 1], demo.gripper_open[a:b + 1], dt)
            for a, b in itertools.pairwise(bounds)]


@pytest.fixture
def bridge(tmp_path):
    node = NodeProcess("sim_bridge", ["-p", "image_size:=128"], tmp_path / "sim_bridge.log")
    probe = TopicProbe()
    probe.subscribe(Observation, topics.OBSERVATION, qos.OBSERVATION)
    probe.subscribe(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS)
    probe.subscribe(Image, topics.camera_topic("front", "rgb"), qos.SENSOR)
    yield probe
    probe.close()
    assert node.stop() == 0, node.log()


def _statuses(probe: TopicProbe) -> list[EpisodeStatus]:
    return probe.messages(topics.EPISODE_STATUS)


def test_expert_motion_over_dds_solves_the_episode(bridge):
    probe = bridge
    trajectories = expert_trajectories(TASK, VARIATION, SEED)

    bad = probe.call(ResetEpisode, topics.RESET_EPISODE,
                     ResetEpisode.Request(task="fly_to_moon", variation=0, seed=1))
    assert not bad.success and "lift_tray" in bad.message  # names the valid tasks
    bad = probe.call(ResetEpisode, topics.RESET_EPISODE,
                     ResetEpisode.Request(task=TASK, variation=999, seed=1))
    assert not bad.success and "variations" in bad.message

    reply = probe.call(ResetEpisode, topics.RESET_EPISODE,
                       ResetEpisode.Request(task=TASK, variation=VARIATION, seed=SEED))
    assert reply.success, reply.message
    assert reply.instruction
    obs = probe.wait_for_messages(topics.OBSERVATION, 1)[0]
    assert obs.episode_id == reply.episode_id and obs.step == 0
    assert [c.name for c in obs.cameras] == list(CAMERA_NAMES)
    assert all((c.rgb.height, c.depth.width) == (128, 128) for c in obs.cameras)
    probe.wait_for_messages(topics.camera_topic("front", "rgb"), 1)

    traj_pub = probe.publisher(JointTrajectory, topics.JOINT_TRAJECTORY, qos.COMMAND)
    probe.wait_for_subscribers(topics.JOINT_TRAJECTORY)
    # Bad trajectories are rejected with INVALID_TRAJECTORY and nothing moves.
    names = conv.trajectory_to_msg(trajectories[0], 0.0)
    names.joint_names[0] = "elbow_of_someone_else"
    nan = conv.trajectory_to_msg(trajectories[0], 0.0)
    nan.points[3].positions[2] = float("nan")
    short = conv.trajectory_to_msg(trajectories[0], 0.0)
    short.points[1].positions = short.points[1].positions[:5]
    beyond = conv.trajectory_to_msg(trajectories[0], 0.0)
    beyond.points[-1].positions[3] = 0.5  # panda_joint4 must stay <= 0
    for i, msg in enumerate((names, nan, short, beyond)):
        traj_pub.publish(msg)
        wait_until(lambda i=i: sum(s.error_code == EpisodeStatus.INVALID_TRAJECTORY
                                   for s in _statuses(probe)) == i + 1, 30,
                   f"rejection {i + 1}")
    rejected = [s for s in _statuses(probe) if s.error_code == EpisodeStatus.INVALID_TRAJECTORY]
    assert all(s.state == EpisodeStatus.STATE_RUNNING and s.step == 0 for s in rejected)
    assert "elbow_of_someone_else" in rejected[0].error_msg
    assert len(probe.messages(topics.OBSERVATION)) == 1

    for k, traj in enumerate(trajectories):
        traj_pub.publish(conv.trajectory_to_msg(traj, 0.0))
        if k < len(trajectories) - 1:
            probe.wait_for_messages(topics.OBSERVATION, k + 2, timeout=60)
    wait_until(lambda: _statuses(probe)[-1].state != EpisodeStatus.STATE_RUNNING, 60,
               "the episode to end")
    final = _statuses(probe)[-1]
    assert final.state == EpisodeStatus.STATE_SUCCESS, final
    assert final.success and final.step == len(trajectories)
    assert final.episode_id == reply.episode_id
    steps = [o.step for o in probe.messages(topics.OBSERVATION)]
    assert steps == list(range(len(trajectories)))
    assert np.isfinite(final.header.stamp.sec)
