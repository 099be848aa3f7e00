"""Failure codes end to end over DDS: the policy server's code for a checkpoint it cannot
load reaches the evaluator's EpisodeResult through the sim bridge's UPSTREAM_FAILURE, as the
policy stage's enum, not as text."""

from __future__ import annotations

import threading

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from bi3d.codes import EpisodeState, PolicyErrorCode, Stage
from bi3d_ros.evaluation import StackClient
from bi3d_ros.launch import NodeProcess

from .stack import IMAGE_SIZE, TASK


@pytest.fixture
def client():
    context = Context()
    rclpy.init(context=context)
    node = StackClient(context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_a_missing_checkpoint_ends_the_episode_with_the_policy_code(tmp_path, client):
    missing = tmp_path / "no_such_policy.pt"
    nodes = {
        "sim_bridge": NodeProcess("sim_bridge", [
            "-p", f"image_size:={IMAGE_SIZE}", "-p", "step_timeout:=60.0"],
            tmp_path / "sim_bridge.log"),
        "policy": NodeProcess("policy", ["-p", f"checkpoint:={missing}"], tmp_path / "policy.log"),
    }
    try:
        client.wait_for_reset(timeout=90)
        # The evaluator refuses to start on a policy in error, naming its code.
        with pytest.raises(RuntimeError, match="reports MISSING_CHECKPOINT"):
            client.wait_for_stack(timeout=90)
        result = client.run_episode(TASK, 0, 100_000, timeout=120)
    finally:
        codes = {name: node.stop() for name, node in nodes.items()}
    logs = "\n".join(f"--- {n}\n{p.log()[-2000:]}" for n, p in nodes.items())
    assert (result.state, result.steps, result.success) == (EpisodeState.ERROR, 0, False), logs
    assert result.failure is not None, logs
    assert result.failure.stage is Stage.POLICY, (result.failure, logs)
    assert result.failure.code is PolicyErrorCode.MISSING_CHECKPOINT
    assert str(missing) in result.failure.text
    assert codes == {"sim_bridge": 0, "policy": 0}, logs
