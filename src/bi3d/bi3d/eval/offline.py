"""Offline keypose accuracy: predicted keyposes scored against recorded ones.

Per arm and keypose: position error (m), rotation error (deg, geodesic), gripper state
right or wrong; a keypose arm counts as a success when its translation is within
``threshold`` of the ground truth (the VLMbench-style criterion). Reported per task and
overall, and per task and keypose step: the step a policy misses (e.g. the first, where it
must pick the object the instruction names) is where to look.

The voxel criterion of the VLMbench re-implementation of PerAct: a keypose arm is right
when its translation is within ``voxel_threshold`` voxels of the demonstration (5.2 at
100³). The voxels are those of a ``grid``³ grid over an action volume (``voxel_edges``:
the volume's extent / grid per axis), so the metric means the same for a policy with any
grid, or none: at 100³ over the 1 m cube, 5.2 voxels are 5.2 cm.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from bi3d.geometry import quaternion_angle
from bi3d.types import BimanualKeyposeData

ARM_NAMES = ("left", "right")


@dataclass
class KeyposeScore:
    task: str
    position_error: np.ndarray  # (A,) m
    rotation_error_deg: np.ndarray  # (A,)
    gripper_correct: np.ndarray  # (A,) bool
    voxel_error: np.ndarray | None = None  # (A,) translation error in voxels, if scored
    step: int | None = None  # the keypose's step in its episode, if known
    arms: tuple[int, ...] = (0, 1)  # the arm index of each entry above


def voxel_edges(volume: tuple[float, ...], grid: int = 100) -> np.ndarray:
    """(3,) edge lengths (m) of the voxels of a ``grid``³ grid over ``volume`` (xyz min,
    then max)."""
    v = np.asarray(volume, dtype=np.float64)
    if v.shape != (6,) or np.any(v[3:] <= v[:3]) or grid < 1:
        raise ValueError(f"volume {volume} needs (xmin, ymin, zmin, xmax, ymax, zmax) with "
                         f"min < max, grid >= 1 (got {grid})")
    return (v[3:] - v[:3]) / grid


def score_keypose(task: str, predicted: BimanualKeyposeData, target: BimanualKeyposeData,
                  arms: tuple[int, ...] = (0, 1),
                  voxel_size: np.ndarray | None = None, step: int | None = None) -> KeyposeScore:
    """Errors of the arms in ``arms`` (both by default; (0,) for a left-only policy);
    with ``voxel_size`` (3,) m (``voxel_edges``) also the translation error in voxels.
    ``step`` (the keypose's step in its episode) files the score under its step too."""
    delta = np.array([predicted.poses[a].position - target.poses[a].position for a in arms])
    pos = np.linalg.norm(delta, axis=-1)
    vox = None if voxel_size is None else np.linalg.norm(delta / voxel_size, axis=-1)
    rot = np.degrees([float(quaternion_angle(predicted.poses[a].orientation_xyzw,
                                             target.poses[a].orientation_xyzw)) for a in arms])
    grip = np.array([predicted.gripper_open[a] == target.gripper_open[a] for a in arms])
    return KeyposeScore(task, pos, np.asarray(rot), grip, vox, step, tuple(arms))


def _median_by_arm(scores: list[KeyposeScore]) -> dict[str, float | None]:
    """Median position error (m) of each arm: which hand a miss comes from (None for an
    arm no score has, as for a one-arm policy)."""
    out: dict[str, float | None] = {}
    for arm, name in enumerate(ARM_NAMES):
        errors = [s.position_error[s.arms.index(arm)] for s in scores if arm in s.arms]
        out[name] = float(np.median(errors)) if errors else None
    return out


def _stats(scores: list[KeyposeScore], threshold: float,
           voxel_threshold: float | None = None) -> dict:
    pos = np.concatenate([s.position_error for s in scores])
    rot = np.concatenate([s.rotation_error_deg for s in scores])
    grip = np.concatenate([s.gripper_correct for s in scores])
    both = np.array([bool(np.all(s.position_error <= threshold)) for s in scores])
    out = {
        "keyposes": len(scores),
        "position_error_mean_m": float(pos.mean()),
        "position_error_median_m": float(np.median(pos)),
        "within_threshold": float(np.mean(pos <= threshold)),
        "both_arms_within_threshold": float(both.mean()),
        "rotation_error_mean_deg": float(rot.mean()),
        "rotation_error_median_deg": float(np.median(rot)),
        "within_threshold_and_15deg": float(np.mean((pos <= threshold) & (rot <= 15.0))),
        "gripper_accuracy": float(grip.mean()),
        "position_error_median_m_by_arm": _median_by_arm(scores),
    }
    if voxel_threshold is not None:
        vox = np.concatenate([s.voxel_error for s in scores])
        out["within_voxels"] = float(np.mean(vox <= voxel_threshold))
        out["both_arms_within_voxels"] = float(np.mean(
            [bool(np.all(s.voxel_error <= voxel_threshold)) for s in scores]))
    return out


def summarize_scores(scores: list[KeyposeScore], threshold: float = 0.05,
                     voxel_threshold: float | None = None) -> dict:
    """``{"threshold_m", "overall": {...}, "tasks": {task: {...}}}``, and where scores know
    their step, ``"steps": {task: {step: {...}}}``; with ``voxel_threshold`` (voxels; every
    score needs its ``voxel_error``) also ``"voxel_threshold"`` and each group's
    ``within_voxels`` / ``both_arms_within_voxels``."""
    if not scores:
        raise ValueError("no keyposes to score")
    if voxel_threshold is not None and any(s.voxel_error is None for s in scores):
        raise ValueError("voxel_threshold needs keyposes scored with a voxel_size")
    by_task: dict[str, list[KeyposeScore]] = defaultdict(list)
    for s in scores:
        by_task[s.task].append(s)
    summary = {
        "threshold_m": threshold,
        "overall": _stats(scores, threshold, voxel_threshold),
        "tasks": {t: _stats(v, threshold, voxel_threshold) for t, v in sorted(by_task.items())},
    }
    by_step: dict[str, dict[int, list[KeyposeScore]]] = defaultdict(lambda: defaultdict(list))
    for s in scores:
        if s.step is not None:
            by_step[s.task][s.step].append(s)
    if by_step:
        summary["steps"] = {
            t: {str(k): _stats(v, threshold, voxel_threshold) for k, v in sorted(steps.items())}
            for t, steps in sorted(by_step.items())
        }
    if voxel_threshold is not None:
        summary["voxel_threshold"] = voxel_threshold
    return summary


def _cm(metres: float | None) -> str:
    return "-" if metres is None else f"{100 * metres:.1f}"


def markdown_scores(summary: dict, title: str) -> str:
    th = summary["threshold_m"]
    vt = summary.get("voxel_threshold")
    vox_head = "" if vt is None else f" within {vt:g} voxels | both arms within {vt:g} voxels |"
    lines = [f"## {title}", "",
             f"| task | keyposes | within {th * 100:.0f} cm | both arms within | "
             "pos err median (cm) | rot err median (deg) | gripper acc |" + vox_head,
             "|---|---:|---:|---:|---:|---:|---:|" + ("" if vt is None else "---:|---:|")]
    rows = [*summary["tasks"].items(), ("**overall**", summary["overall"])]
    for task, s in rows:
        vox = ("" if vt is None else f" {100 * s['within_voxels']:.0f}% | "
               f"{100 * s['both_arms_within_voxels']:.0f}% |")
        lines.append(
            f"| {task} | {s['keyposes']} | {100 * s['within_threshold']:.0f}% | "
            f"{100 * s['both_arms_within_threshold']:.0f}% | "
            f"{100 * s['position_error_median_m']:.1f} | {s['rotation_error_median_deg']:.1f} | "
            f"{100 * s['gripper_accuracy']:.0f}% |" + vox)
    if "steps" in summary:
        lines += ["", "By keypose step (step k answers the episode's k-th observation):", "",
                  f"| task | step | keyposes | within {th * 100:.0f} cm | both arms within | "
                  "pos err median (cm) | left median (cm) | right median (cm) |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for task, steps in summary["steps"].items():
            for step, s in steps.items():
                by_arm = [_cm(s["position_error_median_m_by_arm"][name]) for name in ARM_NAMES]
                lines.append(
                    f"| {task} | {step} | {s['keyposes']} | {100 * s['within_threshold']:.0f}% | "
                    f"{100 * s['both_arms_within_threshold']:.0f}% | "
                    f"{100 * s['position_error_median_m']:.1f} | {by_arm[0]} | {by_arm[1]} |")
    return "\n".join(lines) + "\n"
