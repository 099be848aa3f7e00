"""MCAP bags with rosbags and no ROS: the bi3d typestore, a writer and a typed reader.

The typestore is ROS 2 Jazzy's standard message set plus the bi3d_msgs definitions shipped
with this package (``interfaces/``, the repository's ``msgs/``), so bags are read and written
without rclpy or an installed bi3d_msgs. rclpy's ``raw=True`` subscriptions hand over CDR
bytes identical to rosbags' serialisation, so a recorder writes them with ``write_raw``
without a deserialise/serialise cycle.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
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


# While a bag is written, its custom data also lives in this file beside the MCAP, so a
# bag whose writer died (no metadata.yaml) keeps its task, seed, episode id ... for
# ``bi3d_bag_reindex``. Removed once ``close()`` has written metadata.yaml.
UNFINISHED_CUSTOM_DATA = "custom_data.unfinished.yaml"


class BagWriter:
    """Writes serialised messages into one MCAP bag directory.

    Connections are added on first use of a topic. ``close()`` finalises the bag (MCAP
    summary + metadata.yaml); until then rosbags cannot read it, so callers close it in
    ``finally`` and on signals, and ``bi3d_bag_reindex`` (``bi3d.data.reindex``) completes
    a bag whose writer died (kill -9, OOM, power loss).

    Crash safety (``flush_period``): rosbags 0.11.9's MCAP writer keeps the current chunk
    in memory until it exceeds 1 MiB and has no option for a smaller chunk or a flush, so a
    killed recorder of small messages (statuses, keyposes) would lose everything since its
    start. With ``flush_period`` set, the writer closes its pending chunk, flushes and
    fsyncs the file once its oldest unwritten message is ``flush_period`` s old (checked on
    every write and by ``flush_if_due()``, which a recorder calls from a timer for idle
    topics). A closed chunk is a complete MCAP record with its message indexes, so
    everything up to the last flush can be recovered record by record. Why not our own
    MCAP writer: closing rosbags' chunk early gives the same file layout rosbags reads,
    at ~100 bytes of index per chunk, instead of a second writer to keep in step. This
    uses rosbags' ``McapWriter.close_chunk`` and ``bio``; the pinned version has them and
    ``__init__`` refuses a rosbags without them. ``flush_period=None`` (the default, for
    batch writers such as demo generation) keeps rosbags' 1 MiB chunks.

    The MCAP file is locked (``flock``) while open, so ``bi3d_bag_reindex`` never rewrites
    a bag that a live writer is still appending to; the kernel drops the lock when the
    writer's process dies, however it dies.
    """

    def __init__(self, path: Path | str, metadata: dict[str, str] | None = None,
                 flush_period: float | None = None, fsync: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """flush_period: at most this many seconds of messages wait in memory (None:
        rosbags' 1 MiB chunks). fsync: also push flushed data to the disk (power loss),
        not only to the kernel (process death). clock: monotonic seconds (tests pass
        their own)."""
        if flush_period is not None and flush_period < 0:
            raise ValueError(f"flush_period must be >= 0 or None, got {flush_period}")
        self.path = Path(path)
        self.typestore = bi3d_typestore()
        self.flush_period = flush_period
        self.fsync = fsync
        self._clock = clock
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._storage = self._writer.storage
        if flush_period is not None and not all(
                hasattr(self._storage, a) for a in ("close_chunk", "chunk", "bio")):
            self._writer.abort()
            raise RuntimeError("this rosbags' MCAP writer has no close_chunk/chunk/bio: "
                               "flushing needs rosbags==0.11.9 (requirements.txt)")
        self._lock_file()
        self._custom: dict[str, str] = {}
        for key, value in (metadata or {}).items():
            self._custom[key] = str(value)
            self._writer.set_custom_data(key, str(value))
        self._save_custom_data()
        self._connections: dict[str, Any] = {}
        self.message_count = 0
        self.flushes = 0
        self._unflushed_since: float | None = None  # clock() of the oldest unflushed write
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        return Path(self._storage.path)

    def _lock_file(self) -> None:
        # Without a lock (another storage, a file system without flock) reindexing a live
        # bag is the user's responsibility, as with rosbag2.
        with contextlib.suppress(AttributeError, OSError):
            fcntl.flock(self._storage.bio.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)

    def _save_custom_data(self) -> None:
        tmp = self.path / (UNFINISHED_CUSTOM_DATA + ".tmp")
        tmp.write_text(yaml.safe_dump(self._custom, sort_keys=True))
        os.replace(tmp, self.path / UNFINISHED_CUSTOM_DATA)

    def set_metadata(self, key: str, value: str) -> None:
        value = str(value)
        self._writer.set_custom_data(key, value)
        if self._custom.get(key) != value:
            self._custom[key] = value
            if not self._closed:
                self._save_custom_data()

    def write_raw(self, topic: str, type_name: str, timestamp_ns: int, cdr: bytes) -> None:
        """Append one CDR-serialised message of ``type_name`` (``pkg/msg/Name``)."""
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, type_name, typestore=self.typestore)
            self._connections[topic] = conn
        self._writer.write(conn, timestamp_ns, cdr)
        self.message_count += 1
        if self._unflushed_since is None:
            self._unflushed_since = self._clock()
        self.flush_if_due()

    def write(self, topic: str, type_name: str, timestamp_ns: int, message: Any) -> None:
        """Append a rosbags message object (serialised here)."""
        self.write_raw(topic, type_name, timestamp_ns,
                       self.typestore.serialize_cdr(message, type_name))

    def flush_if_due(self) -> bool:
        """Flush when the oldest unflushed message is ``flush_period`` s old; True if it did."""
        if (self.flush_period is None or self._closed or self._unflushed_since is None
                or self._clock() - self._unflushed_since < self.flush_period):
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Write the pending chunk (a complete MCAP chunk + message indexes) and push it
        to the kernel (and the disk with ``fsync``): what a crash after this keeps."""
        if self._closed:
            return
        storage = self._storage
        if storage.chunk.msgs:  # a chunk holding messages (schemas alone wait for theirs)
            storage.close_chunk()
        storage.bio.flush()
        if self.fsync:
            os.fsync(storage.bio.fileno())
        self._unflushed_since = None
        self.flushes += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.close()  # writes metadata.yaml (with the custom data) last
            (self.path / UNFINISHED_CUSTOM_DATA).unlink(missing_ok=True)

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


def find_task_bags(paths: Sequence[Path | str], tasks: Sequence[str]) -> list[Path]:
    """The bags of ``find_bags(paths)`` (in its order, each once) whose metadata names one
    of ``tasks``: a demo folder may hold more tasks than a run is about. Every task must
    have a bag; a run on fewer tasks than it names would average over other ones."""
    wanted = set(tasks)
    bags = list(dict.fromkeys(p.resolve() for p in find_bags(list(paths))))
    task_of = {bag: bag_metadata(bag).get("task", "(no task)") for bag in bags}
    missing = sorted(wanted - set(task_of.values()))
    if missing:
        counts = Counter(task_of.values())
        found = ", ".join(f"{task} x{n}" for task, n in sorted(counts.items()))
        raise FileNotFoundError(f"no bags of tasks {missing} in {[str(p) for p in paths]} "
                                f"(found: {found})")
    return [bag for bag in bags if task_of[bag] in wanted]
