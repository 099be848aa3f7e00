"""Offline keypose accuracy: predicted keyposes scored against recorded ones.

Per arm and keypose: position error (m), rotation error (deg, geodesic), gripper state
right or wrong; a keypose arm counts as a success when its translation is within
``threshold`` of the ground truth (the VLMbench-style criterion). Reported per task and
overall.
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


def score_keypose(task: str, predicted: BimanualKeyposeData, target: BimanualKeyposeData,
                  arms: tuple[int, ...] = (0, 1)) -> KeyposeScore:
    """Errors of the arms in ``arms`` (both by default; (0,) for a left-only policy)."""
    pos = np.array([np.linalg.norm(predicted.poses[a].position - target.poses[a].position)
                    for a in arms])
    rot = np.degrees([float(quaternion_angle(predicted.poses[a].orientation_xyzw,
                                             target.poses[a].orientation_xyzw)) for a in arms])
    grip = np.array([predicted.gripper_open[a] == target.gripper_open[a] for a in arms])
    return KeyposeScore(task, pos, np.asarray(rot), grip)


def _stats(scores: list[KeyposeScore], threshold: float) -> dict:
    pos = np.concatenate([s.position_error for s in scores])
    rot = np.concatenate([s.rotation_error_deg for s in scores])
    grip = np.concatenate([s.gripper_correct for s in scores])
    both = np.array([bool(np.all(s.position_error <= threshold)) for s in scores])
    return {
        "keyposes": len(scores),
        "position_error_mean_m": float(pos.mean()),
        "position_error_median_m": float(np.median(pos)),
        "within_threshold": float(np.mean(pos <= threshold)),
        "both_arms_within_threshold": float(both.mean()),
        "rotation_error_mean_deg": float(rot.mean()),
        "rotation_error_median_deg": float(np.median(rot)),
        "within_threshold_and_15deg": float(np.mean((pos <= threshold) & (rot <= 15.0))),
        "gripper_accuracy": float(grip.mean()),
    }


def summarize_scores(scores: list[KeyposeScore], threshold: float = 0.05) -> dict:
    """``{"threshold_m", "overall": {...}, "tasks": {task: {...}}}``."""
    if not scores:
        raise ValueError("no keyposes to score")
    by_task: dict[str, list[KeyposeScore]] = defaultdict(list)
    for s in scores:
        by_task[s.task].append(s)
    return {
        "threshold_m": threshold,
        "overall": _stats(scores, threshold),
        "tasks": {t: _stats(v, threshold) for t, v in sorted(by_task.items())},
    }


def markdown_scores(summary: dict, title: str) -> str:
    th = summary["threshold_m"]
    lines = [f"## {title}", "",
             f"| task | keyposes | within {th * 100:.0f} cm | both arms within | "
             "pos err median (cm) | rot err median (deg) | gripper acc |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    rows = [*summary["tasks"].items(), ("**overall**", summary["overall"])]
    for task, s in rows:
        lines.append(
            f"| {task} | {s['keyposes']} | {100 * s['within_threshold']:.0f}% | "
            f"{100 * s['both_arms_within_threshold']:.0f}% | "
            f"{100 * s['position_error_median_m']:.1f} | {s['rotation_error_median_deg']:.1f} | "
            f"{100 * s['gripper_accuracy']:.0f}% |")
    return "\n".join(lines) + "\n"
