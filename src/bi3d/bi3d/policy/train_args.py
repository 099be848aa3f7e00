"""``bi3d_train``'s command line: its flags, and the policy config they build (a preset, or
``--config`` JSON, with each given flag written over it; flags of one policy family are
refused for the other)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from bi3d.policy.config import PolicyConfig, preset
from bi3d.policy.peract_config import PerActConfig, peract_preset
from bi3d.types import CAMERA_NAMES

# --policy choices; a checkpoint then names the policy it holds (bi3d.policy.loading).
POLICIES = ("bi3d", "peract2", "peract")

def parse_args(argv: list[str] | None, description: str | None = None) -> argparse.Namespace:
    """``bi3d_train``'s flags; ``description`` heads its --help (the CLI's usage, kept with
    the training loop in ``bi3d.policy.train``)."""
    p = argparse.ArgumentParser(
        prog="bi3d_train",
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--bags", nargs="+", help="demo bags or folders of them")
    src.add_argument("--synthetic", type=int, help="N synthetic box scenes (smoke tests)")
    p.add_argument("--policy", default="bi3d", choices=POLICIES,
                   help="bi3d: Bi3D Diffuser Actor; peract2: bimanual PerAct²; "
                        "peract: single-arm PerAct (the arm of --single-arm)")
    p.add_argument("--single-arm", choices=["left", "right"],
                   help="the arm a single-arm policy drives (default right)")
    p.add_argument("--tasks", nargs="+", help="with --bags: only these tasks (default: all)")
    p.add_argument("--demos-per-task", type=int, metavar="N",
                   help="with --bags: only the first N demos of each task, by seed (a "
                        "data-scaling curve; default: all)")
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    p.add_argument("--config", help="JSON file with a full config dict (overrides --preset)")
    p.add_argument("--out", required=True, help="folder for checkpoints and the loss curve")
    p.add_argument("--iterations", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--objective", choices=["ddpm", "flow"])
    p.add_argument(
        "--prediction",
        choices=["epsilon", "sample"],
        help="network target: noise/velocity (paper) or the clean pose",
    )
    p.add_argument("--lr-schedule", choices=["constant", "cosine"])
    p.add_argument("--warmup", type=int, help="linear learning-rate warm-up, iterations")
    p.add_argument("--backbone", choices=["small_cnn", "mobilenet_v2"])
    p.add_argument("--language", choices=["minilm", "hash"])
    p.add_argument("--language-film", action="store_true", default=None,
                   help="FiLM the visual features by the instruction's mean embedding: every "
                        "small_cnn stage (RT-1's FiLM-EfficientNet), or a frozen backbone's "
                        "per-pixel projection to tokens")
    p.add_argument("--checkpoint-every", type=int)
    p.add_argument("--keep-every", type=int,
                   help="also keep checkpoint_<iteration>.pt every N iterations (curves)")
    p.add_argument("--se3-translation", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="SE(3) augmentation: translation range per axis, m (PerAct 0.125)")
    p.add_argument("--se3-yaw", type=float, help="SE(3) augmentation: yaw range, deg (PerAct 45)")
    p.add_argument("--scene-bounds", type=float, nargs=6,
                   metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                   help="world box (m) whose points become context tokens: a box around "
                        "the workspace spends the tokens on the objects, not the floor")
    p.add_argument("--voxel-bounds", type=float, nargs=6,
                   metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                   help="PerAct: world box (m) the voxel grid spans (default: the 1 m cube "
                        "over the bimanual workspace); every demonstrated keypose must lie "
                        "inside")
    p.add_argument("--context-tokens", type=int, help="scene points the denoiser attends to")
    p.add_argument("--proprio-history", type=int, metavar="N",
                   help="also each arm's pose at the last N observations, as context tokens "
                        "(3D Diffuser Actor: 3)")
    p.add_argument("--scene-tokens-in-loop", type=int, metavar="N",
                   help="the first N context tokens self-attend with the arm tokens at "
                        "every denoising step (3D Diffuser Actor)")
    p.add_argument("--scene-position-embedding", action="store_true", default=None,
                   help="scene tokens also carry an embedding of their world position, so "
                        "attention can read where the attended object is")
    p.add_argument("--heatmap-loss", type=float, metavar="WEIGHT",
                   help="auxiliary loss: each arm scores the context tokens by their "
                        "distance to its target keypose (0: off)")
    p.add_argument("--heatmap-sigma", type=float, metavar="M",
                   help="width (m) of the heatmap's Gaussian around each target keypose "
                        "(default 0.05)")
    p.add_argument("--heatmap-anchors", action="store_true", default=None,
                   help="each arm's heatmap point becomes a context token the denoiser "
                        "refines from (needs --heatmap-loss)")
    p.add_argument("--heatmap-anchor-radius", type=float, metavar="M",
                   help="soft-argmax each anchor only over the tokens within M metres of its "
                        "heatmap's peak (on the likelier of two objects, not between them)")
    p.add_argument("--anchor-residual", action="store_true", default=None,
                   help="the clean keypose position as an offset from its arm's heatmap "
                        "anchor (needs --heatmap-anchors and --prediction sample)")
    p.add_argument("--anchor-teacher-forcing", type=float, metavar="FRACTION",
                   help="that fraction of each batch anchored on its noised target keypose "
                        "instead of the heatmap's point (needs --heatmap-anchors)")
    p.add_argument("--anchor-teacher-noise", type=float, metavar="M",
                   help="Gaussian noise (m per axis) on a teacher-forced anchor (default 0.03)")
    p.add_argument("--sampler-steps", type=int,
                   help="DDIM / flow denoising steps at inference (3DFA: 5 flow steps)")
    p.add_argument("--cameras", nargs="+", choices=CAMERA_NAMES,
                   help="the views the policy reads (3DFA: front left_wrist right_wrist)")
    p.add_argument("--counterfactual-instructions", action="store_true", default=None,
                   help="also train on each distractor task's first observations under the "
                        "instruction naming another object, the expert's keypose moved "
                        "onto it (--counterfactual-tasks)")
    p.add_argument("--counterfactual-tasks", nargs="+", metavar="TASK",
                   help="the tasks --counterfactual-instructions makes samples for (default "
                        "lift_ball handover_item; put_item_in_drawer also has them: its "
                        "drawers); implies --counterfactual-instructions")
    p.add_argument("--sampling", choices=["uniform", "task_balanced"],
                   help="batch sampling over samples, or over tasks first")
    p.add_argument("--seed", type=int)
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint_last.pt")
    p.add_argument("--init-from", type=Path, metavar="CKPT",
                   help="start from this checkpoint's weights and normalisation, with a "
                        "fresh optimizer and this run's schedule (a second training stage; "
                        "same architecture flags, but --proprio-history may be added over a "
                        "base without one: its new parameters start fresh)")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads per process")
    return p.parse_args(argv)


# Flags that only Bi3D Diffuser Actor has (diffusion and its point-token vision), and the
# ones only the voxel policies have.
BI3D_ONLY = ("objective", "prediction", "backbone", "scene_bounds", "context_tokens",
             "sampler_steps", "proprio_history", "scene_tokens_in_loop", "language_film",
             "scene_position_embedding", "heatmap_loss", "heatmap_sigma",
             "heatmap_anchors", "heatmap_anchor_radius", "anchor_residual",
             "anchor_teacher_forcing", "anchor_teacher_noise")
PERACT_ONLY = ("voxel_bounds",)


def config_from_args(args: argparse.Namespace) -> PolicyConfig | PerActConfig:
    peract = args.policy != "bi3d"
    if peract:
        given = [f"--{a.replace('_', '-')}" for a in BI3D_ONLY if getattr(args, a) is not None]
        if given:
            raise SystemExit(f"bi3d_train: {', '.join(given)} apply to --policy bi3d only")
    else:
        given = [f"--{a.replace('_', '-')}" for a in PERACT_ONLY if getattr(args, a) is not None]
        if given:
            raise SystemExit(f"bi3d_train: {', '.join(given)} apply to --policy peract and "
                             "peract2 only")
    if args.config:
        cfg_dict = json.loads(Path(args.config).read_text())
    elif peract:
        cfg_dict = peract_preset(args.preset, 2 if args.policy == "peract2" else 1).to_dict()
    else:
        cfg_dict = preset(args.preset).to_dict()
    if args.single_arm:
        cfg_dict["single_arm"] = args.single_arm
    tr = cfg_dict["training"]
    for arg, key in (
        ("iterations", "iterations"),
        ("batch_size", "batch_size"),
        ("lr", "lr"),
        ("checkpoint_every", "checkpoint_every"),
        ("keep_every", "keep_every"),
        ("seed", "seed"),
    ):
        if getattr(args, arg) is not None:
            tr[key] = getattr(args, arg)
    if args.warmup is not None:
        tr["warmup_iterations"] = args.warmup
    if args.se3_translation is not None:
        tr["se3_translation"] = list(args.se3_translation)
    if args.se3_yaw is not None:
        tr["se3_yaw_deg"] = args.se3_yaw
    if args.sampling:
        tr["sampling"] = args.sampling
    if args.counterfactual_instructions or args.counterfactual_tasks:
        tr["counterfactual_instructions"] = True
    if args.counterfactual_tasks:
        tr["counterfactual_tasks"] = list(args.counterfactual_tasks)
    if args.heatmap_loss is not None:
        tr["heatmap_loss_weight"] = args.heatmap_loss
    if args.heatmap_sigma is not None:
        tr["heatmap_sigma"] = args.heatmap_sigma
    if args.lr_schedule:
        tr["lr_schedule"] = args.lr_schedule
    if args.language:
        cfg_dict["language"]["backend"] = args.language
    if args.cameras:
        cfg_dict["vision"]["cameras"] = list(args.cameras)
    if peract:
        if args.voxel_bounds is not None:
            cfg_dict["voxel"]["bounds"] = list(args.voxel_bounds)
        cfg = PerActConfig.from_dict(cfg_dict)
        if cfg.policy_name != args.policy:
            raise SystemExit(f"bi3d_train: the config builds {cfg.policy_name} "
                             f"(num_arms={cfg.num_arms}), not --policy {args.policy}")
        return cfg
    di = cfg_dict["diffusion"]
    if args.objective == "flow":
        di.update(objective="flow", sampler="flow")
    elif args.objective == "ddpm":
        di.update(objective="ddpm", sampler="ddim" if di["sampler"] == "flow" else di["sampler"])
    if args.prediction:
        di["prediction"] = args.prediction
    if args.sampler_steps is not None:
        di["sampler_steps"] = args.sampler_steps
    if args.scene_bounds is not None:
        cfg_dict["vision"]["scene_bounds"] = list(args.scene_bounds)
    if args.context_tokens is not None:
        cfg_dict["vision"]["context_tokens"] = args.context_tokens
    if args.proprio_history is not None:
        cfg_dict["denoiser"]["proprio_history"] = args.proprio_history
    if args.scene_tokens_in_loop is not None:
        cfg_dict["denoiser"]["scene_tokens_in_loop"] = args.scene_tokens_in_loop
    if args.backbone:
        cfg_dict["vision"]["backbone"] = args.backbone
    if args.language_film:
        cfg_dict["vision"]["language_film"] = True
    if args.scene_position_embedding:
        cfg_dict["denoiser"]["scene_position_embedding"] = True
    if args.heatmap_anchors:
        cfg_dict["denoiser"]["heatmap_anchors"] = True
    if args.heatmap_anchor_radius is not None:
        cfg_dict["denoiser"]["heatmap_anchor_radius"] = args.heatmap_anchor_radius
    if args.anchor_residual:
        cfg_dict["denoiser"]["anchor_residual"] = True
    for name in ("anchor_teacher_forcing", "anchor_teacher_noise"):
        if getattr(args, name) is not None:
            tr[name] = getattr(args, name)
    return PolicyConfig.from_dict(cfg_dict)
