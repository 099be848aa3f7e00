"""Episodes per minute at 1 and N workers, on processes and on a local Ray instance.

    python bench/bench_parallel.py --episodes 2 --workers 2

One run times, back to back on the same machine: benchmark episodes of the scripted
expert through the planner (``bi3d_benchmark --agent expert``, each in a fresh process)
and demo generation (``bi3d_generate_demos``, five cameras at 128², one bag each), with
1 worker and with ``--workers`` workers on processes and on Ray. It prints episodes per
minute and the ratio against 1 worker measured in the same run (the machine is shared).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bi3d.eval.benchmark import PERACT2, Split
from bi3d.eval.benchmark_cli import EXPERT, RunConfig, run_benchmark
from bi3d.eval.parallel import Engine, ParallelConfig

TASKS = ("lift_tray", "push_box", "handover_item_easy", "pick_plate")


def episodes_per_minute(parallel: ParallelConfig, episodes: int) -> float:
    eps = PERACT2.episodes(Split.EVAL_SEEN, list(TASKS), count=episodes)
    t = time.perf_counter()
    results = list(run_benchmark(eps, RunConfig(EXPERT, PERACT2.keypose_limit), parallel,
                                 progress=False))
    assert len(results) == len(eps)
    return len(eps) / ((time.perf_counter() - t) / 60)


def demos_per_minute(parallel: ParallelConfig, episodes: int) -> float:
    from bi3d_ros.tools import generate_demos

    with tempfile.TemporaryDirectory() as out:
        argv = ["--protocol", "train", "--tasks", *TASKS, "--episodes", str(episodes),
                "--workers", str(parallel.workers), "--engine", parallel.engine.value,
                "--out", str(Path(out) / "demos")]
        t = time.perf_counter()
        assert generate_demos.main(argv) == 0
        return episodes * len(TASKS) / ((time.perf_counter() - t) / 60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=2, help="per task (4 tasks)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    configs = {"1 worker": ParallelConfig(1),
               f"{args.workers} processes": ParallelConfig(args.workers),
               f"{args.workers} Ray workers": ParallelConfig(args.workers, Engine.RAY)}
    rows = []
    for job, fn in (("benchmark episodes (expert via planner)", episodes_per_minute),
                    ("demos (expert motion, 5 cameras 128², bags)", demos_per_minute)):
        rates = {name: fn(cfg, args.episodes) for name, cfg in configs.items()}
        base = rates["1 worker"]
        for name, rate in rates.items():
            rows.append(f"| {job} | {name} | {rate:.1f} | {rate / base:.2f}x |")
    print(f"{args.episodes} episodes of each of {', '.join(TASKS)} per configuration")
    print("| job | engine | episodes/min | vs 1 worker |\n|---|---|---:|---:|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
