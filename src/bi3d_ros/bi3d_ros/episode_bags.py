"""One MCAP bag per episode: routes recorded messages to the bag of their episode.

Messages that carry an ``episode_id`` (observations, keyposes, status messages) go to that
episode's bag; the rest (joint states, images, trajectories) go to the current episode's.
A bag opens when ``episode_status`` announces a new episode and is finalised when the
next one starts or the recorder shuts down, so late statuses still land in it. Tagged
messages that arrive before their episode's status (the status publisher can match the
recorder a moment after the policy's keypose publisher does) wait in a bounded buffer.
"""

from __future__ import annotations

import re
from pathlib import Path

from bi3d.data.bags import BagWriter

_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")
PENDING_LIMIT = 200  # messages per not-yet-announced episode


class EpisodeBags:
    def __init__(self, output_dir: Path | str, metadata: dict[str, str] | None = None,
                 keep_open: int = 2) -> None:
        """output_dir: where bags go (one folder per episode). metadata: stored in every
        bag (e.g. the policy checkpoint). keep_open: recent episodes whose bags stay open
        for late messages."""
        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.metadata = dict(metadata or {})
        self.keep_open = keep_open
        self._bags: dict[str, BagWriter] = {}  # episode_id -> open bag, oldest first
        self.current: str | None = None
        self.closed: list[Path] = []
        self._closed_ids: set[str] = set()
        self.dropped = 0  # messages that arrived before any episode
        self._pending: dict[str, list[tuple[str, str, int, bytes]]] = {}

    def bag_path(self, episode_id: str) -> Path:
        return self.output_dir / _UNSAFE.sub("_", episode_id)

    def on_episode(self, episode_id: str, info: dict[str, str]) -> None:
        """An episode_status for ``episode_id``: opens its bag the first time it is seen."""
        if not episode_id or episode_id in self._closed_ids:
            return
        bag = self._bags.get(episode_id)
        if bag is None:
            path = self.bag_path(episode_id)
            n = 1
            while path.exists():  # e.g. a restarted sim bridge reuses episode ids
                n += 1
                path = self.bag_path(f"{episode_id}_{n}")
            bag = BagWriter(path, {**self.metadata, "episode_id": episode_id, **info})
            self._bags[episode_id] = bag
            self.current = episode_id
            for args in self._pending.pop(episode_id, []):
                bag.write_raw(*args)
            while len(self._bags) > self.keep_open:
                self._close(next(iter(self._bags)))
        for key, value in info.items():
            bag.set_metadata(key, value)

    def write(self, topic: str, type_name: str, timestamp_ns: int, cdr: bytes,
              episode_id: str | None = None) -> None:
        if episode_id and episode_id not in self._bags and episode_id not in self._closed_ids:
            pending = self._pending.setdefault(episode_id, [])
            if len(pending) < PENDING_LIMIT:
                pending.append((topic, type_name, timestamp_ns, cdr))
            else:
                self.dropped += 1
            return
        target = episode_id if episode_id in self._bags else self.current
        if target is None:
            self.dropped += 1
            return
        self._bags[target].write_raw(topic, type_name, timestamp_ns, cdr)

    def _close(self, episode_id: str) -> None:
        bag = self._bags.pop(episode_id)
        bag.close()
        self._closed_ids.add(episode_id)
        self.closed.append(bag.path)

    def close(self) -> list[Path]:
        """Finalise every open bag; returns all bags written. Messages of episodes whose
        status never came are counted in ``dropped``."""
        self.dropped += sum(len(v) for v in self._pending.values())
        self._pending.clear()
        for episode_id in list(self._bags):
            self._close(episode_id)
        return self.closed
