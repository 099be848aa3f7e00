"""bi3d_policy_node: Observation in, BimanualKeypose answering it out.

A lifecycle node: ``configure`` loads the checkpoint (any policy registered in
``bi3d.policy.loading``; today Bi3D Diffuser Actor), ``activate`` starts answering
observations. With ``autostart`` (default) it configures and activates itself at start, as
a lifecycle manager would. A missing or bad
checkpoint leaves it unconfigured with the error on ``policy_status``; it keeps running,
so fixing the ``checkpoint`` parameter and triggering configure again recovers it.
"""

from __future__ import annotations

import time

import torch
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from bi3d.codes import PolicyErrorCode, PolicyState, Rejection
from bi3d.policy.interface import CheckpointError, Policy
from bi3d.policy.loading import load_policy, policy_inputs
from bi3d.policy.observation_check import read_observation
from bi3d.sim.config import DEPTH_FAR, DEPTH_NEAR
from bi3d_msgs.msg import BimanualKeypose, Observation, PolicyStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.params import declare_float, declare_int, declare_value
from bi3d_ros.runner import run_node


class PolicyNode(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("policy", namespace=topics.NAMESPACE)
        declare_value(self, "checkpoint", "", "path of the policy checkpoint (.pt)")
        declare_value(self, "device", "cpu", "torch device, e.g. cpu or cuda:0")
        # One thread: with two on a loaded 2-core machine OpenMP spin-waits made a
        # denoising step ~90x slower (docs/results/policy.md).
        declare_int(self, "threads", 1, "torch CPU threads", 1, 64, read_only=True)
        # The cameras' clip planes: depth outside them is refused (DEPTH_OUT_OF_RANGE).
        self._depth_range = (
            declare_float(self, "depth_near", DEPTH_NEAR, "cameras' near plane, m", 0.0, 100.0,
                          read_only=True),
            declare_float(self, "depth_far", DEPTH_FAR, "cameras' far plane, m", 0.0, 1000.0,
                          read_only=True))
        autostart = declare_value(self, "autostart", True,
                                  "configure and activate at start", read_only=True)
        self._policy: Policy | None = None
        self._checkpoint = ""
        # Why the last configure failed, repeated to every observation until fixed.
        self._load_error: tuple[PolicyErrorCode, str] = (
            PolicyErrorCode.MISSING_CHECKPOINT,
            "no policy loaded: set 'checkpoint' and configure the node")
        self._active = False
        self._status_pub = self.create_publisher(PolicyStatus, topics.POLICY_STATUS, qos.STATUS)
        self._keypose_pub = self.create_publisher(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
        self.create_subscription(Observation, topics.OBSERVATION, self._on_observation,
                                 qos.OBSERVATION)
        self._report(PolicyState.UNCONFIGURED, PolicyErrorCode.NONE, "starting")
        if autostart and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # --- lifecycle ----------------------------------------------------------------
    def _configure_failed(self, code: PolicyErrorCode, text: str,
                          path: str) -> TransitionCallbackReturn:
        self._load_error = (code, text)
        self._report(PolicyState.ERROR, code, text, checkpoint=path)
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        path = self.get_parameter("checkpoint").value
        device = self.get_parameter("device").value
        torch.set_num_threads(self.get_parameter("threads").value)
        if not path:
            return self._configure_failed(
                PolicyErrorCode.MISSING_CHECKPOINT,
                "parameter 'checkpoint' is empty: give the path of a policy checkpoint", path)
        try:
            policy = load_policy(path, device)
        except CheckpointError as err:  # the loader knows missing from invalid: its code
            return self._configure_failed(err.code, str(err), path)
        except Exception as err:  # e.g. a bad device name; rclpy would swallow it silently
            return self._configure_failed(
                PolicyErrorCode.INVALID_CHECKPOINT,
                f"cannot load {path} on {device!r}: {type(err).__name__}: {err}", path)
        self._policy, self._checkpoint = policy, path
        self.get_logger().info(f"loaded {policy.name} from {path}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        self._policy.reset()
        self._report(PolicyState.READY, PolicyErrorCode.NONE, "ready")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._report(PolicyState.UNCONFIGURED, PolicyErrorCode.NONE, "deactivated")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._policy, self._checkpoint = None, ""
        return TransitionCallbackReturn.SUCCESS

    # --- serving ------------------------------------------------------------------
    def _report(self, state: PolicyState, code: PolicyErrorCode, text: str,
                episode_id: str = "", step: int = 0,
                inference_time: float = 0.0, checkpoint: str | None = None) -> None:
        name = self._policy.name if self._policy is not None else ""
        self._status_pub.publish(conv.policy_status_to_msg(
            state, code, text, self.get_clock().now().nanoseconds * 1e-9, name,
            self._checkpoint if checkpoint is None else checkpoint, episode_id, step,
            inference_time))
        if code != PolicyErrorCode.NONE:
            self.get_logger().error(f"{code.name}: {text}")

    def _on_observation(self, msg: Observation) -> None:
        episode, step = msg.episode_id, msg.step
        if not self._active or self._policy is None:
            code, text = self._load_error
            self._report(PolicyState.ERROR, code, text, episode, step)
            return
        cameras, size = policy_inputs(self._policy)
        obs = read_observation(msg, cameras, size, *self._depth_range)
        if isinstance(obs, Rejection):
            self._report(PolicyState.READY, obs.code, obs.message, episode, step)
            return
        if obs.step == 0:
            self._policy.reset()  # a new episode
        started = time.perf_counter()
        try:
            keypose = self._policy.predict(obs)
        except Exception as err:  # a model failure must not take the server down
            self._report(PolicyState.READY, PolicyErrorCode.INFERENCE_FAILED,
                         f"{type(err).__name__}: {err}", episode, step)
            return
        elapsed = time.perf_counter() - started
        keypose.stamp = self.get_clock().now().nanoseconds * 1e-9
        self._keypose_pub.publish(conv.keypose_to_msg(keypose))
        self._report(PolicyState.READY, PolicyErrorCode.NONE, "ok", episode, step, elapsed)


def main() -> int:
    return run_node(PolicyNode)


if __name__ == "__main__":
    raise SystemExit(main())
