"""The whole stack at topic level: one episode through sim bridge, policy server, planner
and recorder; the bag holds every topic and replays to the same messages; killing the
policy mid-episode ends the episode with an error status and a readable bag."""

from __future__ import annotations

import signal

import pytest
from rclpy.serialization import deserialize_message

from bi3d.codes import EpisodeErrorCode, EpisodeState, Stage
from bi3d.data.bags import bag_metadata, bag_topics, read_bag
from bi3d_msgs.msg import EpisodeStatus
from bi3d_ros.launch import NodeProcess, wait_until
from bi3d_ros.tools import replay

from .stack import TASK, Stack, train_hold_still_policy

STACK_TOPICS = {"/bi3d/observation", "/bi3d/keypose", "/bi3d/joint_trajectory",
                "/bi3d/joint_states", "/bi3d/episode_status", "/bi3d/policy_status",
                "/bi3d/plan_status", "/bi3d/cameras/front/rgb", "/bi3d/cameras/front/depth",
                "/bi3d/cameras/right_wrist/camera_info"}
# Reliable topics must replay byte for byte; sensor-data topics are best effort.
RELIABLE = ["/bi3d/observation", "/bi3d/keypose", "/bi3d/joint_trajectory"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return train_hold_still_policy(tmp_path_factory.mktemp("policy") / "hold.pt")


def test_one_episode_through_the_stack_is_recorded_and_replays(tmp_path, checkpoint):
    stack = Stack(tmp_path, checkpoint, step_limit=2)
    try:
        stack.client.wait_for_stack(timeout=90, require_recorder=True)
        result = stack.client.run_episode(TASK, 0, 100_000, timeout=300)
    finally:
        codes = stack.stop()
    assert result.state == EpisodeState.STEP_LIMIT, (result, stack.logs())
    assert result.steps == 2 and result.failure is None
    assert result.times.policy > 0 and result.times.plan > 0 and result.times.render > 0
    assert codes == {"policy": 0, "planner": 0, "sim_bridge": 0, "recorder": 0}, stack.logs()

    bags = sorted(stack.bags.iterdir())
    assert len(bags) == 1, bags
    bag = bags[0]
    recorded = bag_topics(bag)
    missing = STACK_TOPICS - set(recorded)
    assert not missing, f"no traffic recorded on {missing}"
    assert recorded["/bi3d/observation"][1] == 2 and recorded["/bi3d/keypose"][1] == 2
    assert recorded["/bi3d/joint_trajectory"][1] == 2
    meta = bag_metadata(bag)
    assert meta["task"] == TASK and meta["seed"] == "100000" and meta["state"] == "STEP_LIMIT"
    assert meta["checkpoint"] == str(checkpoint)
    statuses = [deserialize_message(m.cdr, EpisodeStatus)
                for m in read_bag(bag, ["/bi3d/episode_status"])]
    assert statuses[-1].state == EpisodeStatus.STATE_STEP_LIMIT

    # Replay the bag onto DDS and record it again: the same messages come back.
    again = tmp_path / "replayed"
    recorder = NodeProcess("recorder", ["-p", f"bag_path:={again}"], tmp_path / "rec2.log")
    try:
        wait_until(lambda: "recording" in recorder.log(), 30, "the second recorder")
        assert replay.main([str(bag), "--rate", "4", "--topics", *RELIABLE]) == 0
    finally:
        assert recorder.stop() == 0, recorder.log()
    for topic in RELIABLE:
        original = [m.cdr for m in read_bag(bag, [topic])]
        replayed = [m.cdr for m in read_bag(again, [topic])]
        assert replayed == original, topic


def test_killing_the_policy_mid_episode_ends_it_with_an_error(tmp_path, checkpoint):
    stack = Stack(tmp_path, checkpoint, step_limit=25, step_timeout=5.0)
    try:
        stack.client.wait_for_stack(timeout=90, require_recorder=True)
        # Kill the policy server as soon as the first plan has gone out.
        stack.nodes["policy"].process.send_signal(signal.SIGSTOP)
        stack.nodes["policy"].process.kill()
        result = stack.client.run_episode(TASK, 0, 100_001, timeout=120)
    finally:
        stack.stop()
    assert result.state == EpisodeState.ERROR, result
    assert (result.failure.stage, result.failure.code) == (Stage.SIM,
                                                           EpisodeErrorCode.STEP_TIMEOUT)
    assert "no valid trajectory" in result.error
    bags = sorted(stack.bags.iterdir())
    assert len(bags) == 1
    statuses = [deserialize_message(m.cdr, EpisodeStatus)
                for m in read_bag(bags[0], ["/bi3d/episode_status"])]
    final = statuses[-1]
    assert final.state == EpisodeStatus.STATE_ERROR
    assert final.error_code == EpisodeStatus.STEP_TIMEOUT
    assert bag_metadata(bags[0])["state"] == "ERROR"
