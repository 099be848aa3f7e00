"""The recorder as a real process, killed with SIGKILL: what it leaves is reindexed into a
bag rosbags reads, missing at most the last moments before the kill; a restarted recorder
reindexes a dead one's leftovers itself; and ``bi3d_evaluate --require-recorder`` exits
non-zero naming the episode recorded by nobody after the recorder died."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from trajectory_msgs.msg import JointTrajectory

from bi3d.codes import (
    EpisodeErrorCode,
    EpisodeState,
    PolicyErrorCode,
    PolicyState,
    RecorderEvent,
)
from bi3d.data.bags import BagWriter, bag_metadata, bi3d_typestore, read_bag
from bi3d.data.reindex import is_complete
from bi3d.samples import sample_keypose
from bi3d_msgs.msg import BimanualKeypose, EpisodeStatus, Observation, PolicyStatus
from bi3d_msgs.srv import ResetEpisode
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until
from bi3d_ros.tools import evaluate

# Older than this at the kill, a message must be in the bag: flush_period 0.5 s plus the
# flush timer's half period, plus slack for a loaded 2-core machine.
LOSS_BOUND = 1.5  # s
# Keyposes queue deeper than the recorder's depth-10 subscription: the publisher side
# must not be what loses them.
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                  reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Probe(Node):
    """Publishes episode statuses and keyposes; collects the recorder's reports."""

    def __init__(self, context: Context) -> None:
        super().__init__("crash_probe", namespace=topics.NAMESPACE, context=context)
        self.status = self.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                            qos.STATUS_RECORDER)
        self.keypose = self.create_publisher(BimanualKeypose, topics.KEYPOSE, DEEP)
        self.reports = []
        self.create_subscription(DiagnosticStatus, topics.RECORDER_STATUS,
                                 lambda m: self.reports.append(conv.recorder_report_from_msg(m)),
                                 qos.STATUS_RECORDER)

    def episode(self, episode_id: str, step: int, state: EpisodeState) -> None:
        self.status.publish(conv.episode_status_to_msg(
            episode_id, "lift_ball", 0, 1, step, 25, state, EpisodeErrorCode.NONE, "", 0.0))

    def send_keypose(self, episode_id: str, step: int) -> None:
        msg = conv.keypose_to_msg(sample_keypose(3, step))
        msg.episode_id = episode_id
        self.keypose.publish(msg)


@contextmanager
def spinning(*factories) -> Iterator[list[Node]]:
    """Nodes built by ``factories(context)``, spun in a thread on a private context."""
    context = Context()
    rclpy.init(context=context)
    nodes = [f(context) for f in factories]
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        yield nodes
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=5)


def kill9(node: NodeProcess) -> int:
    os.killpg(node.pid, signal.SIGKILL)
    return node.wait(timeout=15)


def test_kill_9_loses_at_most_the_last_moments_and_reindex_recovers_the_rest(tmp_path):
    bags = tmp_path / "bags"
    recorder = NodeProcess("recorder", ["-p", f"output_dir:={bags}", "-p", "flush_period:=0.5",
                                        "-p", "topics:=[episode_status, keypose]"],
                           tmp_path / "recorder.log")
    published: list[float] = []  # monotonic time of each keypose, by step
    try:
        wait_until(lambda: "recording 2 topics" in recorder.log(), 30, "the recorder to start")
        with spinning(Probe) as (probe,):
            wait_until(lambda: probe.keypose.get_subscription_count() > 0
                       and probe.status.get_subscription_count() > 0, 30, "the recorder")
            probe.episode("ep-crash", 0, EpisodeState.RUNNING)
            wait_until(lambda: any(r.event == RecorderEvent.STATUS_RECORDED
                                   for r in probe.reports), 30, "the recorder's report")
            for step in range(20):  # then 2 s without a message: only the timer flushes
                probe.send_keypose("ep-crash", step)
                published.append(time.monotonic())
                time.sleep(0.1)
            time.sleep(2.0)
            for step in range(20, 30):  # killed while these are still arriving
                probe.send_keypose("ep-crash", step)
                published.append(time.monotonic())
                time.sleep(0.05)
            killed_at = time.monotonic()
            assert kill9(recorder) == -signal.SIGKILL, recorder.log()
    finally:
        recorder.stop()

    bag = bags / "ep-crash"
    assert not (bag / "metadata.yaml").exists()  # what kill -9 leaves: no footer, no metadata
    with pytest.raises(Exception):  # noqa: B017 - rosbags' own error types vary
        Reader(bag).open()
    done = subprocess.run([sys.executable, "-m", "bi3d.data.reindex", str(bag)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "RECOVERED" in done.stdout
    assert is_complete(bag)
    steps = [m.message.step for m in read_bag(bag, ["/bi3d/keypose"])]
    assert steps == list(range(len(steps))), steps  # in order, no gaps: a prefix
    old = [s for s, t in enumerate(published) if killed_at - t >= LOSS_BOUND]
    assert len(old) >= 20 and set(old) <= set(steps), (old, steps)
    statuses = [m.message.step for m in read_bag(bag, ["/bi3d/episode_status"])]
    assert statuses == [0]
    assert bag_metadata(bag)["episode_id"] == "ep-crash"  # the custom data survived too


def test_a_restarted_recorder_reindexes_the_leftovers_in_its_output_directory(tmp_path):
    bags = tmp_path / "bags"
    live = tmp_path / "live"  # a writer that never closes stands in for a dead recorder
    writer = BagWriter(live, {"episode_id": "ep-old"}, flush_period=0.0)
    store, name = bi3d_typestore(), "bi3d_msgs/msg/BimanualKeypose"
    for step in range(5):
        # Re-serialised with rosbags: rclpy's CDR has uninitialised padding.
        cdr = serialize_message(conv.keypose_to_msg(sample_keypose(3, step)))
        writer.write_raw("/bi3d/keypose", name, step,
                         store.serialize_cdr(store.deserialize_cdr(cdr, name), name))
    bags.mkdir()
    shutil.copytree(live, bags / "ep-old")
    writer.close()
    with spinning(Probe) as (probe,):
        recorder = NodeProcess("recorder", ["-p", f"output_dir:={bags}",
                                            "-p", "topics:=[episode_status]"],
                               tmp_path / "recorder.log")
        try:
            wait_until(lambda: "recording 1 topics" in recorder.log(), 60,
                       "the recorder to start")
            wait_until(lambda: any(r.event == RecorderEvent.BAG_RECOVERED
                                   for r in probe.reports), 30, "its BAG_RECOVERED report")
        finally:
            assert recorder.stop() == 0, recorder.log()
    assert "leftover bag" in recorder.log() and "RECOVERED 5 messages" in recorder.log()
    assert is_complete(bags / "ep-old")
    assert [m.message.step for m in read_bag(bags / "ep-old")] == list(range(5))


class FakeStack:
    """sim_bridge, policy and planner stand-ins: the wiring the evaluator waits for, and
    a sim whose every episode ends in SUCCESS at step 1. ``before_episode`` runs in the
    reset handler before the episode's statuses go out."""

    def __init__(self, context: Context) -> None:
        self.sim = Node("sim_bridge", namespace=topics.NAMESPACE, context=context)
        self.policy = Node("policy", namespace=topics.NAMESPACE, context=context)
        self.planner = Node("planner", namespace=topics.NAMESPACE, context=context)
        self.status = self.sim.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                                qos.STATUS_RECORDER)
        self.sim.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY,
                                     lambda m: None, qos.COMMAND)
        self.sim.create_service(ResetEpisode, topics.RESET_EPISODE, self._reset)
        self.policy.create_subscription(Observation, topics.OBSERVATION, lambda m: None,
                                        qos.OBSERVATION)
        ready = self.policy.create_publisher(PolicyStatus, topics.POLICY_STATUS, qos.STATUS)
        ready.publish(conv.policy_status_to_msg(PolicyState.READY, PolicyErrorCode.NONE,
                                                "", 0.0, "fake"))
        self._ready = ready
        for topic, profile in ((topics.KEYPOSE, qos.COMMAND),
                               (topics.OBSERVATION, qos.OBSERVATION)):
            self.planner.create_subscription(
                BimanualKeypose if topic == topics.KEYPOSE else Observation, topic,
                lambda m: None, profile)
        self.before_episode: dict[int, Callable[[], object]] = {}
        self.episode_ids: list[str] = []

    def nodes(self) -> list[Node]:
        return [self.sim, self.policy, self.planner]

    def _reset(self, request, response):
        n = len(self.episode_ids)
        if n in self.before_episode:
            self.before_episode[n]()
        episode_id = f"fake-{n}"
        self.episode_ids.append(episode_id)
        for step, state in ((0, EpisodeState.RUNNING), (1, EpisodeState.SUCCESS)):
            self.status.publish(conv.episode_status_to_msg(
                episode_id, request.task, request.variation, request.seed, step, 25, state,
                EpisodeErrorCode.NONE, "", 0.0))
        response.success, response.episode_id = True, episode_id
        return response


def test_evaluate_require_recorder_fails_naming_the_episodes_not_recorded(tmp_path, capsys):
    recorder = NodeProcess("recorder", ["-p", f"output_dir:={tmp_path / 'bags'}"],
                           tmp_path / "recorder.log")
    context = Context()
    rclpy.init(context=context)
    stack = FakeStack(context)
    executor = SingleThreadedExecutor(context=context)
    for node in stack.nodes():
        executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    # The recorder dies between the second and the third episode; nobody restarts it.
    stack.before_episode[2] = lambda: kill9(recorder)
    try:
        wait_until(lambda: "recording" in recorder.log(), 30, "the recorder to start")
        code = evaluate.main(["--tasks", "lift_ball", "--episodes", "3", "--timeout", "60",
                              "--out", str(tmp_path / "eval"), "--require-recorder"])
    finally:
        executor.shutdown()
        for node in stack.nodes():
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=5)
        recorder.stop()
    err = capsys.readouterr().err
    assert stack.episode_ids == ["fake-0", "fake-1", "fake-2"], recorder.log()
    assert code == evaluate.EXIT_NOT_RECORDED, err
    assert "1 of 3 episodes were not recorded" in err
    assert "(episode fake-2): NOT_RECORDED" in err
    assert "fake-0" not in err and "fake-1" not in err
    assert (tmp_path / "eval" / "results.md").is_file()  # the report is written all the same
