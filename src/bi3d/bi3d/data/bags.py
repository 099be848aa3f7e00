"""MCAP bags with rosbags and no ROS: the bi3d typestore, a writer and a typed reader.

The typestore is ROS 2 Jazzy's standard message set plus the bi3d_msgs definitions shipped
with this package (``interfaces/``, the repository's ``msgs/``), so bags are read and written
without rclpy or an installed bi3d_msgs. rclpy's ``raw=True`` subscriptions hand over CDR
bytes identical to rosbags' serialisation, so a recorder writes them with ``write_raw``
without a deserialise/serialise cycle.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg
from rosbags.typesys.store import Typestore

BI3D_MSGS = "bi3d_msgs"


def interface_dir() -> Path:
    """The bi3d_msgs definitions this package ships: ``msg/*.msg`` and ``srv/*.srv``."""
    path = Path(str(resources.files("bi3d.data") / "interfaces"))
    if not (path / "msg").is_dir():
        raise FileNotFoundError(f"bi3d_msgs definitions missing from {path}: reinstall bi3d")
    return path


@cache
def bi3d_typestore() -> Typestore:
    """ROS 2 Jazzy typestore with every bi3d_msgs message and service registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    share = interface_dir()
    types: dict[str, Any] = {}
    for msg_file in sorted((share / "msg").glob("*.msg")):
        types.update(get_types_from_msg(msg_file.read_text(), f"{BI3D_MSGS}/msg/{msg_file.stem}"))
    for srv_file in sorted((share / "srv").glob("*.srv")):
        request, response = srv_file.read_text().split("\n---\n", 1)
        name = f"{BI3D_MSGS}/srv/{srv_file.stem}"
        types.update(get_types_from_msg(request, f"{name}_Request"))
        types.update(get_types_from_msg(response, f"{name}_Response"))
    store.register(types)
    return store


class BagWriter:
    """Writes serialised messages into one MCAP bag directory.

    Connections are added on first use of a topic. ``close()`` finalises the bag (MCAP
    summary + metadata.yaml); until then the bag is not readable, so callers close it
    in ``finally`` and on signals.
    """

    def __init__(self, path: Path | str, metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.typestore = bi3d_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        for key, value in (metadata or {}).items():
            self._writer.set_custom_data(key, str(value))
        self._connections: dict[str, Any] = {}
        self.message_count = 0
        self._closed = False

    def set_metadata(self, key: str, value: str) -> None:
        self._writer.set_custom_data(key, str(value))

    def write_raw(self, topic: str, type_name: str, timestamp_ns: int, cdr: bytes) -> None:
        """Append one CDR-serialised message of ``type_name`` (``pkg/msg/Name``)."""
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, type_name, typestore=self.typestore)
            self._connections[topic] = conn
        self._writer.write(conn, timestamp_ns, cdr)
        self.message_count += 1

    def write(self, topic: str, type_name: str, timestamp_ns: int, message: Any) -> None:
        """Append a rosbags message object (serialised here)."""
        self.write_raw(topic, type_name, timestamp_ns,
                       self.typestore.serialize_cdr(message, type_name))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class BagMessage:
    """One message read back: topic, type, receive time (ns), raw CDR and decoded object."""

    topic: str
    type_name: str
    timestamp_ns: int
    cdr: bytes
    message: Any


def read_bag(path: Path | str, topics: list[str] | None = None) -> Iterator[BagMessage]:
    """Yield the messages of a bag in time order, decoded with the bi3d typestore."""
    store = bi3d_typestore()
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, timestamp, raw in reader.messages(connections=conns):
            data = bytes(raw)
            yield BagMessage(conn.topic, conn.msgtype, timestamp, data,
                             store.deserialize_cdr(data, conn.msgtype))


def bag_topics(path: Path | str) -> dict[str, tuple[str, int]]:
    """``{topic: (type name, message count)}`` of a bag."""
    with Reader(Path(path)) as reader:
        return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}


def bag_metadata(path: Path | str) -> dict[str, str]:
    """The bag's custom metadata (task, variation, seed, checkpoint ...)."""
    info = yaml.safe_load((Path(path) / "metadata.yaml").read_text())
    return dict(info["rosbag2_bagfile_information"].get("custom_data") or {})


def find_bags(paths: list[Path | str]) -> list[Path]:
    """Bag directories in ``paths`` (each a bag, or a folder of bags), sorted."""
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / "metadata.yaml").is_file():
            out.append(p)
        elif p.is_dir():
            out.extend(sorted(d for d in p.iterdir() if (d / "metadata.yaml").is_file()))
        else:
            raise FileNotFoundError(f"{p} is neither a bag nor a folder of bags")
    if not out:
        raise FileNotFoundError(f"no bags found in {[str(p) for p in paths]}")
    return out
