"""bi3d_policy_node: Observation in, BimanualKeypose answering it out.

A lifecycle node: ``configure`` loads the checkpoint (any policy registered in
``bi3d.policy.loading``: Bi3D Diffuser Actor, PerAct², PerAct), ``activate`` starts answering
observations. With ``autostart`` (default) it configures and activates itself at start, as
a lifecycle manager would. A missing or bad checkpoint leaves it unconfigured with the
error on ``policy_status``; it keeps running.

``checkpoint`` and ``device`` can be changed while it runs (the rules are
``bi3d.policy.serving.PolicySlot``): a change is refused at once, with the reason, while an
inference runs or another load is under way, for a missing file or a device this process
cannot use; an accepted one is loaded in a worker thread while the old policy keeps
answering, and ``policy_status`` says what was loaded (and an unconfigured node with
``autostart`` configures and activates itself with it). If the load fails, the old policy
stays, the parameters are set back to it, and the status says why.

An observation of a task the checkpoint was not trained on (``bi3d.policy.serving.check_task``)
is answered with a warning status naming the tasks it knows, or with ``strict_tasks``
refused as BAD_OBSERVATION.

Stamps come from the node clock (sim time with ``use_sim_time``), never earlier than the
observation being answered: a node's sim clock is the latest /clock it received, which can
lag the observation that the sim published after it (the first tick of a run, mostly).

Threads: inference runs in a callback group of its own and the node spins a
MultiThreadedExecutor, so the parameter and lifecycle services (default group) answer while
an inference runs.
"""

from __future__ import annotations

import contextlib
import functools
import queue
import threading
import time

import torch
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from bi3d.codes import PolicyErrorCode, PolicyState, Rejection
from bi3d.policy.loading import load_policy, policy_inputs
from bi3d.policy.observation_check import read_observation
from bi3d.policy.serving import (
    LoadedPolicy,
    ParameterRefusal,
    PolicySlot,
    PolicySource,
    Reload,
    ReloadResult,
    check_task,
)
from bi3d.sim.config import DEPTH_FAR, DEPTH_NEAR
from bi3d.view.markers import keypose_markers
from bi3d_msgs.msg import BimanualKeypose, Observation, PolicyStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.params import declare_float, declare_int, declare_value
from bi3d_ros.runner import run_node

SOURCE_PARAMETERS = ("checkpoint", "device")
# Executor threads: one for inference, one for the default group (parameter and lifecycle
# services), one spare so a service never waits for a free thread.
EXECUTOR_THREADS = 3


class PolicyNode(LifecycleNode):
    def __init__(self) -> None:
        super().__init__("policy", namespace=topics.NAMESPACE)
        declare_value(self, "checkpoint", "",
                      "path of the policy checkpoint (.pt); a change loads it while the node "
                      "runs, or is refused with the reason")
        declare_value(self, "device", "cpu",
                      "torch device, e.g. cpu or cuda:0; a change reloads the checkpoint there")
        # One thread: with two on a loaded 2-core machine OpenMP spin-waits made a
        # denoising step ~90x slower (docs/results/policy.md).
        declare_int(self, "threads", 1, "torch CPU threads", 1, 64, read_only=True)
        torch.set_num_threads(self.get_parameter("threads").value)
        # The cameras' clip planes: depth outside them is refused (DEPTH_OUT_OF_RANGE).
        self._depth_range = (
            declare_float(self, "depth_near", DEPTH_NEAR, "cameras' near plane, m", 0.0, 100.0,
                          read_only=True),
            declare_float(self, "depth_far", DEPTH_FAR, "cameras' far plane, m", 0.0, 1000.0,
                          read_only=True))
        declare_value(self, "strict_tasks", False,
                      "refuse (BAD_OBSERVATION / UNTRAINED_TASK) an observation whose task the "
                      "checkpoint was not trained on; false: answer it with a warning status")
        self._autostart = declare_value(self, "autostart", True,
                                        "configure and activate at start", read_only=True)
        candidates = declare_int(
            self, "candidates", 0,
            "keypose pairs a diffusion policy draws per observation, answering their medoid "
            "(0: the checkpoint's own setting)", 0, 64, read_only=True)
        self._slot = PolicySlot(functools.partial(load_policy, candidates=candidates or None))
        # Why the last configure failed, repeated to every observation until fixed.
        self._load_error: tuple[PolicyErrorCode, str] = (
            PolicyErrorCode.MISSING_CHECKPOINT,
            "no policy loaded: set 'checkpoint' and configure the node")
        self._active = False
        self._answering_stamp = 0.0  # s: the stamp of the observation being answered
        self._warned_episode = ""  # the last episode whose untrained task was logged
        # Registered after the declarations: declaring runs these callbacks too.
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        # A finished load is handed back to the executor through this guard condition.
        self._loaded: queue.SimpleQueue[ReloadResult] = queue.SimpleQueue()
        self._loaded_gc = self.create_guard_condition(self._finish_loads)
        self._status_pub = self.create_publisher(PolicyStatus, topics.POLICY_STATUS, qos.STATUS)
        self._keypose_pub = self.create_publisher(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
        self._markers_pub = self.create_publisher(MarkerArray, topics.KEYPOSE_MARKERS,
                                                  qos.MARKERS)
        self.create_subscription(Observation, topics.OBSERVATION, self._on_observation,
                                 qos.OBSERVATION,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._report(PolicyState.UNCONFIGURED, PolicyErrorCode.NONE, "starting")
        if self._autostart:
            self._start()

    def _start(self) -> None:
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def _source(self) -> PolicySource:
        return PolicySource(self.get_parameter("checkpoint").value,
                            self.get_parameter("device").value)

    # --- lifecycle ----------------------------------------------------------------
    def _configure_failed(self, code: PolicyErrorCode, text: str,
                          path: str) -> TransitionCallbackReturn:
        self._load_error = (code, text)
        self._report(PolicyState.ERROR, code, text, checkpoint=path)
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        source = self._source()
        if not source.checkpoint:
            return self._configure_failed(
                PolicyErrorCode.MISSING_CHECKPOINT,
                "parameter 'checkpoint' is empty: give the path of a policy checkpoint",
                source.checkpoint)
        outcome = self._slot.load(source)
        if not isinstance(outcome, LoadedPolicy):
            return self._configure_failed(outcome.code, outcome.text, source.checkpoint)
        self.get_logger().info(f"loaded {outcome.describe()}")
        if outcome.tasks is None:
            self.get_logger().warning(
                f"{source.checkpoint} records no training tasks: untrained tasks cannot be "
                "told apart (strict_tasks refuses every observation)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        loaded = self._slot.current
        loaded.policy.reset()
        self._active = True
        self._report(PolicyState.READY, PolicyErrorCode.NONE, f"ready: {loaded.describe()}",
                     loaded=loaded)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._report(PolicyState.UNCONFIGURED, PolicyErrorCode.NONE, "deactivated")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._slot.clear()
        return TransitionCallbackReturn.SUCCESS

    # --- parameters ---------------------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Judge a change of checkpoint/device now (PolicySlot.request); loading waits for
        ``_after_set_parameters``, once rclpy has stored the new values."""
        values = {p.name: p.value for p in params if p.name in SOURCE_PARAMETERS}
        if not values:
            return SetParametersResult(successful=True)
        previous = self._source()
        requested = PolicySource(values.get("checkpoint", previous.checkpoint),
                                 values.get("device", previous.device))
        outcome = self._slot.request(previous, requested)
        if isinstance(outcome, ParameterRefusal):
            self.get_logger().warning(f"parameter change refused: {outcome.reason}")
            return SetParametersResult(successful=False, reason=outcome.reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        reload = self._slot.take_unstarted()
        if reload is not None:
            self.get_logger().info(f"loading {reload.requested} (parameter change)")
            threading.Thread(target=self._load, args=(reload,), name="policy-reload",
                             daemon=True).start()

    def _load(self, reload: Reload) -> None:
        """The loading thread: the slow part only. Its outcome is applied by ``_finish`` on
        the executor, in the default group, so parameters and the lifecycle state are only
        ever changed there, one callback at a time with their services."""
        self._loaded.put(self._slot.run(reload))
        with contextlib.suppress(Exception):  # the node is shutting down
            self._loaded_gc.trigger()

    def _finish_loads(self) -> None:
        while True:
            try:
                result = self._loaded.get_nowait()
            except queue.Empty:
                return
            self._finish(result)

    def _finish(self, result: ReloadResult) -> None:
        """Report what was loaded, or why not and put the parameters back to the policy that
        still serves."""
        if result.loaded is not None:
            self.get_logger().info(result.text)
            unconfigured = self._state_machine.current_state[1] == "unconfigured"
            if self._autostart and unconfigured:  # e.g. started with a bad checkpoint
                self._start()  # configure reuses the policy just loaded; activate reports
            elif self._active:
                self._report(PolicyState.READY, PolicyErrorCode.NONE, result.text,
                             loaded=result.loaded)
            else:
                self._report(PolicyState.UNCONFIGURED, PolicyErrorCode.NONE,
                             f"{result.text}; it serves once the node is activated",
                             loaded=result.loaded)
            return
        state = PolicyState.READY if self._active and result.serving else PolicyState.ERROR
        self._report(state, result.code, result.text, loaded=result.serving)
        previous = result.reload.previous
        try:
            put_back = self.set_parameters_atomically([
                Parameter("checkpoint", value=previous.checkpoint),
                Parameter("device", value=previous.device)])
            if not put_back.successful:
                self.get_logger().error(f"could not set the parameters back to {previous}: "
                                        f"{put_back.reason}")
        finally:
            self._slot.release(result.reload)

    # --- serving ------------------------------------------------------------------
    def _report(self, state: PolicyState, code: PolicyErrorCode, text: str,
                episode_id: str = "", step: int = 0, inference_time: float = 0.0,
                checkpoint: str | None = None, loaded: LoadedPolicy | None = None) -> None:
        """Publish a status. It names ``loaded`` (the policy that answered, or was loaded),
        else the one serving now; ``checkpoint`` overrides the path (a failed configure)."""
        if loaded is None:
            loaded = self._slot.current
        name = loaded.policy.name if loaded is not None else ""
        if checkpoint is None:
            checkpoint = loaded.source.checkpoint if loaded is not None else ""
        self._status_pub.publish(conv.policy_status_to_msg(
            state, code, text, self._stamp(), name,
            checkpoint, episode_id, step, inference_time))
        if code != PolicyErrorCode.NONE:
            self.get_logger().error(f"{code.name}: {text}")

    def _stamp(self) -> float:
        """Now on the node clock, not before the observation being answered."""
        return max(self.get_clock().now().nanoseconds * 1e-9, self._answering_stamp)

    def _on_observation(self, msg: Observation) -> None:
        episode, step = msg.episode_id, msg.step
        self._answering_stamp = conv.time_from_msg(msg.header.stamp)
        with self._slot.serving(episode, step) as loaded:
            if not self._active or loaded is None:
                code, text = self._load_error
                self._report(PolicyState.ERROR, code, text, episode, step)
                return
            self._answer(msg, loaded)

    def _answer(self, msg: Observation, loaded: LoadedPolicy) -> None:
        episode, step = msg.episode_id, msg.step
        cameras, size = policy_inputs(loaded.policy)
        obs = read_observation(msg, cameras, size, *self._depth_range)
        if isinstance(obs, Rejection):
            self._report(PolicyState.READY, obs.code, obs.message, episode, step, loaded=loaded)
            return
        verdict = check_task(obs.task, loaded.tasks, self.get_parameter("strict_tasks").value,
                             loaded.source.checkpoint)
        if verdict is not None and verdict.refused:
            self._report(PolicyState.READY, verdict.code, verdict.message, episode, step,
                         loaded=loaded)
            return
        if verdict is not None and episode != self._warned_episode:
            self._warned_episode = episode  # once per episode in the log; every status says it
            self.get_logger().warning(verdict.message)
        policy = loaded.policy
        if obs.step == 0:
            policy.reset()  # a new episode
        started = time.perf_counter()
        try:
            keypose = policy.predict(obs)
        except Exception as err:  # a model failure must not take the server down
            self._report(PolicyState.READY, PolicyErrorCode.INFERENCE_FAILED,
                         f"{type(err).__name__}: {err}", episode, step, loaded=loaded)
            return
        elapsed = time.perf_counter() - started
        keypose.stamp = self._stamp()
        self._keypose_pub.publish(conv.keypose_to_msg(keypose))
        # For viewers (and the bags): what it intends, drawn (bi3d.view.markers).
        self._markers_pub.publish(conv.markers_to_msg(keypose_markers(keypose), keypose.stamp))
        self._report(PolicyState.READY, PolicyErrorCode.NONE,
                     "ok" if verdict is None else verdict.message, episode, step, elapsed,
                     loaded=loaded)


def main() -> int:
    return run_node(PolicyNode, threads=EXECUTOR_THREADS)


if __name__ == "__main__":
    raise SystemExit(main())
