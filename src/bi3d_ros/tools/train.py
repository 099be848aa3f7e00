"""``bi3d_train``: train a policy on demo bags.

Reads the bags (observation k + expert keypose k pairs) into the sample cache
``OUT/samples.pkl`` and runs the training CLI of ``bi3d.policy.train`` on it; every other
argument is passed through (``--preset``, ``--iterations``, ``--resume``, ...). The
checkpoint records the tasks it was trained on.

    bi3d_train --bags data/demos/train --out runs/train_cpu --iterations 4000
    torchrun --nproc_per_node 2 $(which bi3d_train) --bags data/demos/train --out runs/ddp
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
from pathlib import Path

import torch

from bi3d.policy import train as core
from bi3d.policy.interface import load_checkpoint
from bi3d_ros.demo_bags import find_bags, load_demo_samples


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Other arguments: see python -m bi3d.policy.train --help")
    parser.add_argument("--bags", nargs="+", required=True, type=Path,
                        help="demo bags or folders of them")
    parser.add_argument("--tasks", nargs="+", help="only these tasks (default: all found)")
    parser.add_argument("--out", required=True, type=Path)
    args, rest = parser.parse_known_args(argv if argv is not None else sys.argv[1:])
    cache = args.out / "samples.pkl"
    rank = int(os.environ.get("RANK", "0"))
    bags = find_bags(args.bags)
    wanted = {"bags": [str(b) for b in bags], "filter": sorted(args.tasks or [])}
    if rank == 0 and cache.exists():
        with open(cache, "rb") as fh:
            cached = pickle.load(fh)
        if {"bags": cached.get("bags"), "filter": cached.get("filter")} != wanted:
            print(f"{cache} was built from other bags or tasks: rebuilding it")
            cache.unlink()
    if rank == 0 and not cache.exists():
        samples, per_task = load_demo_samples(args.bags, tasks=args.tasks)
        args.out.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump({"samples": samples, "tasks": sorted(per_task), **wanted}, fh)
        tmp.replace(cache)
        print(f"{len(samples)} samples from {sum(per_task.values())} demos: {per_task}")
    elif rank != 0:
        import time

        while not cache.exists():  # rank 0 writes the cache
            time.sleep(1.0)
    core.main(["--samples", str(cache), "--out", str(args.out), *rest])
    if rank == 0:
        with open(cache, "rb") as fh:
            tasks = pickle.load(fh)["tasks"]
        path = args.out / "checkpoint_last.pt"
        ckpt = load_checkpoint(path)
        ckpt["extra"]["tasks"] = tasks
        torch.save(ckpt, path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
