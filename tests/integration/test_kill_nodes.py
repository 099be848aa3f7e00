"""``kill -9`` of each node of the stack mid-episode (bi3d.eval.liveness), with every node a
real process and ``bi3d_evaluate`` one too: the episode ends with the status code naming
the killed node (POLICY_LOST, PLANNER_LOST, RECORDER_LOST from the sim bridge;
SIM_BRIDGE_LOST from the planner, in the dead sim's place), never with the step timeout;
the evaluator stops and exits EXIT_PEER_LOST naming the node; the episode's bag reads
(after ``bi3d_bag_reindex`` when the recorder was the one killed).

The bound on detection is in the statuses, not the clock: the sim bridge's step timeout is
STEP_TIMEOUT s, so an episode ended with the peer's code was ended before it.

Faster, without a policy (not slow): a stand-in peer node that exits ends the sim bridge's
or the planner's episode the same way; a sim bridge whose peers never came still ends an
unanswered episode at its step timeout (a peer never seen is not lost)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message

from bi3d.codes import EpisodeErrorCode, EpisodeState, RecorderEvent
from bi3d.data import decode
from bi3d.data.bags import bag_metadata, read_bag
from bi3d.data.reindex import is_complete
from bi3d_msgs.msg import EpisodeStatus, Observation
from bi3d_msgs.srv import ResetEpisode
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until
from bi3d_ros.tools.evaluate import EXIT_PEER_LOST

from .probe import TopicProbe
from .stack import TASK, Stack

# Far above a healthy step (inference + planning + execution, < 10 s loaded) and above
# detection (lease 3 s + check 0.5 s + grace 0.5 s): an episode that ends with a *_LOST
# code was ended by the liveness check, not by this timeout.
STEP_TIMEOUT = 60.0
# The hold-still policy runs several steps a second: no step limit may end the episode
# before the kill.
STEP_LIMIT = 1000
# How long the episode runs, once the recorder reported writing the status of step 2,
# before the kill: longer than what a killed recorder may lose (flush_period 0.5 s + its
# timer's 0.25 s, see test_recorder_crash.LOSS_BOUND), so the bag holds the first step.
RECORDED = 1.5  # s
EXPECTED = {
    "policy": EpisodeErrorCode.POLICY_LOST,
    "planner": EpisodeErrorCode.PLANNER_LOST,
    "sim_bridge": EpisodeErrorCode.SIM_BRIDGE_LOST,
    "recorder": EpisodeErrorCode.RECORDER_LOST,
}


def _recorded_step(probe: TopicProbe) -> int:
    """The latest step whose episode_status the recorder reported writing (-1: none)."""
    reports = [conv.recorder_report_from_msg(m) for m in probe.messages(topics.RECORDER_STATUS)]
    return max((r.step for r in reports
                if r is not None and r.event == RecorderEvent.STATUS_RECORDED), default=-1)


@pytest.fixture(scope="module")
def checkpoint(hold_still_checkpoint):
    return hold_still_checkpoint


# Four node processes, a trained policy, an evaluator process: ~15-30 s per kill.
@pytest.mark.slow
@pytest.mark.parametrize("victim", list(EXPECTED))
def test_kill_9_mid_episode_ends_it_naming_the_node(tmp_path, checkpoint, victim):
    code = EXPECTED[victim]
    # The sim bridge needs the recorder too here (it does not by default), so a dead
    # recorder also ends the episode on episode_status, not only in the evaluator.
    stack = Stack(tmp_path, checkpoint, step_limit=STEP_LIMIT, step_timeout=STEP_TIMEOUT,
                  sim_args=("-p", "recorder_node:=recorder"), client=False)
    probe = TopicProbe("kill_watcher")
    probe.subscribe(Observation, topics.OBSERVATION, qos.OBSERVATION)
    probe.subscribe(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS_RECORDER)
    probe.subscribe(DiagnosticStatus, topics.RECORDER_STATUS, qos.STATUS_RECORDER)
    out = tmp_path / "eval"
    evaluator = subprocess.Popen(
        [sys.executable, "-m", "bi3d_ros.tools.evaluate", "--tasks", TASK, "--episodes", "2",
         "--timeout", "300", "--out", str(out), "--require-recorder"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = stack.nodes[victim]
    try:
        # The recorder wrote the status of step 2: keypose 0 and 1 were published, planned
        # and executed, and the recorder is not behind (a loaded machine can hold it back
        # for seconds). RECORDED s later (the episode runs on), kill the victim, hard,
        # wherever the step is then: in the policy, the planner or the sim.
        wait_until(lambda: _recorded_step(probe) >= 2 or evaluator.poll() is not None, 180,
                   "the recorder writing step 2")
        time.sleep(RECORDED)
        assert evaluator.poll() is None, evaluator.communicate()
        observed = probe.messages(topics.OBSERVATION)
        episode_id, killed_at = observed[-1].episode_id, max(o.step for o in observed)
        os.killpg(node.pid, signal.SIGKILL)
        assert node.wait(10) == -signal.SIGKILL
        stdout, stderr = evaluator.communicate(timeout=180)
        (tmp_path / "evaluate.log").write_text(stdout + stderr)  # for a person, after
    finally:
        if evaluator.poll() is None:
            evaluator.kill()
            evaluator.communicate()
        probe.close()
        codes = stack.stop()

    # The episode's end, on episode_status: the peer's code, naming the node.
    ended = [s for s in probe.messages(topics.EPISODE_STATUS)
             if s.episode_id == episode_id and s.state == EpisodeStatus.STATE_ERROR]
    assert ended, (stderr, stack.logs())
    final = ended[0]
    assert final.error_code == code, (final, stack.logs())
    assert f"/bi3d/{victim}" in final.error_msg, final.error_msg
    assert killed_at <= final.step < STEP_LIMIT
    assert all(s.error_code != EpisodeErrorCode.STEP_TIMEOUT
               for s in probe.messages(topics.EPISODE_STATUS))

    # The evaluator: exit status, what it says, and the report of the one episode it ran.
    assert evaluator.returncode == EXIT_PEER_LOST, (stdout, stderr)
    assert f"error: the {victim} node left the ROS graph" in stderr, stderr
    assert "stopped after 1 of 2 episodes" in stderr
    report = json.loads((out / "results.json").read_text())
    assert report["summary"]["tasks"][TASK]["failure_counts"] == {f"sim:{code.name}": 1}
    if victim == "recorder":  # --require-recorder: its last statuses went unrecorded
        assert "were not recorded whole" in stderr

    assert codes[victim] == -signal.SIGKILL
    assert {n: c for n, c in codes.items() if n != victim} == {
        n: 0 for n in codes if n != victim}, stack.logs()

    # The episode's bag reads; a dead recorder's after bi3d_bag_reindex.
    bags = sorted(stack.bags.iterdir())
    assert [b.name for b in bags] == [episode_id], bags
    bag = bags[0]
    if victim == "recorder":
        assert not is_complete(bag)
        done = subprocess.run([sys.executable, "-m", "bi3d.data.reindex", str(bag)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0 and "RECOVERED" in done.stdout, done
    assert is_complete(bag)
    statuses = [deserialize_message(m.cdr, EpisodeStatus)
                for m in read_bag(bag, ["/bi3d/episode_status"])]
    observations = [decode.observation_from_msg(m.message)
                    for m in read_bag(bag, ["/bi3d/observation"])]
    keyposes = [decode.keypose_from_msg(m.message) for m in read_bag(bag, ["/bi3d/keypose"])]
    assert statuses[0].state == EpisodeState.RUNNING and statuses[0].step == 0
    assert observations and observations[0].step == 0
    assert keyposes and keyposes[0].step == 0  # published well before the kill
    if victim != "recorder":  # it recorded the end: the bag says how the episode ended
        assert (statuses[-1].state, statuses[-1].error_code) == (EpisodeStatus.STATE_ERROR,
                                                                 code)
        assert bag_metadata(bag)["state"] == "ERROR"
        assert observations[-1].step == final.step


def _ended(probe: TopicProbe, episode_id: str) -> list[EpisodeStatus]:
    return [s for s in probe.messages(topics.EPISODE_STATUS)
            if s.episode_id == episode_id and s.state == EpisodeStatus.STATE_ERROR]


@pytest.fixture
def sim_bridge(tmp_path):
    node = NodeProcess("sim_bridge", ["-p", "image_size:=64", "-p", "step_timeout:=3.0"],
                       tmp_path / "sim_bridge.log")
    probe = TopicProbe("liveness_probe")
    probe.subscribe(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS_RECORDER)
    yield node, probe
    probe.close()
    assert node.stop() == 0, node.log()


def test_a_peer_that_exits_mid_episode_ends_it_naming_the_node(sim_bridge):
    node, probe = sim_bridge
    policy = TopicProbe("policy")  # a stand-in: all the sim bridge watches is the name
    try:
        wait_until(lambda: "peer policy /bi3d/policy is in the ROS graph" in node.log(), 60,
                   "the sim bridge to see the policy node")
        reply = probe.call(ResetEpisode, topics.RESET_EPISODE,
                           ResetEpisode.Request(task=TASK, variation=0, seed=3))
        assert reply.success, reply.message
    finally:
        policy.close()  # exits: leaves the graph at once (no lease to wait for)
    wait_until(lambda: _ended(probe, reply.episode_id), 60, "the episode to end")
    final = _ended(probe, reply.episode_id)[0]
    assert final.error_code == EpisodeErrorCode.POLICY_LOST, final
    assert "the policy node /bi3d/policy left the ROS graph" in final.error_msg


def test_an_episode_whose_peers_never_came_still_ends_at_the_step_timeout(sim_bridge):
    node, probe = sim_bridge
    reply = probe.call(ResetEpisode, topics.RESET_EPISODE,
                       ResetEpisode.Request(task=TASK, variation=0, seed=3))
    assert reply.success, reply.message
    wait_until(lambda: _ended(probe, reply.episode_id), 60, "the step timeout")
    assert _ended(probe, reply.episode_id)[0].error_code == EpisodeErrorCode.STEP_TIMEOUT
    assert "is in the ROS graph" not in node.log()  # no peer seen: nothing was watched


def test_the_planner_ends_the_episode_of_a_sim_bridge_that_exits(tmp_path):
    planner = NodeProcess("planner", [], tmp_path / "planner.log")
    probe = TopicProbe("liveness_probe")
    probe.subscribe(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS_RECORDER)
    sim = TopicProbe("sim_bridge")  # a stand-in with an episode at step 3
    try:
        status = sim.publisher(EpisodeStatus, topics.EPISODE_STATUS, qos.STATUS)
        status.publish(conv.episode_status_to_msg(
            "ep-live", TASK, 1, 7, 3, 25, EpisodeState.RUNNING, EpisodeErrorCode.NONE,
            "running", 12.5))
        wait_until(lambda: "peer sim_bridge /bi3d/sim_bridge is in the ROS graph"
                   in planner.log(), 60, "the planner to see the sim bridge")
        sim.wait_for_subscribers(topics.EPISODE_STATUS, timeout=60)  # it has the status
        sim.close()
        wait_until(lambda: _ended(probe, "ep-live"), 60, "the planner to end the episode")
    finally:
        sim.close()
        probe.close()
        code = planner.stop()
    final = _ended(probe, "ep-live")[0]
    assert final.error_code == EpisodeErrorCode.SIM_BRIDGE_LOST, final
    assert "the sim_bridge node /bi3d/sim_bridge left the ROS graph" in final.error_msg
    # The sim's last status, ended: same episode, task, variation, seed, step, sim clock.
    assert (final.task, final.variation, final.seed, final.step, final.step_limit) == (
        TASK, 1, 7, 3, 25)
    assert final.header.stamp.sec == 12 and final.header.stamp.nanosec == 500_000_000
    assert len(_ended(probe, "ep-live")) == 1  # once
    assert code == 0, planner.log()
