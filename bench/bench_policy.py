"""Bi3D Diffuser Actor benchmark: per-keypose latency with the paper's 100-step DDPM sampler
and the fast samplers (DDIM, flow matching) in one run, what scene tokens in the loop, a
proprioception history, a scene position embedding, language FiLM and several keypose
candidates (their medoid answered) add to a DDIM keypose, and training iterations per second.

    PYTHONPATH=src .venv/bin/python bench/bench_policy.py --preset cpu --threads 1
    python bench/bench_policy.py --checkpoint checkpoints/bi3d_peract2_cpu.pt --bag DEMO_BAG

Inputs are synthetic 5-camera observations at the preset's image size (the numbers depend
on shapes, not on what the images show), or with ``--checkpoint`` that checkpoint's model
on the observations of a demo bag (``--bag``: its scene points fill the checkpoint's
context box as in an episode). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch
from policy_inputs import add_checkpoint_args, policy_and_samples  # beside this file

from bi3d.policy.config import PolicyConfig, preset
from bi3d.policy.policy import Bi3DPolicy


def _time(fn, repeats: int) -> list[float]:
    fn()  # warm-up (allocations, language cache)
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    # One thread: on a shared 2-core machine two OpenMP threads stall on tiny ops (100x).
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--fast-steps", type=int, default=10)
    p.add_argument("--train-iters", type=int, default=10)
    p.add_argument("--loop-tokens", type=int, default=64,
                   help="scene tokens in the loop for the variant row")
    p.add_argument("--candidates", type=int, default=8,
                   help="keypose pairs per observation for the medoid row")
    p.add_argument("--language", default="minilm", choices=["minilm", "hash"])
    add_checkpoint_args(p)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    cfg = preset(args.preset)
    cfg.language.backend = args.language
    policy, samples, label = policy_and_samples(p, args, cfg, f"{args.preset} preset")
    cfg = policy.cfg
    ds = policy.make_dataset(samples)
    obs = samples[0][0]
    model = policy.model.eval()
    batch = policy.collate([ds[0]])

    def encode_only():
        with torch.no_grad():
            model.encode(batch)

    rows = []
    enc = statistics.median(_time(encode_only, args.repeats))
    rows.append(("encode context once (vision + FPS + language + K/V)", "-", enc))
    for sampler, steps in (("ddpm", cfg.diffusion.train_timesteps), ("ddim", args.fast_steps)):
        t = _time(lambda s=sampler, n=steps: policy.predict_batch([obs], s, n), args.repeats)
        rows.append((f"predict(), {sampler}", steps, statistics.median(t)))
    flow_cfg = PolicyConfig.from_dict(cfg.to_dict())
    flow_cfg.diffusion.objective = flow_cfg.diffusion.sampler = "flow"
    flow_policy = Bi3DPolicy(flow_cfg, language_encoder=policy.language)
    flow_policy.fit_stats(ds)
    t = _time(lambda: flow_policy.predict_batch([obs], "flow", args.fast_steps), args.repeats)
    rows.append(("predict(), flow matching", args.fast_steps, statistics.median(t)))
    # What the architecture options cost per keypose (DDIM, same shapes otherwise).
    # Each: (row, its name in the cost line, the config changes (section, key, value)).
    variants = [
        (f"predict(), ddim, {args.loop_tokens} scene tokens in the loop",
         "scene tokens in the loop", [("denoiser", "scene_tokens_in_loop", args.loop_tokens)]),
        (f"predict(), ddim, {args.candidates} candidates, medoid answered",
         f"{args.candidates} candidates", [("diffusion", "candidates", args.candidates)]),
        ("predict(), ddim, proprioception history 3", "proprioception history",
         [("denoiser", "proprio_history", 3)]),
        ("predict(), ddim, scene position embedding", "scene position embedding",
         [("denoiser", "scene_position_embedding", True)]),
        ("predict(), ddim, heatmap anchors", "heatmap anchors",
         [("training", "heatmap_loss_weight", 1.0), ("denoiser", "heatmap_anchors", True)]),
    ]
    if cfg.vision.backbone == "small_cnn":  # FiLM needs a backbone that is not frozen
        variants.append(("predict(), ddim, language FiLM", "language FiLM",
                         [("vision", "language_film", True)]))
        variants.append((  # what scripts/train_bi3d_peract2.sh trains
            "predict(), ddim, grounding bundle (FiLM, heatmap anchors, position embedding)",
            "grounding bundle", [("vision", "language_film", True),
                                 ("training", "heatmap_loss_weight", 1.0),
                                 ("denoiser", "heatmap_anchors", True),
                                 ("denoiser", "scene_position_embedding", True)]))
    costs = {}
    for what, cost_name, changes in variants:
        variant = cfg.to_dict()
        for section, key, value in changes:
            variant[section][key] = value
        variant_policy = Bi3DPolicy(PolicyConfig.from_dict(variant),
                                    language_encoder=policy.language)
        variant_policy.fit_stats(ds)
        t = _time(lambda vp=variant_policy: vp.predict_batch([obs], "ddim", args.fast_steps),
                  args.repeats)
        rows.append((what, args.fast_steps, statistics.median(t)))
        costs[cost_name] = statistics.median(t)

    # Training: batch of the preset's size, rescale augmentation on, bf16 backbone.
    tc = cfg.training
    train_policy = Bi3DPolicy(cfg, language_encoder=policy.language)
    train_policy.fit_stats(ds)
    opt = torch.optim.AdamW(train_policy.model.parameters(), lr=tc.lr)
    train_batch = train_policy.collate([ds[i % len(ds)] for i in range(tc.batch_size)])
    train_batch["augment_scales"] = [1.0, 0.8, 1.2, 1.1] * (tc.batch_size // 4) + [1.0] * (
        tc.batch_size % 4
    )

    def train_step():
        losses = train_policy.compute_loss(train_batch)
        opt.zero_grad()
        losses["loss"].backward()
        opt.step()

    train_t = statistics.median(_time(train_step, args.train_iters))

    ddpm, ddim, flow = rows[1][2], rows[2][2], rows[3][2]
    print(f"## bench_policy ({label}, {args.threads} threads, "
          f"load average at end {os.getloadavg()[0]:.1f})\n")
    print(f"image {cfg.vision.image_size}², {len(cfg.vision.cameras)} cameras, "
          f"{cfg.vision.context_tokens} context tokens, width {cfg.denoiser.width}, "
          f"{cfg.denoiser.layers} layers, backbone {cfg.vision.backbone}\n")
    print("| what | steps | median latency ms | keyposes/s |")
    print("|---|---|---|---|")
    for name, steps, sec in rows:
        print(f"| {name} | {steps} | {sec * 1000:.1f} | {1 / sec:.1f} |")
    print(f"\nspeed-up over 100-step DDPM: DDIM-{args.fast_steps} {ddpm / ddim:.1f}x, "
          f"flow-{args.fast_steps} {ddpm / flow:.1f}x")
    print(f"cost over plain DDIM-{args.fast_steps}: "
          + ", ".join(f"{k} {v / ddim:.2f}x" for k, v in costs.items()))
    print(f"training: batch {tc.batch_size}, {train_t * 1000:.0f} ms/iteration, "
          f"{1 / train_t:.2f} it/s")


if __name__ == "__main__":
    main()
