"""Render benchmark: five RGB-D cameras, render + convert + publish-ready message, with
today's meshes and with each rendering change, in one run.

    python bench/bench_render.py --rounds 15

Per image size (128², 256²) it builds one ``BimanualSim`` per variant, resets the same
episode in each, and times ``observation_to_msg(sim.observation())`` (render the five
cameras, convert depth to metres, read the robot state, build the ``bi3d_msgs``
Observation with its ``sensor_msgs/Image`` buffers) in interleaved rounds: each round
times every variant once, in an order that rotates, so load from other jobs on a shared
machine hits every variant alike. Variants:

- ``original``: pybullet_data's Panda visual meshes, everything rasterised every time
  (today's render, the baseline);
- ``low-poly``: the decimated visual meshes (``SceneConfig.arm_visual_face_fraction``);
- ``low-poly + static bg``: also the cached floor and table picture for the fixed cameras
  (``CameraConfig.static_background``): the default configuration.

Prints a Markdown table: median wall-clock ms per observation (render + state part,
message part, total), Hz from the median total, and the ratio to ``original`` at the same
size; also the median CPU time of the process per observation and its Hz (the renderer
is single-threaded, so that is what a core of its own would give; on a shared machine
wall time is longer by whatever the other jobs take). The first observation of the
static-background variant also renders the fixed cameras' background pictures; it is
reported on its own line, not in the medians.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass

from bi3d.sim.config import DEFAULT_ARM_VISUAL_FACE_FRACTION, CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim


@dataclass(frozen=True)
class Variant:
    name: str
    face_fraction: float
    static_background: bool


VARIANTS = (
    Variant("original", 1.0, False),
    Variant("low-poly", DEFAULT_ARM_VISUAL_FACE_FRACTION, False),
    Variant("low-poly + static bg", DEFAULT_ARM_VISUAL_FACE_FRACTION, True),
)


Sample = tuple[float, float, float]  # wall s of observation, wall s of message, CPU s


def measure(size: int, rounds: int, task: str, variation: int, seed: int
            ) -> tuple[dict[str, list[Sample]], float]:
    """Per variant, one ``Sample`` per round; and the static-background variant's first
    observation in wall s (its pictures are rendered then)."""
    from bi3d_ros.conversions import observation_to_msg

    sims: dict[str, BimanualSim] = {}
    first = 0.0
    try:
        for v in VARIANTS:
            sims[v.name] = BimanualSim(SceneConfig(
                arm_visual_face_fraction=v.face_fraction,
                cameras=CameraConfig(image_size=size, static_background=v.static_background)))
            sims[v.name].reset(task, variation, seed)
            t = time.perf_counter()
            observation_to_msg(sims[v.name].observation("bench", 0))  # warm-up
            if v.static_background:
                first = time.perf_counter() - t
        samples: dict[str, list[Sample]] = {v.name: [] for v in VARIANTS}
        for r in range(rounds):
            k = r % len(VARIANTS)
            for v in VARIANTS[k:] + VARIANTS[:k]:
                c0, t0 = time.process_time(), time.perf_counter()
                obs = sims[v.name].observation("bench", r)
                t1 = time.perf_counter()
                observation_to_msg(obs)
                t2, c2 = time.perf_counter(), time.process_time()
                samples[v.name].append((t1 - t0, t2 - t1, c2 - c0))
    finally:
        for sim in sims.values():
            sim.close()
    return samples, first


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--sizes", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--task", default="lift_tray")
    ap.add_argument("--variation", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cmd = "python bench/bench_render.py " + " ".join(sys.argv[1:] if argv is None else argv)
    load_before = os.getloadavg()[0]
    results = {size: measure(size, args.rounds, args.task, args.variation, args.seed)
               for size in args.sizes}
    load_after = os.getloadavg()[0]
    lines = [
        f"Command: `{cmd}`", "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; ER_TINY_RENDERER; {args.task} v{args.variation} seed "
        f"{args.seed} at reset; {args.rounds} interleaved rounds; 1-min load average "
        f"{load_before:.1f} before, {load_after:.1f} after.", "",
        "| size | variant | observation ms | message ms | total ms | Hz | speed-up "
        "| CPU ms | Hz on CPU time | speed-up on CPU time |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for size, (samples, first) in results.items():
        base = statistics.median(a + b for a, b, _ in samples["original"])
        base_cpu = statistics.median(c for _, _, c in samples["original"])
        for v in VARIANTS:
            s = samples[v.name]
            obs = statistics.median(a for a, _, _ in s)
            msg = statistics.median(b for _, b, _ in s)
            total = statistics.median(a + b for a, b, _ in s)
            cpu = statistics.median(c for _, _, c in s)
            lines.append(f"| {size}² | {v.name} | {obs * 1e3:.1f} | {msg * 1e3:.2f} | "
                         f"{total * 1e3:.1f} | {1 / total:.1f} | {base / total:.2f} | "
                         f"{cpu * 1e3:.1f} | {1 / cpu:.1f} | {base_cpu / cpu:.2f} |")
        lines.append(f"| {size}² | first observation, static bg (renders the background) | "
                     f"| | {first * 1e3:.1f} | | | | | |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
