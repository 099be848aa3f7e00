"""Writing demo bags: one MCAP bag per expert episode, built from rclpy messages.

What a demo bag holds, and reading it back as training samples, is ``bi3d.data.demos``
(ROS-free). Writing goes through the rclpy conversions so a demo bag carries exactly the
messages a live stack would publish.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message

from bi3d.data.bags import BagWriter
from bi3d.data.demos import JOINT_STATES_TOPIC, KEYPOSE_TOPIC, OBSERVATION_TOPIC
from bi3d.types import BimanualKeyposeData, JointStateData, ObservationData
from bi3d_ros import conversions as conv


@dataclass
class DemoRecording:
    """What one demo bag holds, as numpy types."""

    task: str
    variation: int
    seed: int
    instruction: str
    episode_id: str
    success: bool
    observations: list[ObservationData] = field(default_factory=list)
    keyposes: list[BimanualKeyposeData] = field(default_factory=list)
    joint_states: list[tuple[float, JointStateData]] = field(default_factory=list)


def ros_type_name(message: Any) -> str:
    """``pkg/msg/Name`` of an rclpy message instance."""
    cls = type(message)
    package, kind = cls.__module__.split(".")[:2]
    return f"{package}/{kind}/{cls.__name__}"


def write_message(bag: BagWriter, topic: str, timestamp_ns: int, message: Any) -> None:
    """Append an rclpy message (for bags written without a ROS graph, e.g. demos).

    rclpy's serialisation leaves padding bytes uninitialised and may append trailing bytes,
    which rosbags readers reject (FIELD-NOTES), so the CDR is parsed from the front with the
    type's own decoder and serialised again through rosbags before writing.
    """
    type_name = ros_type_name(message)
    raw = serialize_message(message)
    store = bag.typestore
    msgdef = store.get_msgdef(type_name)
    decode = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    parsed, _ = decode(memoryview(raw)[4:], 0, msgdef.cls, store)
    bag.write_raw(topic, type_name, timestamp_ns, store.serialize_cdr(parsed, type_name))


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


def write_demo_bag(path: Path | str, demo: DemoRecording) -> Path:
    """Write ``demo`` as a bag directory at ``path`` (which must not exist)."""
    meta = {"task": demo.task, "variation": str(demo.variation), "seed": str(demo.seed),
            "instruction": demo.instruction, "episode_id": demo.episode_id,
            "success": str(demo.success).lower(), "source": "expert"}
    with BagWriter(path, meta) as bag:
        for stamp, state in demo.joint_states:
            write_message(bag, JOINT_STATES_TOPIC, _ns(stamp),
                          conv.joint_state_to_msg(state, stamp))
        for obs in demo.observations:
            write_message(bag, OBSERVATION_TOPIC, _ns(obs.stamp), conv.observation_to_msg(obs))
        for kp, obs in zip(demo.keyposes, demo.observations, strict=False):
            # Stamped just after the observation it answers, as a live policy would.
            write_message(bag, KEYPOSE_TOPIC, _ns(obs.stamp) + 1, conv.keypose_to_msg(kp))
    return Path(path)
