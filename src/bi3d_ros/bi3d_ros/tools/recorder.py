"""``bi3d_recorder``: records bi3d topics as raw CDR into MCAP bags (rosbag2 format).

By default one bag per episode in ``output_dir`` (split on ``episode_status``, with the
episode's task, variation, seed and result plus the ``metadata`` parameter in each bag's
metadata); with ``bag_path`` set, everything goes into that one bag. Subscriptions are
``raw=True``, so messages reach the bag byte for byte. Bags are finalised on Ctrl-C,
SIGTERM and normal shutdown, whatever the other nodes do.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.serialization import deserialize_message

from bi3d.codes import EpisodeState, name_of
from bi3d.data.bags import BagWriter
from bi3d_msgs.msg import EpisodeStatus
from bi3d_ros import qos, topics
from bi3d_ros.episode_bags import EpisodeBags
from bi3d_ros.params import declare_value
from bi3d_ros.runner import message_class, run_node

# Messages whose episode_id field decides their bag.
EPISODE_TAGGED = {"bi3d_msgs/msg/Observation", "bi3d_msgs/msg/BimanualKeypose",
                  "bi3d_msgs/msg/PlanStatus", "bi3d_msgs/msg/PolicyStatus",
                  "bi3d_msgs/msg/EpisodeStatus"}


def parse_metadata(items: list[str]) -> dict[str, str]:
    """``["task=lift_tray", "seed=3"]`` -> dict; raises ValueError naming a malformed item."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"metadata item {item!r} must look like key=value")
        out[key] = value
    return out


class _SingleBag:
    """Everything into one bag (``bag_path``)."""

    def __init__(self, path: Path, metadata: dict[str, str]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.bag = BagWriter(path, metadata)
        self.closed: list[Path] = []

    def on_episode(self, episode_id: str, info: dict[str, str]) -> None:
        pass

    def write(self, topic: str, type_name: str, timestamp_ns: int, cdr: bytes,
              episode_id: str | None = None) -> None:
        self.bag.write_raw(topic, type_name, timestamp_ns, cdr)

    def close(self) -> list[Path]:
        self.bag.close()
        return [self.bag.path]


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder", namespace=topics.NAMESPACE)
        default_dir = f"bags/{time.strftime('%Y%m%d_%H%M%S')}"
        output_dir = Path(declare_value(self, "output_dir", default_dir,
                                        "directory of the per-episode bags", read_only=True))
        bag_path = declare_value(self, "bag_path", "",
                                 "record into this one bag instead (must not exist)",
                                 read_only=True)
        only = declare_value(self, "topics", [""],
                             "relative topic names to record; empty = every bi3d topic",
                             read_only=True)
        metadata = parse_metadata([m for m in declare_value(
            self, "metadata", [""], "key=value pairs stored in every bag's metadata",
            read_only=True) if m])
        self.sink = (_SingleBag(Path(bag_path), metadata) if bag_path
                     else EpisodeBags(output_dir, metadata))
        wanted = {t for t in only if t}
        specs = [s for s in topics.all_topics() if not wanted or s.name in wanted]
        # Episode status first: when it and an observation are ready together, the
        # executor handles the status (and so opens the new bag) first.
        specs.sort(key=lambda s: s.name != topics.EPISODE_STATUS)
        self._subs = []
        for spec in specs:
            profile = qos.STATUS_RECORDER if spec.qos == qos.STATUS else spec.qos
            topic = self.resolve_topic_name(spec.name)
            self._subs.append(self.create_subscription(
                message_class(spec.type_name), spec.name,
                self._writer_for(topic, spec.type_name), profile, raw=True))
        where = bag_path or output_dir
        self.get_logger().info(f"recording {len(self._subs)} topics into {where}")

    def _writer_for(self, topic: str, type_name: str):
        cls = message_class(type_name)
        tagged = type_name in EPISODE_TAGGED

        def write(cdr: bytes) -> None:
            episode_id = None
            if tagged:
                msg = deserialize_message(cdr, cls)
                episode_id = msg.episode_id
                if isinstance(msg, EpisodeStatus):
                    self.sink.on_episode(msg.episode_id, {
                        "task": msg.task, "variation": str(msg.variation),
                        "seed": str(msg.seed), "state": name_of(EpisodeState, msg.state),
                        "steps": str(msg.step)})
            self.sink.write(topic, type_name, self.get_clock().now().nanoseconds, cdr,
                            episode_id)
        return write

    def close(self) -> None:
        paths = self.sink.close()
        text = f"closed {len(paths)} bag(s): {', '.join(str(p) for p in paths)}"
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after Ctrl-C the context is gone and /rosout with it
            print(f"[recorder] {text}", file=sys.stderr)


def main() -> int:
    return run_node(Recorder)


if __name__ == "__main__":
    raise SystemExit(main())
