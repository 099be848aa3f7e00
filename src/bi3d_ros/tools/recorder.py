"""``bi3d_recorder``: records bi3d topics as raw CDR into an MCAP bag (rosbag2 format).

Subscribes with ``raw=True`` so messages go to the bag byte for byte. The bag is
finalised on Ctrl-C, SIGTERM and normal shutdown, so it stays readable whatever the other
nodes do.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.node import Node

from bi3d_ros import qos, topics
from bi3d_ros.bag import BagWriter
from bi3d_ros.params import declare_value
from bi3d_ros.runner import message_class, run_node


def parse_metadata(items: list[str]) -> dict[str, str]:
    """``["task=lift_tray", "seed=3"]`` -> dict; raises ValueError naming a malformed item."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"metadata item {item!r} must look like key=value")
        out[key] = value
    return out


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder", namespace=topics.NAMESPACE)
        default_path = f"bags/bi3d_{time.strftime('%Y%m%d_%H%M%S')}"
        bag_path = Path(declare_value(self, "bag_path", default_path,
                                      "bag directory to create (must not exist)", read_only=True))
        only = declare_value(self, "topics", [""],
                             "relative topic names to record; empty = every bi3d topic",
                             read_only=True)
        metadata = parse_metadata([m for m in declare_value(
            self, "metadata", [""], "key=value pairs stored in the bag's metadata",
            read_only=True) if m])
        bag_path.parent.mkdir(parents=True, exist_ok=True)
        self.bag = BagWriter(bag_path, metadata)
        wanted = {t for t in only if t}
        self._subs = []
        for spec in topics.all_topics():
            if wanted and spec.name not in wanted:
                continue
            profile = qos.STATUS_RECORDER if spec.qos == qos.STATUS else spec.qos
            topic = self.resolve_topic_name(spec.name)
            self._subs.append(self.create_subscription(
                message_class(spec.type_name), spec.name,
                self._writer_for(topic, spec.type_name), profile, raw=True))
        self.get_logger().info(f"recording {len(self._subs)} topics into {bag_path}")

    def _writer_for(self, topic: str, type_name: str):
        def write(cdr: bytes) -> None:
            self.bag.write_raw(topic, type_name, self.get_clock().now().nanoseconds, cdr)
        return write

    def close(self) -> None:
        self.bag.close()
        text = f"bag {self.bag.path} closed with {self.bag.message_count} messages"
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after Ctrl-C the context is gone and /rosout with it
            print(f"[recorder] {text}", file=sys.stderr)


def main() -> int:
    return run_node(Recorder)


if __name__ == "__main__":
    raise SystemExit(main())
