"""Bi3D checkpoints side by side in one run, on the same demo bag's observations: context
encoding, a keypose with the checkpoint's own sampler (DDIM-10 for the cpu preset), a
keypose with the paper's 100-step DDPM, and a training iteration, each as a ratio to the
first checkpoint's.

    python bench/bench_checkpoints.py --bag DEMO_BAG --threads 1 \
        checkpoints/bi3d_peract2_cpu.pt OTHER_CHECKPOINT.pt

The machine is shared and its load drifts, so the checkpoints take turns within every
repeat (round-robin) and only the ratios within one run compare. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from bi3d.data.demos import read_episode_samples
from bi3d.policy.loading import load_policy
from bi3d.policy.policy import Bi3DPolicy


@dataclass
class Contender:
    """One checkpoint and the timed calls on its inputs, by row name."""

    label: str
    policy: Bi3DPolicy
    calls: dict[str, Callable[[], None]]


def contender(path: str, bag: str) -> Contender:
    """The checkpoint at ``path`` and its calls on the first observation of ``bag`` (the
    training iteration uses a fresh copy of its model, so timing never changes the
    weights that the keypose rows run)."""
    policy = load_policy(path)
    if not isinstance(policy, Bi3DPolicy):
        raise SystemExit(f"{path}: not a Bi3D checkpoint")
    samples = read_episode_samples(bag)
    ds = policy.make_dataset(samples)
    obs = samples[0][0]
    cfg = policy.cfg
    encode_batch = policy.collate([ds[0]])

    def encode() -> None:
        with torch.no_grad():
            policy.model.eval().encode(encode_batch)

    trainee = Bi3DPolicy(cfg, language_encoder=policy.language)
    trainee.fit_stats(ds)
    opt = torch.optim.AdamW(trainee.model.parameters(), lr=cfg.training.lr)
    size = cfg.training.batch_size
    train_batch = trainee.collate([ds[i % len(ds)] for i in range(size)])

    def train_step() -> None:
        trainee.model.train()
        losses = trainee.compute_loss(train_batch)
        opt.zero_grad()
        losses["loss"].backward()
        opt.step()

    sampler = f"{cfg.diffusion.sampler}-{cfg.diffusion.sampler_steps}"
    ddpm_steps = cfg.diffusion.train_timesteps
    calls = {
        "encode context once (vision + FPS + language + K/V)": encode,
        f"keypose, the checkpoint's sampler ({sampler})": lambda: policy.predict_batch([obs]),
        f"keypose, DDPM-{ddpm_steps}": lambda: policy.predict_batch([obs], "ddpm", ddpm_steps),
        f"training iteration, batch {size}": train_step,
    }
    views = len(cfg.vision.cameras)
    return Contender(f"{Path(path).name} ({views} views)", policy, calls)


def round_robin(contenders: list[Contender], repeats: int) -> dict[str, dict[str, float]]:
    """Median seconds per (checkpoint label, row); every call is warmed up once first."""
    times: dict[str, dict[str, list[float]]] = {
        c.label: {row: [] for row in c.calls} for c in contenders}
    for c in contenders:
        for fn in c.calls.values():
            fn()  # allocations, the language cache
    for _ in range(repeats):
        for c in contenders:
            for row, fn in c.calls.items():
                t = time.perf_counter()
                fn()
                times[c.label][row].append(time.perf_counter() - t)
    return {label: {row: statistics.median(v) for row, v in rows.items()}
            for label, rows in times.items()}


def table(contenders: list[Contender], medians: dict[str, dict[str, float]]) -> str:
    base = contenders[0]
    lines = ["| what | " + " | ".join(f"{c.label} ms" for c in contenders)
             + " | " + " | ".join(f"{c.label} / first" for c in contenders[1:]) + " |",
             "|---|" + "---:|" * (2 * len(contenders) - 1)]
    for i, row in enumerate(base.calls):
        # Rows match by position: the sampler's name may differ between checkpoints.
        values = [medians[c.label][list(c.calls)[i]] for c in contenders]
        ratios = [v / values[0] for v in values[1:]]
        lines.append(f"| {row} | " + " | ".join(f"{v * 1000:.1f}" for v in values) + " | "
                     + " | ".join(f"{r:.2f}x" for r in ratios) + " |")
    for c in contenders:
        keypose = medians[c.label][list(c.calls)[1]]
        train = medians[c.label][list(c.calls)[3]]
        lines.append(f"\n{c.label}: {1 / keypose:.1f} keyposes/s with its sampler, "
                     f"{1 / train:.2f} training it/s")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", help="Bi3D checkpoints; the first is the baseline")
    p.add_argument("--bag", required=True, help="a demo bag whose first observation they answer")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--repeats", type=int, default=10, help="timed calls per row and checkpoint")
    args = p.parse_args()
    if len(args.checkpoints) < 2:
        p.error("give at least two checkpoints (the first is the baseline)")
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    torch.set_num_threads(args.threads)
    contenders = [contender(path, args.bag) for path in args.checkpoints]
    if len({c.label for c in contenders}) < len(contenders):
        p.error("two checkpoints share a file name and view count: copy one under another name")
    medians = round_robin(contenders, args.repeats)
    print(f"## bench_checkpoints ({args.threads} threads, {args.repeats} round-robin repeats, "
          f"load average at end {os.getloadavg()[0]:.1f})\n")
    print(f"observation: first of {Path(args.bag).name}\n")
    print(table(contenders, medians))


if __name__ == "__main__":
    main()
