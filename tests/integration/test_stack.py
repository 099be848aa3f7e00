"""The whole stack at topic level: one episode through sim bridge, policy server, planner
and recorder; the bag holds every topic and replays to the same messages; killing the
policy (SIGKILL) once the episode is under way ends it with the step timeout and leaves a
readable bag."""

from __future__ import annotations

import os
import signal
from concurrent.futures import ThreadPoolExecutor

import pytest
from rclpy.serialization import deserialize_message

from bi3d.codes import EpisodeErrorCode, EpisodeState, Stage
from bi3d.data import decode
from bi3d.data.bags import bag_metadata, bag_topics, read_bag
from bi3d_msgs.msg import EpisodeStatus, Observation
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until
from bi3d_ros.tools import replay

from .probe import TopicProbe
from .stack import TASK, Stack, train_hold_still_policy

STACK_TOPICS = {"/bi3d/observation", "/bi3d/keypose", "/bi3d/joint_trajectory",
                "/bi3d/joint_states", "/bi3d/episode_status", "/bi3d/policy_status",
                "/bi3d/plan_status", "/bi3d/cameras/front/rgb", "/bi3d/cameras/front/depth",
                "/bi3d/cameras/right_wrist/camera_info"}
# Four node processes, a trained policy and whole episodes: 10-30 s per test.
pytestmark = pytest.mark.slow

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
    # The step timeout must outlast a normal step (inference + planning + execution) on a
    # loaded 2-core machine, or the episode would time out before the kill.
    stack = Stack(tmp_path, checkpoint, step_limit=25, step_timeout=15.0)
    probe = TopicProbe("kill_watcher")
    probe.subscribe(Observation, topics.OBSERVATION, qos.OBSERVATION)
    policy = stack.nodes["policy"]
    try:
        stack.client.wait_for_stack(timeout=90, require_recorder=True)
        with ThreadPoolExecutor(1) as pool:
            episode = pool.submit(stack.client.run_episode, TASK, 0, 100_001, 90)
            # An observation at step >= 1 means keypose 0 was published, planned and
            # executed: the episode is under way. Kill the policy server there, hard.
            wait_until(lambda: any(o.step >= 1 for o in probe.messages(topics.OBSERVATION))
                       or episode.done(), 120, "the first executed keypose")
            assert not episode.done(), episode.result()
            os.killpg(policy.pid, signal.SIGKILL)
            killed_at = max(o.step for o in probe.messages(topics.OBSERVATION))
            assert policy.wait(10) == -signal.SIGKILL
            result = episode.result()
    finally:
        probe.close()
        codes = stack.stop()
    assert result.state == EpisodeState.ERROR, (result, stack.logs())
    assert (result.failure.stage, result.failure.code) == (Stage.SIM,
                                                           EpisodeErrorCode.STEP_TIMEOUT)
    assert "no valid trajectory" in result.error, result.error
    # It ended on a step after the first keypose was executed, at or after the kill's.
    assert 1 <= killed_at <= result.steps < 25, (killed_at, result)
    assert codes["policy"] == -signal.SIGKILL
    assert {n: c for n, c in codes.items() if n != "policy"} == {
        "planner": 0, "sim_bridge": 0, "recorder": 0}, stack.logs()

    # The bag is complete and readable: every message decodes, the episode's traffic up to
    # the kill is in it, and its last status is the step timeout at the step it ended on.
    bags = sorted(stack.bags.iterdir())
    assert len(bags) == 1, bags
    messages = list(read_bag(bags[0]))
    by_topic: dict[str, list] = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m.message)
    observations = [decode.observation_from_msg(m) for m in by_topic["/bi3d/observation"]]
    keyposes = [decode.keypose_from_msg(m) for m in by_topic["/bi3d/keypose"]]
    trajectories = [decode.trajectory_from_msg(m) for m in by_topic["/bi3d/joint_trajectory"]]
    assert keyposes and trajectories
    assert observations[-1].step == result.steps
    assert max(k.step for k in keyposes) <= result.steps
    statuses = [deserialize_message(m.cdr, EpisodeStatus)
                for m in read_bag(bags[0], ["/bi3d/episode_status"])]
    final = statuses[-1]
    assert final.state == EpisodeStatus.STATE_ERROR
    assert final.error_code == EpisodeStatus.STEP_TIMEOUT
    assert final.step == result.steps
    assert bag_metadata(bags[0])["state"] == "ERROR"
