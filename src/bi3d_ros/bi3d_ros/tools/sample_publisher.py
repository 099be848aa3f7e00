"""``bi3d_sample_publisher``: publishes deterministic synthetic Observations and keyposes.

A transport check in the spirit of demo_nodes_py's talker: every message can be rebuilt
from (seed, index) by ``bi3d.samples``, so a receiver can verify it field by field.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.node import Node

from bi3d.samples import sample_keypose, sample_observation
from bi3d_msgs.msg import BimanualKeypose, Observation
from bi3d_ros import qos, topics
from bi3d_ros.conversions import keypose_to_msg, observation_to_msg
from bi3d_ros.params import declare_float, declare_int
from bi3d_ros.runner import run_node


class SamplePublisher(Node):
    def __init__(self) -> None:
        super().__init__("sample_publisher", namespace=topics.NAMESPACE)
        self.seed = declare_int(self, "seed", 0, "seed of the synthetic samples", 0, 2**31 - 1)
        self.count = declare_int(self, "count", 3, "messages of each type; 0 = forever", 0, 10**6)
        self.image_size = declare_int(self, "image_size", 256, "camera image side, px", 8, 1024)
        rate = declare_float(self, "rate_hz", 2.0, "publish rate", 0.1, 100.0)
        self.wait_s = declare_float(self, "wait_for_subscriber_s", 30.0,
                                    "how long to wait for subscribers before giving up", 0.0, 600.0)
        self._obs_pub = self.create_publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
        self._kp_pub = self.create_publisher(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
        self._index = 0
        self._waited = 0.0
        self._period = 1.0 / rate
        self._timer = self.create_timer(self._period, self._tick)

    def _tick(self) -> None:
        publishers = (self._obs_pub, self._kp_pub)
        if any(p.get_subscription_count() == 0 for p in publishers):
            self._waited += self._period
            if self._waited > self.wait_s:
                self.get_logger().error("no subscriber appeared; stopping")
                raise SystemExit(1)
            return
        self._obs_pub.publish(observation_to_msg(
            sample_observation(self.seed, self._index, self.image_size)))
        self._kp_pub.publish(keypose_to_msg(sample_keypose(self.seed, self._index)))
        self.get_logger().info(f"published sample {self._index}")
        self._index += 1
        if self.count and self._index >= self.count:
            # Reliable delivery: make sure subscribers have every sample before exiting.
            self._obs_pub.wait_for_all_acked(Duration(seconds=10))
            self._kp_pub.wait_for_all_acked(Duration(seconds=10))
            raise SystemExit(0)


def main() -> int:
    try:
        return run_node(SamplePublisher)
    except SystemExit as done:
        return int(done.code or 0)


if __name__ == "__main__":
    raise SystemExit(main())
