"""The whole stack at topic level: one episode through sim bridge, policy server, planner
and recorder; the bag holds every topic and replays to the same messages. ``kill -9`` of
each node mid-episode: test_kill_nodes.py."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message

from bi3d.codes import EpisodeState
from bi3d.data.bags import bag_metadata, bag_topics, read_bag
from bi3d_msgs.msg import EpisodeStatus
from bi3d_ros.launch import NodeProcess, wait_until
from bi3d_ros.tools import replay

from .stack import TASK, Stack

STACK_TOPICS = {"/bi3d/observation", "/bi3d/keypose", "/bi3d/joint_trajectory",
                "/bi3d/joint_states", "/bi3d/episode_status", "/bi3d/policy_status",
                "/bi3d/plan_status", "/bi3d/cameras/front/rgb", "/bi3d/cameras/front/depth",
                "/bi3d/cameras/right_wrist/camera_info"}
# Four node processes, a trained policy and whole episodes: 10-30 s per test.
pytestmark = pytest.mark.slow

# Reliable topics must replay byte for byte; sensor-data topics are best effort.
RELIABLE = ["/bi3d/observation", "/bi3d/keypose", "/bi3d/joint_trajectory"]


@pytest.fixture(scope="module")
def checkpoint(hold_still_checkpoint):
    return hold_still_checkpoint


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
