"""``bi3d_bag_info BAG``: topics, types, counts and metadata of a bag (like ros2 bag info)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rosbags.rosbag2 import Reader

from bi3d.data.bags import bag_metadata


def describe(path: Path) -> str:
    lines = [f"bag: {path}"]
    with Reader(path) as reader:
        lines.append(f"messages: {reader.message_count}   duration: {reader.duration * 1e-9:.2f} s")
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            lines.append(f"  {conn.topic:<40} {conn.msgtype:<36} {conn.msgcount:>6}")
    meta = bag_metadata(path)
    if meta:
        lines.append("metadata: " + ", ".join(f"{k}={v}" for k, v in sorted(meta.items())))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("bags", nargs="+", type=Path, help="bag directories")
    args = parser.parse_args(argv)
    for bag in args.bags:
        print(describe(bag))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
