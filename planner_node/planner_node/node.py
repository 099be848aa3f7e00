"""planner_node: BimanualKeypose in, one JointTrajectory for both arms and grippers out.

Glue only: the planning is ``bi3d.planning.BimanualPlanner``. Plans start from the latest
joint state; the collision world mirrors the scene objects of the latest Observation.
Every outcome is published on ``plan_status``; a failure never sends a trajectory.
"""

from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from bi3d import robot
from bi3d.planning import BimanualPlanner, PlannerConfig, PlanStatusCode
from bi3d.types import JointStateData, SceneObjectState
from bi3d_msgs.msg import BimanualKeypose, Observation, PlanStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.params import declare_float, declare_int
from bi3d_ros.runner import run_node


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
        )
        self._planner = BimanualPlanner(self._config)
        self.add_on_set_parameters_callback(self._on_parameters)

        self._joint_state: JointStateData | None = None
        self._latest_observation: tuple[str, int] | None = None  # (episode_id, step)
        self._pending: tuple[BimanualKeypose, float] | None = None  # keypose, arrival time
        self._objects: list[SceneObjectState] = []
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state, qos.SENSOR)
        self.create_subscription(Observation, topics.OBSERVATION, self._on_observation,
                                 qos.OBSERVATION)
        self.create_subscription(BimanualKeypose, topics.KEYPOSE, self._on_keypose, qos.COMMAND)
        self._trajectory_pub = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                     qos.COMMAND)
        self._status_pub = self.create_publisher(PlanStatus, topics.PLAN_STATUS, qos.STATUS)
        self.get_logger().info(f"planner ready: {self._config}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_parameters(self, params) -> SetParametersResult:
        """Rebuild the planner when a planning parameter changes (validated by PlannerConfig;
        ``seed`` is read-only, so the rebuilt planner keeps the process's OMPL seed)."""
        fields = self._config.to_dict()
        values = {p.name: p.value for p in params if p.name in fields}
        if not values:
            return SetParametersResult(successful=True)  # not a planning parameter
        try:
            config = PlannerConfig(**{**fields, **values})
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._planner.close()
        self._config, self._planner = config, BimanualPlanner(config)
        return SetParametersResult(successful=True)

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            self._joint_state = conv.joint_state_from_msg(msg)
        except conv.MessageError as err:
            self.get_logger().warning(f"ignoring joint state: {err}")

    def _on_observation(self, msg: Observation) -> None:
        self._latest_observation = (msg.episode_id, msg.step)
        try:
            self._objects = [conv.scene_object_from_msg(o) for o in msg.objects]
            # The observation's joints are at rest: the state the next plan must start from
            # (a best-effort joint_states sample may be from mid-motion or lost).
            self._joint_state = conv.joint_state_from_msg(msg.joint_state)
        except conv.MessageError as err:
            self.get_logger().warning(f"ignoring observation scene: {err}")
        pending, self._pending = self._pending, None
        if pending is not None:
            if (pending[0].episode_id, pending[0].step) == self._latest_observation:
                self._plan(*pending)
            else:
                self.get_logger().info(f"dropping keypose {pending[0].episode_id}/"
                                       f"{pending[0].step}: not for the latest observation")

    def _report(self, code: PlanStatusCode, text: str, episode_id: str, step: int,
                planning_time: float = 0.0, duration: float = 0.0) -> None:
        self._status_pub.publish(conv.plan_status_to_msg(
            code, text, episode_id, step, self._now(), planning_time, duration))
        if code != PlanStatusCode.NONE:
            self.get_logger().error(f"plan for {episode_id}/{step} failed ({code.name}): {text}")

    def _on_keypose(self, msg: BimanualKeypose) -> None:
        """Plan a keypose against the observation it answers: with observations coming in,
        one for another (episode, step) waits until its observation arrives (the topics
        race) and is dropped when a different one does (a late answer to an old step, or
        history replayed to a restarted planner). Without observations (joint states
        only) every keypose is planned."""
        received = self._now()
        latest = self._latest_observation
        if latest is not None and (msg.episode_id, msg.step) != latest:
            self._pending = (msg, received)
            return
        self._plan(msg, received)

    def _plan(self, msg: BimanualKeypose, received: float) -> None:
        started = time.perf_counter()
        try:
            keypose = conv.keypose_from_msg(msg)
        except conv.MessageError as err:
            self._report(PlanStatusCode.INVALID_INPUT, str(err), msg.episode_id, msg.step)
            return
        if self._joint_state is None:
            self._report(PlanStatusCode.NO_JOINT_STATE, "no joint state received yet",
                         msg.episode_id, msg.step)
            return
        try:
            arms = self._joint_state.position_of(robot.arm_joint_names())
            fingers = self._joint_state.position_of(robot.finger_joint_names())
        except KeyError as err:
            self._report(PlanStatusCode.NO_JOINT_STATE, str(err), msg.episode_id, msg.step)
            return
        result = self._planner.plan(arms, fingers, keypose, self._objects)
        elapsed = time.perf_counter() - started
        if result.status != PlanStatusCode.NONE:
            self._report(result.status, result.message, msg.episode_id, msg.step, elapsed)
            return
        # Stamped with the keypose's arrival: the sim refuses a trajectory stamped before
        # the observation it is waiting on (planned from an older state).
        self._trajectory_pub.publish(conv.trajectory_to_msg(result.trajectory, received))
        self._report(PlanStatusCode.NONE, "ok" + (" (direct)" if result.direct else ""),
                     msg.episode_id, msg.step, elapsed, result.duration)

    def close(self) -> None:
        self._planner.close()


def main() -> int:
    return run_node(PlannerNode)


if __name__ == "__main__":
    raise SystemExit(main())
