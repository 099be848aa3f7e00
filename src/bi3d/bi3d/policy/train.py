"""Training loop and CLI for every bi3d policy: Bi3D Diffuser Actor (default), PerAct²
(``--policy peract2``) and single-arm PerAct (``--policy peract``).

    bi3d_train --bags data/demos/train --out runs/train_cpu --iterations 4000
    bi3d_train --policy peract2 --bags data/demos/train --out runs/peract2_cpu --iterations 4000
    bi3d_train --bags data/demos/train --tasks lift_ball push_box --out runs/two --resume
    bi3d_train --synthetic 16 --iterations 200 --out /tmp/run --language hash   # smoke test
    torchrun --nproc_per_node 2 -m bi3d.policy.train --bags data/demos/train --out /tmp/ddp

(``bi3d_train`` and ``python -m bi3d.policy.train`` are the same CLI.) Demo bags are read
without ROS; the checkpoint records the tasks it was trained on. ``--resume`` continues
from OUT/checkpoint_last.pt with the weights, optimizer state and random streams saved
there, so an interrupted run ends where an uninterrupted one would. ``--init-from CKPT``
starts a new run from another run's weights and normalisation (a second stage with its own
learning-rate schedule: a warm restart); it needs the same architecture, and the
checkpoints record the stage they started from, so budgets add up.

Data-parallel under torchrun (gloo on CPU, nccl on GPU): every rank draws its own batches
from the same in-memory dataset with its own seed; rank 0 writes checkpoints and plots.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist

from bi3d.data.demos import load_demo_samples
from bi3d.policy.augment import apply_motions, sample_motions
from bi3d.policy.config import ConfigError
from bi3d.policy.dataset import KeyposeDataset, Sample
from bi3d.policy.interface import CheckpointError
from bi3d.policy.peract import PerActPolicy
from bi3d.policy.peract_config import PerActConfig
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train_args import config_from_args, parse_args

LOSS_KEYS = ("loss", "position", "rotation", "open", "ignore_collision")


def load_bag_samples(paths: Iterable[str | Path], tasks: list[str] | None = None,
                     demos_per_task: int | None = None) -> tuple[list[Sample], list[str]]:
    """Training pairs of the successful demo bags under ``paths`` (only ``tasks`` if given;
    only each task's first ``demos_per_task`` demos by seed if given), and the tasks found.
    ROS-free: rosbags with the shipped bi3d_msgs definitions."""
    samples, per_task = load_demo_samples(list(paths), tasks=tasks,
                                          demos_per_task=demos_per_task)
    if not samples:
        raise FileNotFoundError(
            f"no successful demos{f' of {tasks}' if tasks else ''} in {[str(p) for p in paths]}")
    print(f"{len(samples)} samples from {sum(per_task.values())} demos: {per_task}")
    return samples, sorted(per_task)


def with_counterfactuals(data: KeyposeDataset | Iterable[Sample],
                         tasks: Iterable[str]) -> list[Sample]:
    """``data`` and the samples it implies under other instructions, for ``tasks``
    (``training.counterfactual_instructions`` and ``counterfactual_tasks``)."""
    if isinstance(data, KeyposeDataset):
        raise ValueError("training.counterfactual_instructions needs the (observation, "
                         "keypose) samples, not a KeyposeDataset built from them")
    from bi3d.sim.tasks import counterfactual_samples  # the tasks know their distractors

    samples = list(data)
    implied = counterfactual_samples(samples, tasks)
    print(f"{len(implied)} counterfactual samples (other instructions, same observations)")
    return samples + implied


def _dist_info() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return rank, world


def save_loss_curve(history: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    it = history["iteration"]
    axes[0].plot(it, history["loss"], label="total")
    axes[0].set_yscale("log")
    axes[0].set_title("training loss (weighted sum of the components)")
    for key in (*LOSS_KEYS[1:], *(k for k in history if k not in ("iteration", *LOSS_KEYS))):
        axes[1].plot(it, history[key], label=key)  # the parts, and any auxiliary loss
    axes[1].set_yscale("log")
    axes[1].legend()
    axes[1].set_title("components")
    for ax in axes:
        ax.set_xlabel("iteration")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def draw_indices(ds: KeyposeDataset, batch_size: int, sampling: str,
                 gen: torch.Generator) -> list[int]:
    """A batch's sample indices: uniform over samples, or a task uniformly and then one of
    its samples (``task_balanced``: tasks with long demos do not crowd out the others)."""
    if sampling == "uniform":
        return torch.randint(0, len(ds), (batch_size,), generator=gen).tolist()
    by_task: dict[str, list[int]] = {}
    for i, task in enumerate(ds.tasks):
        by_task.setdefault(task, []).append(i)
    groups = [by_task[t] for t in sorted(by_task)]
    tasks = torch.randint(0, len(groups), (batch_size,), generator=gen).tolist()
    picks = torch.rand(batch_size, generator=gen).tolist()
    return [groups[t][min(int(u * len(groups[t])), len(groups[t]) - 1)]
            for t, u in zip(tasks, picks, strict=True)]


def train(
    policy: Bi3DPolicy | PerActPolicy,
    data: KeyposeDataset | Iterable[Sample],
    out_dir: str | Path | None = None,
    iterations: int | None = None,
    resume: str | Path | None = None,
    progress: bool = True,
    checkpoint_extra: dict[str, Any] | None = None,
    init_from: str | Path | None = None,
) -> dict[str, list[float]]:
    """Train ``policy`` in place; returns the loss history (means over each log window).

    Fits the normalisation stats on ``data`` unless they are set (or resumed). ``resume``
    restores weights, optimizer state, history and both random streams (batch sampling and
    the global torch generator used for diffusion noise), so training on from a checkpoint
    gives the weights an uninterrupted run would. ``checkpoint_extra`` is stored in every
    checkpoint's extra (e.g. the training tasks), beside ``samples`` (the dataset's size,
    so iterations convert to epochs) and ``train_seconds`` (wall time of the training loop
    summed over resumes, the budget a run spent).

    ``init_from`` (ignored when ``resume`` exists: a resumed run already holds it) starts
    from that checkpoint's weights and normalisation stats, with a fresh optimizer and this
    run's iterations and schedule; every checkpoint then records it under ``init_from``
    (its file name, iteration and train_seconds), so a staged model's whole budget is the
    sum over its stages. The policy may switch on inputs the base lacks
    (``TorchPolicy.grow_from``: Bi3D's proprioception history); the parameters they add
    start fresh and are listed under ``init_from["fresh_parameters"]``.
    """
    tc = policy.cfg.training
    iterations = iterations or tc.iterations
    rank, world = _dist_info()
    if tc.counterfactual_instructions:
        data = with_counterfactuals(data, tc.counterfactual_tasks)
    ds = data if isinstance(data, KeyposeDataset) else policy.make_dataset(data)
    resuming = resume is not None and Path(resume).is_file()
    lineage: dict[str, Any] | None = None
    if init_from is not None and not resuming:
        # Refuses another architecture, but for inputs switched on over the base.
        base, fresh = policy.grow_from(init_from)
        lineage = {"checkpoint": Path(init_from).name, "iteration": base.get("iteration"),
                   "train_seconds": base.get("train_seconds"),
                   "init_from": base.get("init_from"),  # a stage of a staged run
                   "fresh_parameters": fresh}
        if fresh:
            print(f"bi3d_train: {len(fresh)} parameters start fresh over {init_from}: "
                  + ", ".join(fresh), flush=True)
    if not bool(policy.model.stats_ready):
        policy.fit_stats(ds)
    model = policy.model
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=tc.lr, weight_decay=tc.weight_decay)
    history: dict[str, list[float]] = {k: [] for k in ("iteration", *LOSS_KEYS)}
    start, spent = 0, 0.0
    gen = torch.Generator().manual_seed(tc.seed + 1000 * rank)
    torch.manual_seed(tc.seed + 1000 * rank)  # diffusion noise / timesteps
    if resuming:
        extra = policy.load_weights(resume)
        lineage = extra.get("init_from")
        opt.load_state_dict(extra["optimizer"])
        start, history = int(extra["iteration"]), extra["history"]
        spent = float(extra.get("train_seconds", 0.0))
        if world == 1 and "rng_batches" in extra:  # per-rank streams are not saved
            gen.set_state(extra["rng_batches"])
            torch.set_rng_state(extra["rng_torch"])
        else:
            gen.manual_seed(tc.seed + 1000 * rank + start)
            torch.manual_seed(tc.seed + 1000 * rank + start)
    ddp_model: torch.nn.Module = model
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if policy.device.type == "cuda" else "gloo")
        ddp_model = torch.nn.parallel.DistributedDataParallel(
            model,
            device_ids=[policy.device.index] if policy.device.type == "cuda" else None,
            find_unused_parameters=False,
        )
    out = Path(out_dir) if out_dir is not None else None
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=iterations, initial=start, desc="train", dynamic_ncols=True)
    window: dict[str, list[float]] = {k: [] for k in LOSS_KEYS}
    lo, hi = tc.augment_scale
    se3 = tc.se3_range
    model.train()
    t_loop = time.perf_counter()
    for it in range(start, iterations):
        if tc.lr_schedule == "cosine" or tc.warmup_iterations:
            lr = tc.lr
            if tc.lr_schedule == "cosine":
                lr = 0.5 * tc.lr * (1 + math.cos(math.pi * it / iterations))
            if tc.warmup_iterations:  # linear warm-up (PerAct: 3000 iterations)
                lr *= min(1.0, (it + 1) / tc.warmup_iterations)
            for group in opt.param_groups:
                group["lr"] = lr
        idx = draw_indices(ds, tc.batch_size, tc.sampling, gen)
        batch = policy.collate([ds[i] for i in idx])
        aug = torch.rand(tc.batch_size, generator=gen) < tc.augment_prob
        scales = lo + (hi - lo) * torch.rand(tc.batch_size, generator=gen)
        batch["augment_scales"] = [float(s) if a else 1.0 for s, a in zip(scales, aug, strict=True)]
        if se3.enabled:  # drawn only when on, so runs without it keep their random stream
            batch = apply_motions(batch, sample_motions(tc.batch_size, se3, gen))
        losses = ddp_model(batch)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        if tc.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, tc.grad_clip)
        opt.step()
        for k in losses:  # the LOSS_KEYS, and an auxiliary loss where one is on
            window.setdefault(k, []).append(float(losses[k].detach()))
        step = it + 1
        if step % tc.log_every == 0 or step == iterations:
            history["iteration"].append(step)
            for k, values in window.items():
                history.setdefault(k, []).append(sum(values) / len(values))
                values.clear()
            if bar is not None:
                bar.set_postfix(loss=f"{history['loss'][-1]:.3f}")
        if bar is not None:
            bar.update(1)
        due = step % tc.checkpoint_every == 0 or step == iterations
        facts = {**(checkpoint_extra or {}), "iteration": step, "samples": len(ds),
                 "train_seconds": spent + time.perf_counter() - t_loop}
        if lineage is not None:
            facts["init_from"] = lineage
        if out is not None and rank == 0 and due:
            extra = {**facts, "optimizer": opt.state_dict(), "history": history,
                     "rng_batches": gen.get_state(), "rng_torch": torch.get_rng_state()}
            policy.save(out / "checkpoint_last.pt", extra)
            if history["iteration"]:
                save_loss_curve(history, out / "loss_curve.png")
        if out is not None and rank == 0 and tc.keep_every and step % tc.keep_every == 0:
            policy.save(out / f"checkpoint_{step:06d}.pt", facts)
    if bar is not None:
        bar.close()
    if world > 1:
        dist.barrier()
    return history


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv, __doc__)
    torch.set_num_threads(args.threads)
    try:
        cfg = config_from_args(args)
    except ConfigError as err:  # a flag out of range: say which, no traceback
        raise SystemExit(f"bi3d_train: {err}") from None
    if args.demos_per_task is not None and args.demos_per_task < 1:
        raise SystemExit(f"bi3d_train: --demos-per-task must be >= 1, got {args.demos_per_task}")
    rank, world = _dist_info()
    device = args.device
    if device == "cuda" and world > 1:
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
    tasks: list[str] = []
    if args.bags:
        samples, tasks = load_bag_samples(args.bags, args.tasks, args.demos_per_task)
    elif args.demos_per_task is not None:
        raise SystemExit("bi3d_train: --demos-per-task applies to --bags only")
    else:
        from bi3d.policy.synthetic import make_samples

        samples = make_samples(
            args.synthetic,
            seed=cfg.training.seed,
            image_size=cfg.vision.image_size,
            cameras=cfg.vision.cameras,
        )
    out = Path(args.out)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    policy: Bi3DPolicy | PerActPolicy
    if isinstance(cfg, PerActConfig):
        policy = PerActPolicy(cfg, device=device, seed=cfg.training.seed)
    else:
        policy = Bi3DPolicy(cfg, device=device, seed=cfg.training.seed)
    t0 = time.time()
    resume = out / "checkpoint_last.pt" if args.resume else None
    extra: dict = {"tasks": tasks}
    if args.demos_per_task is not None:
        extra["demos_per_task"] = args.demos_per_task
    try:
        history = train(policy, samples, out, resume=resume, checkpoint_extra=extra,
                        init_from=args.init_from)
    except CheckpointError as err:  # a checkpoint of another architecture, or no such file
        # --init-from is read only when no checkpoint_last is there to resume from.
        from_init = args.init_from is not None and not (resume and resume.is_file())
        raise SystemExit(f"bi3d_train: {'--init-from: ' if from_init else ''}{err}") from None
    if rank == 0:
        print(
            f"trained {history['iteration'][-1] if history['iteration'] else 0} iterations "
            f"in {time.time() - t0:.1f} s on {world} process(es); "
            f"final loss {history['loss'][-1]:.4f}; checkpoint {out / 'checkpoint_last.pt'}"
        )
    if world > 1 and dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
