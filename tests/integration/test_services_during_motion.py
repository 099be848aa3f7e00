"""The sim bridge's services answer while a trajectory executes, with real node processes.

A two-minute (sim time) trajectory runs; meanwhile ``get_parameters`` and ``set_parameters``
answer and the motion goes on afterwards (joint_states keep coming, no next observation
yet); then ``reset_episode`` answers: the motion stops at its next frame, the old episode
ends EXECUTION_FAILED / ABORTED before the new one starts, its next observation never
comes, and the new episode runs a step. Stopping the node mid-motion ends it cleanly.
Only orderings are asserted, never durations: the waits are generous upper bounds.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from bi3d_msgs.msg import EpisodeStatus, Observation
from bi3d_msgs.srv import ResetEpisode
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until

from .probe import TopicProbe, answer
from .test_input_checks import _arms, _smooth, _trajectory

TIMEOUT = 120.0
LONG = 120.0  # s of sim time: the longest trajectory the sim accepts (MAX_DURATION)


class Bridge:
    """A sim bridge process, a probe on its topics, its reset and parameter clients."""

    def __init__(self, tmp_path: Path) -> None:
        self.node = NodeProcess("sim_bridge", ["-p", "image_size:=64", "-p", "cameras:=[front]",
                                               "-p", "step_limit:=100"],
                                tmp_path / "sim_bridge.log")
        self.probe = TopicProbe("services_during_motion")
        self.probe.subscribe(Observation, topics.OBSERVATION, qos.OBSERVATION)
        self.probe.subscribe(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS_RECORDER)
        self.probe.subscribe(JointState, topics.JOINT_STATES, qos.SENSOR)
        self.traj = self.probe.publisher(JointTrajectory, topics.JOINT_TRAJECTORY, qos.COMMAND)
        # Clients made and discovered up front, so a call mid-motion waits on the node only.
        self.params = self.probe.parameters("sim_bridge", timeout=TIMEOUT)
        self._reset = self.probe.node.create_client(ResetEpisode, topics.RESET_EPISODE)
        assert self._reset.wait_for_service(timeout_sec=TIMEOUT)
        self.probe.wait_for_subscribers(topics.JOINT_TRAJECTORY, timeout=TIMEOUT)

    def reset(self, seed: int) -> ResetEpisode.Response:
        request = ResetEpisode.Request(task="lift_ball", variation=0, seed=seed)
        return answer(self._reset.call_async(request), "reset_episode", TIMEOUT)

    def observations(self, episode: str, step: int) -> list[Observation]:
        return [o for o in self.probe.messages(topics.OBSERVATION)
                if (o.episode_id, o.step) == (episode, step)]

    def observation(self, episode: str, step: int) -> Observation:
        wait_until(lambda: bool(self.observations(episode, step)), TIMEOUT,
                   f"observation {episode}/{step}")
        return self.observations(episode, step)[0]

    def joint_states(self) -> int:
        return len(self.probe.messages(topics.JOINT_STATES))

    def wait_in_motion(self, since: int, what: str) -> None:
        """Until five more joint_states than ``since`` came: only motion publishes that many
        (one per 4 control frames; a step's end publishes one)."""
        wait_until(lambda: self.joint_states() >= since + 5, TIMEOUT, what)

    def statuses(self) -> list[EpisodeStatus]:
        return self.probe.messages(topics.EPISODE_STATUS)

    def close(self) -> int:
        self.probe.close()
        return self.node.stop()


@pytest.fixture
def bridge(tmp_path):
    b = Bridge(tmp_path)
    yield b
    assert b.close() == 0, b.node.log()


def _start_long_motion(bridge: Bridge, seed: int) -> tuple[str, int]:
    """Reset, then send a two-minute slow motion; returns the episode and the joint_states
    count once the motion is under way."""
    reply = bridge.reset(seed)
    assert reply.success, reply.message
    start = _arms(bridge.observation(reply.episode_id, 0))
    before = bridge.joint_states()
    bridge.traj.publish(_trajectory(*_smooth(start, 0, 0.05, LONG, points=121)))
    bridge.wait_in_motion(before, "joint_states of the long motion")
    return reply.episode_id, bridge.joint_states()


def test_reset_and_parameter_services_answer_while_a_trajectory_executes(bridge):
    episode, moving = _start_long_motion(bridge, seed=1)

    got = bridge.params.get("step_limit", "image_size")
    refused = bridge.params.set(step_limit=5)  # read-only: rclpy's refusal is the answer
    answered_at = bridge.joint_states()
    assert got == {"step_limit": 100, "image_size": 64}
    assert not refused.successful and "read-only" in refused.reason
    # Answered mid-motion: the motion went on after both answers, its step has not ended.
    bridge.wait_in_motion(answered_at, "joint_states after the parameter answers")
    assert not bridge.observations(episode, 1), "the long trajectory ended before the answers"
    assert answered_at >= moving

    second = bridge.reset(seed=2)
    assert second.success and second.episode_id != episode, second.message
    new_obs = bridge.observation(second.episode_id, 0)
    statuses = bridge.statuses()
    aborted = [i for i, s in enumerate(statuses)
               if s.episode_id == episode and s.state == EpisodeStatus.STATE_ERROR]
    assert aborted, [(s.episode_id, s.state, s.error_msg) for s in statuses]
    status = statuses[aborted[0]]
    assert status.error_code == EpisodeStatus.EXECUTION_FAILED
    assert status.error_msg.startswith("ABORTED: reset_episode started a new episode; the "
                                       "trajectory for step 0 stopped after ")
    assert f"of its {LONG:.2f} s" in status.error_msg
    first_of_new = next(i for i, s in enumerate(statuses) if s.episode_id == second.episode_id)
    assert aborted[0] < first_of_new  # the old episode ended before the new one began

    # The new episode runs a step; the old one's next observation never came (same
    # publisher, so it would have arrived before this one).
    bridge.traj.publish(_trajectory(*_smooth(_arms(new_obs), 0, 0.05, 0.5)))
    bridge.observation(second.episode_id, 1)
    assert not bridge.observations(episode, 1)


def test_stopping_the_node_mid_motion_ends_the_episode_and_exits_cleanly(tmp_path):
    bridge = Bridge(tmp_path)
    try:
        episode, _ = _start_long_motion(bridge, seed=3)
    finally:
        code = bridge.node.stop()  # SIGINT; killed after 15 s (code -9) if it hangs
        log = bridge.node.log()
        bridge.probe.close()
    assert code == 0, log
    assert "Traceback" not in log and "never retrieved" not in log, log
    assert not bridge.observations(episode, 1)
