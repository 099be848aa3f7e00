"""Simulator benchmark: camera render rate, physics rate, expert success per task.

    python bench/bench_sim.py --seeds 50 --out docs/results/sim.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

from tqdm import tqdm

from bi3d.sim.cameras import Cameras
from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.expert import Expert
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import TASKS, make_task


def bench_render(size: int, repeats: int) -> float:
    """Seconds per observation of all five cameras at ``size``²."""
    scene = BimanualScene(SceneConfig(cameras=CameraConfig(image_size=size)))
    try:
        make_task("lift_tray").reset(scene, 0, 0)
        cams = Cameras(scene)
        cams.render()  # warm-up
        t = time.perf_counter()
        for _ in range(repeats):
            cams.render()
        return (time.perf_counter() - t) / repeats
    finally:
        scene.close()


def bench_physics(steps: int) -> float:
    """Physics steps per second with both arms tracking targets and a task's objects."""
    scene = BimanualScene()
    try:
        make_task("put_item_in_drawer").reset(scene, 0, 0)
        t = time.perf_counter()
        scene.step(steps)
        return steps / (time.perf_counter() - t)
    finally:
        scene.close()


def bench_experts(tasks: list[str], seeds: int) -> dict[str, tuple[int, int, float, list]]:
    """Per task: (successes, episodes, seconds per demo, failures as (variation, seed, why))."""
    expert = Expert()
    out = {}
    try:
        for name in tasks:
            nv = make_task(name).num_variations
            ok, fails = 0, []
            t = time.perf_counter()
            for seed in tqdm(range(seeds), desc=name, file=sys.stderr, leave=False):
                demo = expert.run(name, seed % nv, seed)
                ok += demo.success
                if not demo.success:
                    fails.append((seed % nv, seed, demo.error or "success predicate false"))
            out[name] = (ok, seeds, (time.perf_counter() - t) / seeds, fails)
            tqdm.write(f"{name}: {ok}/{seeds}", file=sys.stderr)
    finally:
        expert.close()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50,
                    help="episodes per task (variation = seed mod n)")
    ap.add_argument("--tasks", nargs="*", default=sorted(TASKS), choices=sorted(TASKS))
    ap.add_argument("--render-repeats", type=int, default=5)
    ap.add_argument("--physics-steps", type=int, default=4800)
    ap.add_argument("--out", default="", help="also write a Markdown report here")
    args = ap.parse_args(argv)
    cmd = "python bench/bench_sim.py " + " ".join(sys.argv[1:] if argv is None else argv)
    r128 = bench_render(128, args.render_repeats)
    r256 = bench_render(256, args.render_repeats)
    phys = bench_physics(args.physics_steps)
    experts = bench_experts(args.tasks, args.seeds) if args.seeds > 0 else {}
    lines = [
        "# Simulator benchmark", "",
        f"Command: `{cmd}`", "",
        f"Machine: {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}; ER_TINY_RENDERER; numbers from one run.", "",
        "| measure | value |", "|---|---|",
        f"| five cameras 128² | {r128 * 1000:.0f} ms per observation ({1 / r128:.2f} Hz) |",
        f"| five cameras 256² | {r256 * 1000:.0f} ms per observation ({1 / r256:.2f} Hz) |",
        f"| ratio 256²/128² (same run) | {r256 / r128:.2f} |",
        f"| physics, both arms + drawer task, 240 Hz | {phys:.0f} steps/s |", "",
    ]
    if experts:
        total_ok = sum(v[0] for v in experts.values())
        total = sum(v[1] for v in experts.values())
        lines += ["## Scripted expert success", "",
                  "| task | success | rate | s per demo |", "|---|---|---|---|"]
        for name, (ok, n, sec, _) in experts.items():
            lines.append(f"| {name} | {ok}/{n} | {100 * ok / n:.0f}% | {sec:.2f} |")
        lines += [f"| **all** | {total_ok}/{total} | {100 * total_ok / total:.1f}% | |", ""]
        fails = [(n, *f) for n, v in experts.items() for f in v[3]]
        if fails:
            lines += ["Failures (task, variation, seed, reason):", ""]
            lines += [f"- {n} v{v} seed {s}: {why}" for n, v, s, why in fails]
            lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
