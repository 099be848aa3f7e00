"""``bi3d_compare``: policies side by side, per task, from reports the other tools wrote.

Each ``--model LABEL`` takes the next ``--closed-loop DIR`` (a ``bi3d_benchmark --out``
folder, its ``results.json``), and optionally the next ``--offline DIR`` (``bi3d_offline_eval
--out``, its ``offline.json``) and ``--curve DIR`` (``bi3d_learning_curve --out``, its
``learning_curve.json``), in the order given. Nothing is measured here: the table and the
pictures only put measured reports next to each other, and every cell says which.

    bi3d_compare --model "Bi3D Diffuser Actor" --closed-loop docs/results/bi3d_peract2/eval \\
        --model "PerAct²" --closed-loop docs/results/peract2_baseline/eval \\
        --dataset-samples 9426 --out docs/results/peract2_vs_bi3d

Writes ``comparison.md``, ``success_by_task.png`` and, with curves, ``learning_curves.png``
(average closed-loop success against training epochs when ``--dataset-samples`` says how
many samples an epoch has, else against training samples seen).

Where two reports ran the same episodes (task, variation, seed), ``comparison.md`` also
pairs them, each model against the first: episodes solved by both, by one only, by
neither, and the exact McNemar test's two-sided p-value on the episodes they disagree on.
Paired on the same seeds, a difference of a few points can be told from noise that two
unpaired averages of 325 episodes (about 4 points of standard error) cannot.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

# An episode of the protocol: (task, variation, seed).
EpisodeKey = tuple[str, int, int]


@dataclass(frozen=True)
class ModelReports:
    """One model's reports: closed-loop summary, offline summary, learning-curve points."""

    label: str
    closed_loop: dict  # results.json "summary": {"tasks": {t: {"success_rate"}}, ...}
    offline: dict | None = None  # offline.json "summary"
    curve: list[dict] | None = None  # learning_curve.json "points"
    # results.json "episodes": success per (task, variation, seed); empty for old reports
    solved: dict[EpisodeKey, bool] = field(default_factory=dict)


def read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no {what} there")
    return json.loads(path.read_text())


def load_model(label: str, closed_loop: Path, offline: Path | None = None,
               curve: Path | None = None) -> ModelReports:
    """Read one model's reports from the folders its tools wrote."""
    cl = read_json(closed_loop / "results.json", "bi3d_benchmark report (results.json)")
    off = None if offline is None else read_json(
        offline / "offline.json", "bi3d_offline_eval report (offline.json)")["summary"]
    pts = None if curve is None else read_json(
        curve / "learning_curve.json", "bi3d_learning_curve report (learning_curve.json)"
    )["points"]
    solved = {(e["task"], int(e["variation"]), int(e["seed"])): bool(e["success"])
              for e in cl.get("episodes", [])}
    return ModelReports(label, cl["summary"], off, pts, solved)


@dataclass(frozen=True)
class PairedEpisodes:
    """Two models on the episodes both ran: how many each solved, alone or together."""

    both: int
    first_only: int
    second_only: int
    neither: int

    @property
    def episodes(self) -> int:
        return self.both + self.first_only + self.second_only + self.neither

    @property
    def mcnemar_p(self) -> float:
        """Exact McNemar test: two-sided binomial p of the discordant episodes at 1/2."""
        from scipy.stats import binomtest

        discordant = self.first_only + self.second_only
        return 1.0 if discordant == 0 else float(binomtest(self.first_only, discordant).pvalue)


def paired_episodes(first: ModelReports, second: ModelReports) -> PairedEpisodes | None:
    """The two models on the episodes both reports hold, or None when they share none."""
    common = first.solved.keys() & second.solved.keys()
    if not common:
        return None
    pairs = [(first.solved[k], second.solved[k]) for k in common]
    return PairedEpisodes(both=pairs.count((True, True)), first_only=pairs.count((True, False)),
                          second_only=pairs.count((False, True)),
                          neither=pairs.count((False, False)))


def _p_value(p: float) -> str:
    return f"{p:.3f}" if p >= 1e-3 else f"{p:.1e}"


def paired_markdown(models: list[ModelReports]) -> str:
    """Each model against the first on their common episodes; "" when none pair."""
    rows = []
    for other in models[1:]:
        pair = paired_episodes(models[0], other)
        if pair is not None:
            rows.append(f"| {other.label} | {pair.episodes} | {pair.both} | {pair.first_only} | "
                        f"{pair.second_only} | {pair.neither} | {_p_value(pair.mcnemar_p)} |")
    if not rows:
        return ""
    first = models[0].label
    return "\n".join([
        f"### Per episode, against {first}", "",
        f"| model | common episodes | both solved | {first} only | this only | neither | "
        "McNemar p (exact) |", "|---|---:|---:|---:|---:|---:|---:|", *rows, ""])


def _pct(value: float | None, digits: int = 0) -> str:
    return "-" if value is None else f"{100 * value:.{digits}f}%"


def comparison_markdown(models: list[ModelReports], title: str, command: str) -> str:
    """Per task: every model's closed-loop success; where given its offline share of
    keyposes with both arms within the voxel threshold and its median position error."""
    tasks = sorted({t for m in models for t in m.closed_loop["tasks"]})
    head = ["task"] + [f"{m.label} closed loop" for m in models]
    offline = [m for m in models if m.offline is not None]
    vt = next((m.offline.get("voxel_threshold") for m in offline), None)
    within = "within threshold" if vt is None else f"≤ {vt:g} vox"
    for m in offline:
        head += [f"{m.label} offline both arms {within}", f"{m.label} offline median cm"]
    lines = [f"## {title}", "", "| " + " | ".join(head) + " |",
             "|---|" + "---:|" * (len(head) - 1)]

    def offline_cells(stats: dict | None) -> list[str]:
        if stats is None:
            return ["-", "-"]
        both = stats.get("both_arms_within_voxels", stats["both_arms_within_threshold"])
        return [_pct(both),
                f"{100 * stats['position_error_median_m']:.1f}"]

    for task in tasks:
        cells = [_pct(m.closed_loop["tasks"].get(task, {}).get("success_rate")) for m in models]
        for m in offline:
            cells += offline_cells(m.offline["tasks"].get(task))
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    cells = [f"**{_pct(m.closed_loop['average_success_rate'], 1)}**" for m in models]
    for m in offline:
        cells += [f"**{c}**" for c in offline_cells(m.offline["overall"])]
    lines.append("| **average** | " + " | ".join(cells) + " |")
    episodes = ", ".join(f"{m.label} {m.closed_loop['episodes']}" for m in models)
    lines += ["", f"Closed-loop episodes: {episodes}.", ""]
    paired = paired_markdown(models)
    if paired:
        lines += [paired]
    lines += [f"`{command}`", ""]
    return "\n".join(lines)


def curve_x(point: dict, dataset_samples: int | None) -> float:
    """Training epochs at a curve point (samples seen when the epoch size is unknown)."""
    seen = point["iteration"] * point["batch_size"]
    return seen / dataset_samples if dataset_samples else float(seen)


def save_success_bars(models: list[ModelReports], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = [*sorted({t for m in models for t in m.closed_loop["tasks"]}), "average"]
    width = 0.8 / len(models)
    fig, ax = plt.subplots(figsize=(max(7.0, 0.75 * len(tasks)), 4))
    for i, m in enumerate(models):
        rates = [m.closed_loop["tasks"].get(t, {}).get("success_rate", 0.0) for t in tasks[:-1]]
        rates.append(m.closed_loop["average_success_rate"])
        ax.bar(np.arange(len(tasks)) + (i - (len(models) - 1) / 2) * width,
               100 * np.asarray(rates), width, label=m.label)
    ax.set_xticks(np.arange(len(tasks)), tasks, rotation=40, ha="right", fontsize=7)
    ax.set_ylabel("closed-loop success (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_learning_curves(models: list[ModelReports], path: Path,
                         dataset_samples: int | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for m in models:
        if not m.curve:
            continue
        ax.plot([curve_x(p, dataset_samples) for p in m.curve],
                [100 * p["summary"]["average_success_rate"] for p in m.curve], "-o", label=m.label)
    ax.set_xlabel("training epochs" if dataset_samples else "training samples seen")
    ax.set_ylabel("average closed-loop success (%)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pair(values: list[Path] | None, models: list[str], flag: str) -> list[Path | None]:
    """The i-th ``flag`` folder belongs to the i-th model; absent flags pair with none."""
    if not values:
        return [None] * len(models)
    if len(values) != len(models):
        raise ValueError(f"{flag} given {len(values)} times for {len(models)} --model: give it "
                         "once per model, in the same order, or not at all")
    return list(values)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bi3d_compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", action="append", required=True, help="a model's label")
    p.add_argument("--closed-loop", action="append", type=Path, required=True,
                   help="its bi3d_benchmark --out folder")
    p.add_argument("--offline", action="append", type=Path,
                   help="its bi3d_offline_eval --out folder")
    p.add_argument("--curve", action="append", type=Path,
                   help="its bi3d_learning_curve --out folder")
    p.add_argument("--dataset-samples", type=int,
                   help="training samples per epoch (the same demos for every model)")
    p.add_argument("--title", default="side by side")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        closed = _pair(args.closed_loop, args.model, "--closed-loop")
        offline = _pair(args.offline, args.model, "--offline")
        curves = _pair(args.curve, args.model, "--curve")
        models = [load_model(*row) for row in zip(args.model, closed, offline, curves,
                                                  strict=True)]
    except (ValueError, FileNotFoundError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    command = "bi3d_compare " + shlex.join(argv if argv is not None else sys.argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    text = comparison_markdown(models, args.title, command)
    (args.out / "comparison.md").write_text(text)
    save_success_bars(models, args.out / "success_by_task.png")
    if any(m.curve for m in models):
        save_learning_curves(models, args.out / "learning_curves.png", args.dataset_samples)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
