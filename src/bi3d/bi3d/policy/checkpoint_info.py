"""Print facts about a policy checkpoint for shell scripts.

python -m bi3d.policy.checkpoint_info --tasks CKPT        # "lift_ball push_box ..."
python -m bi3d.policy.checkpoint_info --image-size CKPT   # "128"
python -m bi3d.policy.checkpoint_info --cameras CKPT      # "[front,left_wrist,right_wrist]"

``--cameras`` prints a ROS parameter value (``-p cameras:=...``), so that a simulator
renders only the views the policy reads.
"""

from __future__ import annotations

import argparse
import sys

from bi3d.policy.interface import CheckpointError, load_checkpoint, recorded_tasks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--tasks", action="store_true", help="tasks it was trained on")
    what.add_argument("--image-size", action="store_true", help="camera image side it reads")
    what.add_argument("--cameras", action="store_true",
                      help="cameras it reads, as a ROS string-array parameter value")
    parser.add_argument("checkpoint")
    args = parser.parse_args(argv)
    try:
        ckpt = load_checkpoint(args.checkpoint)
    except CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.tasks:
        tasks = recorded_tasks(ckpt["extra"])
        if not tasks:
            print(
                f"error: {args.checkpoint} does not record its training tasks; pass --tasks",
                file=sys.stderr,
            )
            return 1
        print(" ".join(tasks))
    elif args.cameras:  # every bi3d policy config has a vision section
        print("[" + ",".join(ckpt["config"]["vision"]["cameras"]) + "]")
    else:
        print(ckpt["config"]["vision"]["image_size"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
