"""Success tables of an evaluation: Markdown, JSON and a bar chart PNG."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path

from bi3d.eval.closed_loop import EpisodeResult
from bi3d.eval.progress import plot_progress, progress_by_task, progress_markdown

STAGES = ("render", "policy", "plan", "execute")


def summarize(results: list[EpisodeResult]) -> dict:
    """Per-task and average success, steps and seconds per stage (mean per episode)."""
    by_task: dict[str, list[EpisodeResult]] = defaultdict(list)
    for r in results:
        by_task[r.task].append(r)
    tasks = {}
    for task, rs in sorted(by_task.items()):
        n = len(rs)
        tasks[task] = {
            "episodes": n,
            "successes": sum(r.success for r in rs),
            "success_rate": sum(r.success for r in rs) / n,
            "mean_steps": sum(r.steps for r in rs) / n,
            "seconds_per_episode": {s: sum(getattr(r.times, s) for r in rs) / n for s in STAGES},
            # seed -> "STEP_LIMIT" or the failure's "stage:CODE" (enum names, not text)
            "failures": {r.seed: r.outcome for r in rs if not r.success},
            "failure_counts": dict(sorted(Counter(r.outcome for r in rs
                                                  if not r.success).items())),
        }
    rates = [t["success_rate"] for t in tasks.values()]
    return {
        "tasks": tasks,
        "average_success_rate": sum(rates) / len(rates) if rates else 0.0,
        "episodes": len(results),
    }


def markdown_table(summary: dict, title: str, published: dict[str, float] | None = None) -> str:
    """The per-task table; ``published`` ({method: average success %}) adds rows below the
    average for reference (measured elsewhere, e.g. in RLBench2, as their captions say)."""
    lines = [f"## {title}", "",
             "| task | success | episodes | mean steps | " + " | ".join(
                 f"{s} s/ep" for s in STAGES) + " | failures |",
             "|---|---:|---:|---:|" + "---:|" * len(STAGES) + "---|"]
    for task, t in summary["tasks"].items():
        secs = " | ".join(f"{t['seconds_per_episode'][s]:.2f}" for s in STAGES)
        lines.append(f"| {task} | {100 * t['success_rate']:.0f}% | {t['episodes']} | "
                     f"{t['mean_steps']:.1f} | {secs} | {_counts(t['failure_counts'])} |")
    lines.append(f"| **average** | **{100 * summary['average_success_rate']:.1f}%** | "
                 f"{summary['episodes']} | | " + " | " * (len(STAGES) - 1) + " | |")
    for method, rate in (published or {}).items():
        lines.append(f"| *{method} (published average)* | *{rate:.1f}%* | | | "
                     + " | " * (len(STAGES) - 1) + " | |")
    return "\n".join(lines) + "\n"


def _counts(counts: dict[str, int]) -> str:
    """``planner:IK_FAILED 2, STEP_LIMIT 1``; ``-`` without failures."""
    return ", ".join(f"{k} {n}" for k, n in counts.items()) or "-"


def write_report(results: list[EpisodeResult], out_dir: Path | str, title: str,
                 command: str = "", published: dict[str, float] | None = None) -> dict:
    """Write results.json, results.md and success.png into ``out_dir``; returns the summary.
    Where episodes carry a trace, also progress.md and progress.png (``bi3d.eval.progress``).

    ``published`` ({method: average success %}) is drawn as reference lines on the chart and
    listed under the table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results)
    (out / "results.json").write_text(json.dumps(
        {"title": title, "command": command, "summary": summary,
         "published_averages": published or {},
         "episodes": [r.to_dict() for r in results]}, indent=2))
    text = markdown_table(summary, title, published)
    if command:
        text = f"{text}\nProduced by:\n\n```bash\n{command}\n```\n"
    (out / "results.md").write_text(text)
    names = list(summary["tasks"])
    rates = [100 * summary["tasks"][n]["success_rate"] for n in names]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.8 * len(names) + 2), 3.5))
    ax.bar(names, rates, color="tab:blue")
    ax.axhline(100 * summary["average_success_rate"], color="tab:red", linestyle="--",
               label=f"average {100 * summary['average_success_rate']:.1f}%")
    for (method, rate), style in zip((published or {}).items(), (":", "-.", (0, (1, 3))),
                                     strict=False):
        ax.axhline(rate, color="grey", linestyle=style, label=f"{method} {rate:.1f}% (published)")
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%)")
    ax.set_title(title)
    # Beside the axes: inside, the legend hid the bars of the last tasks.
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    plt.setp(ax.get_xticklabels(), rotation=30, ha="right")
    fig.tight_layout()
    fig.savefig(out / "success.png", dpi=120)
    plt.close(fig)
    progress = progress_by_task(results)
    if progress:
        (out / "progress.md").write_text(f"# {title}\n\n{progress_markdown(progress)}")
        plot_progress(progress, out / "progress.png", f"{title}: progress through the expert's "
                      "keyposes")
    return summary
