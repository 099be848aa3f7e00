"""planner_node: BimanualKeypose in, one JointTrajectory for both arms and grippers out.

Glue only: the planning is ``bi3d.planning.BimanualPlanner`` and which keypose is planned
from which state is ``bi3d.planning.requests.PlanRequests``: a keypose is planned from the
joints and scene objects of the Observation it answers (episode_id, step), never from an
older one. Every input gets a status on ``plan_status`` (a refused observation, a stale,
duplicate, unframed or malformed keypose too; the check's name leads the text); a failure
never sends a trajectory. With ``require_observation`` false and no observation yet, it
plans from the latest ``joint_states`` sample (a planner without a sim bridge).

Threads: the topic callbacks and the expiry timer share one MutuallyExclusive group (one at
a time, as on a single-threaded executor); ``PlanRequests`` is also told of ended episodes
from the episode_status group, so its calls hold ``_requests_lock`` (never during a plan,
so a status that ends the episode mid-plan is taken at once and stops the trajectory the
plan would send: ``PlanRequests.ignored``); the parameter
services stay in the default group, on a MultiThreadedExecutor, so they answer while a plan
runs. A planning parameter changed mid-plan takes effect from the next plan: the planner is
rebuilt only while no plan holds it (``_planner_lock``).

When the sim bridge leaves the ROS graph mid-episode (``bi3d.eval.liveness``), the planner
ends the episode in its place: it publishes the sim's last RUNNING ``episode_status`` as
ERROR with SIM_BRIDGE_LOST, so the evaluator and the recorder (which closes the bag with
that ending) learn of it from the topic they follow.

Clocks: messages are stamped from the node clock (sim time with ``use_sim_time``); how long a
keypose has waited, and the timers (expiry, liveness), are steady time, which keeps going
while sim time stands still at rest. The liveness check and the episode_status
subscription have a callback group of their own, so a plan in progress does not delay it.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from bi3d.codes import ENDED_STATES, EpisodeErrorCode, EpisodeState, Rejection, name_of
from bi3d.eval.liveness import PLANNER_NEEDS
from bi3d.planning import BimanualPlanner, PlannerConfig, PlanStatusCode
from bi3d.planning.kinematics import tcp_paths
from bi3d.planning.requests import PENDING_TIMEOUT, Outcome, PlanJob, PlanRequests
from bi3d.view.markers import path_markers
from bi3d_msgs.msg import BimanualKeypose, EpisodeStatus, Observation, PlanStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.liveness import check_peers, declare_peer_watch
from bi3d_ros.params import declare_float, declare_int, declare_value
from bi3d_ros.runner import run_node

# Executor threads: the topic callbacks, the parameter services, one spare (the
# episode_status group: it must run while the topic group waits in _await_statuses).
EXECUTOR_THREADS = 3
# Keypose arrival stamps kept (one per step; a pending keypose waits for one observation).
ARRIVALS_KEPT = 64
# s the first plan waits for the latched episode_status of a running stack (a restarted
# planner): discovery of a known participant's endpoints takes milliseconds here.
STATUS_WAIT = 2.0


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner", namespace=topics.NAMESPACE)
        self._config = PlannerConfig(
            time_budget=declare_float(self, "time_budget", 2.0,
                                      "RRTConnect search time before NO_PATH, s", 0.01, 600.0),
            checking_resolution=declare_float(
                self, "checking_resolution", 0.04,
                "joint step between collision checks, rad", 0.001, 0.2),
            velocity_scaling=declare_float(self, "velocity_scaling", 0.5,
                                           "fraction of the Panda velocity limits", 0.01, 1.0),
            # Read-only: OMPL's RNG is process-wide and takes a seed only before its first
            # sample, so a new seed needs a new process (PlannerConfig.seed).
            seed=declare_int(self, "seed", 0,
                             "seed of OMPL (process-wide: set at start only), IK restarts "
                             "and shortcutting", 0, 2**31 - 1, read_only=True),
            goal_separation=declare_float(
                self, "goal_separation", PlannerConfig.goal_separation,
                "m the hands' targets may move apart when only the two arms collide at a "
                "keypose (0: plan every keypose as given)", 0.0, 0.1),
        )
        self._planner = BimanualPlanner(self._config)
        self._planner_config = self._config  # what self._planner was built with
        # Held while a plan uses the planner and while it is rebuilt; self._config (the
        # parameters' values) is swapped whole, so reading it needs no lock.
        self._planner_lock = threading.Lock()
        self.add_on_set_parameters_callback(self._on_parameters)
        # Held around every PlanRequests call (the topic group and the episode_status group
        # both use it), never while planning.
        self._requests_lock = threading.Lock()
        self._requests = PlanRequests(
            require_observation=declare_value(
                self, "require_observation", True,
                "plan a keypose only from the Observation it answers; false: plan from "
                "joint_states while no observation has come (no sim bridge)", read_only=True),
            pending_timeout=declare_float(
                self, "pending_timeout", PENDING_TIMEOUT,
                "s a keypose waits for the observation it answers before UNOBSERVED",
                0.1, 600.0, read_only=True))
        work = MutuallyExclusiveCallbackGroup()  # planning, and everything PlanRequests sees
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state, qos.SENSOR,
                                 callback_group=work)
        self.create_subscription(Observation, topics.OBSERVATION, self._on_observation,
                                 qos.OBSERVATION, callback_group=work)
        self.create_subscription(BimanualKeypose, topics.KEYPOSE, self._on_keypose, qos.COMMAND,
                                 callback_group=work)
        self._trajectory_pub = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                     qos.COMMAND)
        self._status_pub = self.create_publisher(PlanStatus, topics.PLAN_STATUS, qos.STATUS)
        self._markers_pub = self.create_publisher(MarkerArray, topics.PLAN_MARKERS, qos.MARKERS)
        # Node-clock stamps of the latest keyposes' arrivals, by (episode_id, step): the
        # stamp of the trajectory that answers one (PlanRequests keeps steady times).
        self._arrivals: OrderedDict[tuple[str, int], float] = OrderedDict()
        self.create_timer(0.5, lambda: self._handle(self._gate(self._requests.expire,
                                                               time.monotonic())),
                          callback_group=work, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._init_liveness()
        self.get_logger().info(f"planner ready: {self._config}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_parameters(self, params) -> SetParametersResult:
        """Rebuild the planner when a planning parameter changes (validated by PlannerConfig;
        ``seed`` is read-only, so the rebuilt planner keeps the process's OMPL seed): now if
        no plan runs, else before the next plan, so the answer never waits for a plan."""
        fields = self._config.to_dict()
        values = {p.name: p.value for p in params if p.name in fields}
        if not values:
            return SetParametersResult(successful=True)  # not a planning parameter
        try:
            config = PlannerConfig(**{**fields, **values})
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._config = config
        if self._planner_lock.acquire(blocking=False):
            try:
                self._sync_planner()
            finally:
                self._planner_lock.release()
        return SetParametersResult(successful=True)

    def _sync_planner(self) -> None:
        """Rebuild the planner if the parameters changed since it was built (lock held)."""
        config = self._config
        if config != self._planner_config:
            self._planner.close()
            self._planner, self._planner_config = BimanualPlanner(config), config

    def _gate(self, method, *args) -> list[Outcome]:
        """``self._requests.method(*args)`` under ``_requests_lock``."""
        with self._requests_lock:
            return method(*args)

    def _on_joint_state(self, msg: JointState) -> None:
        refused = self._gate(self._requests.joint_state, lambda: conv.joint_state_from_msg(msg))
        if refused:  # no episode to report it against: the next keypose's status says it
            self.get_logger().warning(f"joint state refused: {refused}",
                                      throttle_duration_sec=5.0)

    def _on_observation(self, msg: Observation) -> None:
        def decode():
            return conv.planner_inputs_from_msg(msg)
        self._handle(self._gate(self._requests.observation, msg.episode_id, msg.step,
                                msg.header.frame_id, decode, time.monotonic()))

    def _on_keypose(self, msg: BimanualKeypose) -> None:
        # Not before the keypose's own stamp: with sim time this node's clock (the latest
        # /clock it received) can lag the policy's; a stale keypose keeps its old stamp.
        self._arrivals[(msg.episode_id, msg.step)] = max(
            self._now(), conv.time_from_msg(msg.header.stamp))
        self._arrivals.move_to_end((msg.episode_id, msg.step))
        while len(self._arrivals) > ARRIVALS_KEPT:
            self._arrivals.popitem(last=False)
        self._handle(self._gate(self._requests.keypose, msg.episode_id, msg.step,
                                msg.header.frame_id, lambda: conv.keypose_from_msg(msg),
                                time.monotonic()))

    def _handle(self, outcomes: list[Outcome]) -> None:
        for outcome in outcomes:
            if isinstance(outcome, Rejection):
                self._report(outcome.code, outcome.message, outcome.episode_id, outcome.step)
            else:
                self._plan(outcome)

    def _report(self, code: PlanStatusCode, text: str, episode_id: str, step: int,
                planning_time: float = 0.0, duration: float = 0.0) -> None:
        self._status_pub.publish(conv.plan_status_to_msg(
            code, text, episode_id, step, self._now(), planning_time, duration))
        if code.is_failure:
            self.get_logger().error(f"plan for {episode_id}/{step} failed ({code.name}): {text}")
        elif code != PlanStatusCode.NONE:
            self.get_logger().info(f"keypose {episode_id}/{step} {code.name}: {text}")

    def _await_statuses(self) -> None:
        """Before the first plan of a planner started into a running stack (a restart):
        wait up to STATUS_WAIT s for the first episode_status of another node, so the
        latched statuses say which episodes ended before a latched keypose of one of them
        is planned. No one else publishing statuses (a planner driven alone): no wait."""
        if self._status_seen.is_set():
            return
        topic = self.resolve_topic_name(topics.EPISODE_STATUS)
        others = [i for i in self.get_publishers_info_by_topic(topic)
                  if (i.node_namespace, i.node_name) != (self.get_namespace(), self.get_name())]
        if others and not self._status_seen.wait(STATUS_WAIT):
            self.get_logger().warning(f"no episode_status within {STATUS_WAIT} s of the first "
                                      "keypose; planning it")
        self._status_seen.set()  # asked once

    def _skip(self, job: PlanJob, planned: bool, elapsed: float = 0.0) -> bool:
        """Report IGNORED and return True when ``job``'s episode has ended."""
        ignored = self._gate(self._requests.ignored, job, planned)
        if ignored is not None:
            self._report(ignored.code, ignored.message, ignored.episode_id, ignored.step, elapsed)
        return ignored is not None

    def _plan(self, job: PlanJob) -> None:
        kp = job.keypose
        self._await_statuses()
        if self._skip(job, planned=False):
            return
        with self._planner_lock:
            self._sync_planner()  # a change that came mid-plan
            started = time.perf_counter()
            result = self._planner.plan(job.arms, job.fingers, kp, job.objects)
            elapsed = time.perf_counter() - started
        if result.status != PlanStatusCode.NONE:
            self._report(result.status, result.message, kp.episode_id, kp.step, elapsed)
            return
        if self._skip(job, planned=True, elapsed=elapsed):  # the episode ended meanwhile
            return
        # Stamped with the keypose's arrival (node clock): the sim refuses a trajectory
        # stamped before the observation it is waiting on (planned from an older state).
        stamp = self._arrivals.get((kp.episode_id, kp.step), self._now())
        self._trajectory_pub.publish(conv.trajectory_to_msg(result.trajectory, stamp))
        # For viewers (and the bags): where the plan takes each hand.
        traj = result.trajectory
        self._markers_pub.publish(conv.markers_to_msg(
            path_markers(tcp_paths(list(traj.joint_names), traj.positions)), stamp))
        # result.message says how far the targets moved where they did (goal_separation).
        self._report(PlanStatusCode.NONE, result.message + (" (direct)" if result.direct else ""),
                     kp.episode_id, kp.step, elapsed, result.duration)

    # --- liveness (bi3d.eval.liveness) ---------------------------------------------
    def _init_liveness(self) -> None:
        """Watch the sim bridge; follow its episode_status to know the running episode."""
        self._peers, period = declare_peer_watch(
            self, {peer: peer.value for peer in PLANNER_NEEDS}, "planner")
        self._sim_status: EpisodeStatus | None = None  # the latest episode_status seen
        self._status_seen = threading.Event()  # any episode_status received (or waited for)
        self._ended_for: set[str] = set()  # episodes this planner ended (once each)
        # A group of their own: a plan in progress (the topic group) does not delay them,
        # and they touch nothing PlanRequests or the planner holds.
        group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(EpisodeStatus, topics.EPISODE_STATUS,
                                 self._on_episode_status, qos.STATUS, callback_group=group)
        self._episode_pub = self.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                                  qos.STATUS)
        self.create_timer(period, self._check_peers, callback_group=group,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_episode_status(self, msg: EpisodeStatus) -> None:
        self._sim_status = msg
        self._status_seen.set()
        if msg.state in ENDED_STATES:  # no keypose of it is planned from now on
            how = name_of(EpisodeState, msg.state)
            if msg.error_code != EpisodeErrorCode.NONE:
                how += f" {name_of(EpisodeErrorCode, msg.error_code)}"
            self._handle(self._gate(self._requests.episode_status, msg.episode_id, True, how))

    def _check_peers(self) -> None:
        lost = check_peers(self, self._peers, "planner")
        last = self._sim_status
        if (not lost or last is None or last.state != EpisodeState.RUNNING
                or last.episode_id in self._ended_for):
            return
        loss = lost[0]
        text = (f"{loss.describe('planner')}; episode {last.episode_id} ended at step "
                f"{last.step} (status published by the planner)")
        self._ended_for.add(last.episode_id)
        self._episode_pub.publish(conv.episode_status_to_msg(
            last.episode_id, last.task, last.variation, last.seed, last.step, last.step_limit,
            EpisodeState.ERROR, loss.episode_code, text,
            last.header.stamp.sec + last.header.stamp.nanosec * 1e-9,  # the sim's clock
            last.render_time, last.execute_time))
        self.get_logger().error(f"{loss.episode_code.name}: {text}")

    def close(self) -> None:
        with self._planner_lock:  # after the plan in progress, if any
            self._planner.close()


def main() -> int:
    return run_node(PlannerNode, threads=EXECUTOR_THREADS)


if __name__ == "__main__":
    raise SystemExit(main())
