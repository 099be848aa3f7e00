"""StackClient and a peer node leaving the ROS graph (bi3d.eval.liveness), in one process:
a stand-in sim bridge and client on one context, a stand-in policy on a context (DDS
participant) of its own that shuts down mid-episode. The episode ends with the sim's
POLICY_LOST when the sim says so, else with the evaluator's own code once PEER_STATUS_WAIT
has passed; a peer gone before an episode fails it without a reset."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from bi3d.codes import EpisodeErrorCode, EpisodeState, EvaluatorErrorCode, Stage
from bi3d.eval.liveness import Peer
from bi3d_msgs.msg import EpisodeStatus
from bi3d_msgs.srv import ResetEpisode
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.evaluation import StackClient
from bi3d_ros.launch import wait_until
from bi3d_ros.liveness import graph_nodes


class Spun:
    """Nodes on a private context, spun in a thread; ``close`` takes the participant (and
    so the nodes) out of the graph, as an exiting node process does."""

    def __init__(self, *factories: Callable[[Context], Node]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.nodes = [f(self.context) for f in factories]
        self.executor = SingleThreadedExecutor(context=self.context)
        for node in self.nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()
        self.closed = False

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5)


class FakeSim(Node):
    """Serves reset_episode: publishes RUNNING at step 0, then calls ``on_reset``."""

    def __init__(self, context: Context) -> None:
        super().__init__("sim_bridge", namespace=topics.NAMESPACE, context=context)
        self.status = self.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                            qos.STATUS_RECORDER)
        self.create_service(ResetEpisode, topics.RESET_EPISODE, self._on_reset)
        self.on_reset: Callable[[str], None] = lambda episode_id: None
        self.resets = 0

    def publish(self, episode_id: str, state: EpisodeState, code: EpisodeErrorCode,
                text: str) -> None:
        self.status.publish(conv.episode_status_to_msg(
            episode_id, "task", 0, 1, 0, 25, state, code, text, 0.0))

    def _on_reset(self, request, response):
        self.resets += 1
        episode_id = f"ep-{self.resets}"
        self.publish(episode_id, EpisodeState.RUNNING, EpisodeErrorCode.NONE, "running")
        self.on_reset(episode_id)
        response.success, response.episode_id = True, episode_id
        return response


@pytest.fixture
def stack() -> Iterator[tuple[FakeSim, StackClient, Spun]]:
    """(sim, client, policy): the client has seen the policy node, which is on its own
    participant."""
    main = Spun(FakeSim, lambda c: StackClient(context=c))
    policy = Spun(lambda c: Node("policy", namespace=topics.NAMESPACE, context=c))
    sim, client = main.nodes
    try:
        client.wait_for_reset(timeout=30)
        wait_until(lambda: "/bi3d/policy" in graph_nodes(client), 30, "the policy node")
        assert client.lost_peers() == []  # a sighting: from now on its departure counts
        yield sim, client, policy
    finally:
        policy.close()
        main.close()


def test_a_policy_gone_mid_episode_ends_it_with_the_sims_code_when_the_sim_says_so(stack):
    sim, client, policy = stack

    def on_reset(episode_id: str) -> None:
        def leave_then_report() -> None:
            policy.close()
            wait_until(lambda: "/bi3d/policy" not in graph_nodes(sim), 30, "it to leave")
            sim.publish(episode_id, EpisodeState.ERROR, EpisodeErrorCode.POLICY_LOST,
                        "the policy node /bi3d/policy left the ROS graph")
        threading.Thread(target=leave_then_report, daemon=True).start()

    sim.on_reset = on_reset
    result = client.run_episode("task", 0, 1, timeout=120)
    assert result.state == EpisodeState.ERROR
    assert (result.failure.stage, result.failure.code) == (Stage.SIM,
                                                           EpisodeErrorCode.POLICY_LOST)


def test_a_policy_gone_mid_episode_that_nobody_reports_ends_it_with_the_evaluators_code(
        stack):
    sim, client, policy = stack
    sim.on_reset = lambda episode_id: threading.Thread(target=policy.close, daemon=True).start()
    result = client.run_episode("task", 0, 1, timeout=120)  # the sim says nothing
    assert result.state == EpisodeState.ERROR
    assert (result.failure.stage, result.failure.code) == (Stage.EVALUATOR,
                                                           EvaluatorErrorCode.POLICY_LOST)
    assert "the policy node /bi3d/policy left the ROS graph" in result.failure.text
    assert "no episode_status ended episode ep-1" in result.failure.text


def test_a_peer_gone_before_an_episode_fails_it_without_a_reset(stack):
    sim, client, policy = stack
    policy.close()
    wait_until(lambda: client.lost_peers() != [], 30, "the client to see the policy gone")
    result = client.run_episode("task", 0, 1, timeout=120)
    assert (result.failure.stage, result.failure.code) == (Stage.EVALUATOR,
                                                           EvaluatorErrorCode.POLICY_LOST)
    assert "no episode started" in result.failure.text
    assert sim.resets == 0 and client.last_episode_id is None


def test_a_required_recorder_is_watched_and_one_not_required_is_not(stack):
    _, client, _ = stack
    recorder = Spun(lambda c: Node("recorder", namespace=topics.NAMESPACE, context=c))
    try:
        wait_until(lambda: "/bi3d/recorder" in graph_nodes(client), 30, "the recorder")
        client.lost_peers()
        recorder.close()
        wait_until(lambda: "/bi3d/recorder" not in graph_nodes(client), 30, "it to leave")
        assert client.lost_peers() == []  # not required: leaving is not a fault
        client.require_peer(Peer.RECORDER)
        recorder = Spun(lambda c: Node("recorder", namespace=topics.NAMESPACE, context=c))
        wait_until(lambda: "/bi3d/recorder" in graph_nodes(client), 30, "the recorder again")
        client.lost_peers()
        recorder.close()
        wait_until(lambda: client.lost_peers() != [], 30, "the client to see it gone")
        assert [x.peer for x in client.lost_peers()] == [Peer.RECORDER]
    finally:
        recorder.close()
