"""``bi3d_ablation``: an ablation table, each row one training run with one change, all
trained with the same budget on the same demos and tasks and evaluated closed loop on the
same evaluation episodes.

The spec is a JSON file (``config/ablations/*.json``)::

    {"benchmark": "peract2", "tasks": ["lift_ball", "push_box"], "iterations": 1500,
     "episodes": 25, "base_args": ["--preset", "cpu", "--threads", "1"],
     "rows": [{"name": "shipped settings", "slug": "reference", "args": []},
              {"name": "no SE(3) augmentation", "slug": "no_se3",
               "args": ["--se3-translation", "0", "0", "0", "--se3-yaw", "0"]}]}

Each row trains ``bi3d_train --bags BAGS --tasks TASKS --iterations N --out RUNS/<slug>
--resume`` with ``base_args`` and then its own ``args`` (a later flag wins), then runs
``episodes`` evaluation episodes per task in process (as ``bi3d_benchmark``) into
``OUT/<slug>/``. The first row is the reference the others are compared with. Everything
resumes: a finished training or report is reused, an interrupted training goes on from
its last checkpoint, so the command can be rerun until the table is complete. A row is
done when ``OUT/<slug>/`` holds its report and ``training.json`` (the run's iterations,
training seconds and training flags): those are what the table is made of, so a row whose
report is committed is not trained again on a machine whose run cache is gone.

The table and its picture are ``OUT/<spec name>.md`` and ``.png``: bars, or with the spec's
``"x_label"`` and a numeric ``"x"`` per row (> 0) a curve of success against x, e.g. the
data-scaling curve of ``config/ablations/bi3d_4task_scaling.json`` (``--demos-per-task``).
Specs may share ``--out`` and so a row (the scaling curve's 100-demo point is the
ablation's ``no_se3_grounded`` row), but only a row trained with the same flags: a slug whose
``training.json`` holds other flags is refused. Rows sharing ``--out`` must also be given
the same ``--bags``.

    bi3d_ablation --spec config/ablations/bi3d_4task.json \\
        --bags ~/.cache/bi3d/demos/peract2_train --runs ~/.cache/bi3d/ablations/bi3d_4task \\
        --workers 2 --out docs/results/ablation
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

from bi3d.data.bags import find_task_bags
from bi3d.eval.benchmark import BENCHMARKS, Split
from bi3d.policy.interface import load_checkpoint

# Flags the runner sets itself for every row: a row must not change them, or the rows
# would no longer share data, tasks and budget.
RUNNER_FLAGS = ("--bags", "--synthetic", "--tasks", "--iterations", "--out", "--resume")
# Flags that set how a run computes, not what it learns: the runner's --train-threads sets
# it after every other flag, and comparing a row's flags with a finished row's ignores it.
RUNTIME_FLAG = "--threads"
_SLUG = re.compile(r"^[a-z0-9_]+$")


@dataclass(frozen=True)
class AblationRow:
    name: str  # the table's label
    slug: str  # its run and report folder
    args: tuple[str, ...]  # bi3d_train flags after the spec's base_args
    x: float | None = None  # the row's value on a curve's x axis (e.g. demos per task)


@dataclass(frozen=True)
class AblationSpec:
    benchmark: str
    tasks: tuple[str, ...]
    iterations: int
    episodes: int  # evaluation episodes per task
    base_args: tuple[str, ...]
    rows: tuple[AblationRow, ...]
    x_label: str | None = None  # given: every row has an x and the picture is a curve

    def train_args(self, row: AblationRow) -> list[str]:
        """The row's training flags beyond the data and output paths: what makes the row."""
        return ["--tasks", *self.tasks, "--iterations", str(self.iterations),
                *self.base_args, *row.args]

    @classmethod
    def from_dict(cls, d: dict) -> AblationSpec:
        """Validate a spec: known keys, a benchmark's tasks, unique slugs, no runner flag."""
        known = {"benchmark", "tasks", "iterations", "episodes", "base_args", "rows", "x_label"}
        if unknown := set(d) - known:
            raise ValueError(f"unknown spec keys {sorted(unknown)}; valid: {sorted(known)}")
        protocol = BENCHMARKS.get(d.get("benchmark", "peract2"))
        if protocol is None:
            raise ValueError(f"benchmark {d.get('benchmark')!r} unknown: {sorted(BENCHMARKS)}")
        tasks = tuple(d.get("tasks") or protocol.tasks)
        if bad := [t for t in tasks if t not in protocol.tasks]:
            raise ValueError(f"tasks {bad} are not in benchmark {protocol.name!r}")
        rows = []
        for r in d.get("rows", []):
            if set(r) - {"name", "slug", "args", "x"} or not {"name", "slug"} <= set(r):
                raise ValueError(f"row {r}: give name, slug and optionally args and x")
            if not _SLUG.match(r["slug"]):
                raise ValueError(f"row slug {r['slug']!r}: use lower case, digits and _")
            if ("x" in r) != ("x_label" in d):
                raise ValueError(f"row {r['slug']}: give every row an x exactly when the "
                                 "spec has an x_label")
            x = float(r["x"]) if "x" in r else None
            if x is not None and not x > 0:
                raise ValueError(f"row {r['slug']}: x must be > 0 (a log axis), got {x}")
            rows.append(AblationRow(str(r["name"]), r["slug"],
                                    tuple(map(str, r.get("args", []))), x))
        if not rows:
            raise ValueError("the spec has no rows")
        if len({r.slug for r in rows}) != len(rows):
            raise ValueError("row slugs must be unique")
        base = tuple(map(str, d.get("base_args", [])))
        for where, args in [("base_args", base)] + [(r.slug, r.args) for r in rows]:
            if owned := [a for a in args if a.split("=")[0] in RUNNER_FLAGS]:
                raise ValueError(f"{where} sets {owned}: the runner sets these for every row")
        iterations, episodes = int(d.get("iterations", 0)), int(d.get("episodes", 0))
        if iterations < 1 or episodes < 1:
            raise ValueError("iterations and episodes must be >= 1")
        x_label = str(d["x_label"]) if "x_label" in d else None
        return cls(protocol.name, tasks, iterations, episodes, base, tuple(rows), x_label)


def train_command(spec: AblationSpec, row: AblationRow, bags: list[Path],
                  run: Path, threads: int | None = None) -> list[str]:
    """The row's ``bi3d_train`` command line (as ``python -m bi3d.policy.train``);
    ``threads`` given, its ``--threads`` comes last and wins over the spec's."""
    runtime = [RUNTIME_FLAG, str(threads)] if threads is not None else []
    return [sys.executable, "-m", "bi3d.policy.train", "--bags", *map(str, bags),
            "--out", str(run), "--resume", *spec.train_args(row), *runtime]


def without_runtime_flags(args: list[str]) -> list[str]:
    """``args`` less every ``--threads N``: what a run learns from, whatever it ran on."""
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a == RUNTIME_FLAG:
            skip = True
        else:
            out.append(a)
    return out


def trained_iterations(run: Path) -> int:
    """Iterations the run's last checkpoint holds (0 when there is none)."""
    last = run / "checkpoint_last.pt"
    return int(load_checkpoint(last)["extra"]["iteration"]) if last.is_file() else 0


TRAINING_SUMMARY = "training.json"
OFFLINE = "offline"  # the row's offline scores (bi3d_offline_eval), when asked for


def row_done(spec: AblationSpec, row: AblationRow, report: Path) -> bool:
    """The row's closed-loop report and its training summary are both there, and the
    summary's training flags are the row's: two specs may share an output folder (a
    scaling curve reuses one of the ablation's rows), but never a slug for two trainings.
    A summary without flags (written before they were kept) counts as done."""
    summary_file = report / TRAINING_SUMMARY
    if not ((report / "results.json").is_file() and summary_file.is_file()):
        return False
    summary = json.loads(summary_file.read_text())
    if summary.get("iterations") != spec.iterations:
        raise ValueError(f"{report} was trained for {summary.get('iterations')} iterations, "
                         f"this spec gives {spec.iterations}: give the row another slug")
    trained = summary.get("train_args")
    if trained is not None and (without_runtime_flags(trained)
                                != without_runtime_flags(spec.train_args(row))):
        raise ValueError(f"{report} was trained with {shlex.join(trained)}, not with this "
                         f"spec's {shlex.join(spec.train_args(row))}: give the row another slug")
    return True


def save_training_summary(spec: AblationSpec, row: AblationRow, run: Path,
                          report: Path, threads: int | None = None) -> dict:
    """Copy what the table needs of the run's final checkpoint (iterations, training
    seconds) and the row's training flags beside its report, where they outlive the run
    folder; ``threads``, the runner's --train-threads, is kept too (``train_threads``):
    training seconds depend on it."""
    extra = load_checkpoint(run / "checkpoint_last.pt")["extra"]
    summary = {"iterations": int(extra["iteration"]),
               "train_seconds": extra.get("train_seconds"),
               "train_args": spec.train_args(row)}
    if threads is not None:
        summary["train_threads"] = threads
    (report / TRAINING_SUMMARY).write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def score_offline(spec: AblationSpec, run: Path, report: Path, bags: list[Path]) -> None:
    """The run's final checkpoint on the spec's tasks' bags under ``bags``
    (bi3d_offline_eval) into REPORT/offline/."""
    from bi3d.eval import offline_cli

    print(f"[ablation] {report.name}: offline keyposes", flush=True)
    code = offline_cli.main(["--checkpoint", str(run / "checkpoint_last.pt"), "--bags",
                             *map(str, bags), "--tasks", *spec.tasks,
                             "--out", str(report / OFFLINE), "--pictures", "0"])
    if code:
        raise RuntimeError(f"bi3d_offline_eval failed for {report.name} ({code})")


def offline_overall(report: Path) -> dict:
    """``{"offline": overall scores}`` of the row's offline report, or {} without one."""
    f = report / OFFLINE / "offline.json"
    return {"offline": json.loads(f.read_text())["summary"]["overall"]} if f.is_file() else {}


def table_markdown(spec: AblationSpec, rows: list[tuple[AblationRow, dict, dict]],
                   command: str) -> str:
    """``rows``: (row, closed-loop summary, its training summary)."""
    ref = rows[0][1]["average_success_rate"]
    what = "Ablation" if spec.x_label is None else f"Success against {spec.x_label}"
    offline = all("offline" in extra for _, _, extra in rows)
    off_head = " offline within 5 cm | offline median cm |" if offline else ""
    lines = [f"## {what}: {len(spec.tasks)} tasks, {spec.iterations} iterations per row, "
             f"{spec.episodes} evaluation episodes per task", "",
             "| row | average | vs first row | " + " | ".join(spec.tasks)
             + f" |{off_head} training s | changed flags |",
             "|---|---:|---:|" + "---:|" * len(spec.tasks) + "---:|" * (2 * offline)
             + "---:|---|"]
    for row, summary, extra in rows:
        avg = summary["average_success_rate"]
        cells = [f"{100 * summary['tasks'][t]['success_rate']:.0f}%" for t in spec.tasks]
        if offline:
            o = extra["offline"]
            cells += [f"{100 * o['within_threshold']:.0f}%",
                      f"{100 * o['position_error_median_m']:.1f}"]
        seconds = extra.get("train_seconds")
        lines.append(f"| {row.name} | **{100 * avg:.1f}%** | {100 * (avg - ref):+.1f} | "
                     + " | ".join(cells) + f" | {'-' if seconds is None else f'{seconds:.0f}'}"
                     f" | `{shlex.join(row.args) or '(none)'}` |")
    lines += ["", f"Every row: `bi3d_train {shlex.join(spec.base_args)}` plus its flags."]
    if offline:
        lines += ["Offline: each row's final checkpoint on the expert's demos of the "
                  "evaluation episodes (`OUT/<slug>/offline/`), share of arm keyposes within "
                  "5 cm and the median position error."]
    lines += ["", f"`{command}`", ""]
    return "\n".join(lines)


def save_bars(rows: list[tuple[AblationRow, dict, dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Row names are sentences: wrapped, so the figure widens for none of them.
    names = [textwrap.fill(r.name, 44) for r, _, _ in rows][::-1]
    rates = [100 * s["average_success_rate"] for _, s, _ in rows][::-1]
    height = sum(0.2 * (name.count("\n") + 1) + 0.25 for name in names) + 1.0
    fig, ax = plt.subplots(figsize=(9, height))
    bars = ax.barh(names, rates, color=["#888"] * (len(rows) - 1) + ["#2a6"])
    ax.bar_label(bars, labels=[f"{rate:.1f}%" for rate in rates], padding=3, fontsize=8)
    ax.tick_params(axis="y", labelsize=8)
    ax.set_xlabel("average closed-loop success (%)")
    ax.set_xlim(0, 100)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_curve(spec: AblationSpec, rows: list[tuple[AblationRow, dict, dict]],
               path: Path) -> None:
    """Average and per-task closed-loop success against the rows' x (log axis: demo
    counts span an order of magnitude)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ordered = sorted(rows, key=lambda r: r[0].x)
    xs = [r.x for r, _, _ in ordered]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for task in spec.tasks:
        ax.plot(xs, [100 * s["tasks"][task]["success_rate"] for _, s, _ in ordered],
                marker=".", lw=1, alpha=0.6, label=task)
    ax.plot(xs, [100 * s["average_success_rate"] for _, s, _ in ordered], marker="o",
            lw=2.5, color="k", label="average")
    ax.set_xscale("log")
    ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ax.minorticks_off()
    ax.set_xlabel(spec.x_label)
    ax.set_ylabel("closed-loop success (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bi3d_ablation", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spec", type=Path, required=True, help="ablation spec (JSON)")
    p.add_argument("--bags", nargs="+", type=Path, required=True, help="training demo bags")
    p.add_argument("--runs", type=Path, required=True,
                   help="folder for the rows' training runs (outside the work tree)")
    p.add_argument("--out", type=Path, required=True, help="folder for reports and the table")
    p.add_argument("--workers", type=int, default=1, help="evaluation processes")
    p.add_argument("--only", nargs="+", help="run only these slugs (the table shows all done)")
    p.add_argument("--train-threads", type=int, choices=range(1, 65), metavar="N",
                   help="torch threads per training (after the spec's --threads, which it "
                        "overrides; default: the spec's). How a row computes, not what it "
                        "learns: finished rows count whichever it was")
    p.add_argument("--offline-bags", nargs="+", type=Path,
                   help="also score each row's final checkpoint offline on the spec's tasks' "
                        "demo bags among these (bi3d_offline_eval: the expert's demos of the "
                        "evaluation episodes; a folder may hold other tasks' too), "
                        "into OUT/<slug>/offline/: a signal where closed-loop success is "
                        "still near zero")
    args = p.parse_args(argv)
    try:
        spec = AblationSpec.from_dict(json.loads(args.spec.read_text()))
        for row in spec.rows:  # a slug trained differently is refused before any training
            row_done(spec, row, args.out / row.slug)
    except (OSError, ValueError) as err:
        print(f"error: {args.spec}: {err}", file=sys.stderr)
        return 2
    try:  # offline bags lacking a task of the spec are refused before training, not after
        if args.offline_bags:
            find_task_bags(args.offline_bags, spec.tasks)
    except FileNotFoundError as err:
        print(f"error: --offline-bags: {err}", file=sys.stderr)
        return 2
    from bi3d.eval.benchmark_cli import RunConfig, run_benchmark
    from bi3d.eval.parallel import ParallelConfig
    from bi3d.eval.report import write_report

    protocol = BENCHMARKS[spec.benchmark]
    episodes = protocol.episodes(Split.EVAL_SEEN, spec.tasks, spec.episodes)
    command = "bi3d_ablation " + shlex.join(argv if argv is not None else sys.argv[1:])
    threads = str(args.train_threads) if args.train_threads else os.environ.get(
        "OMP_NUM_THREADS", "1")
    env = {**os.environ, "OMP_NUM_THREADS": threads}
    for row in spec.rows:
        if args.only and row.slug not in args.only:
            continue
        run, report = args.runs / row.slug, args.out / row.slug
        if row_done(spec, row, report):
            if ("train_args" not in json.loads((report / TRAINING_SUMMARY).read_text())
                    and trained_iterations(run) >= spec.iterations):
                save_training_summary(spec, row, run, report)  # add the flags it lacks
            if args.offline_bags and not (report / OFFLINE / "offline.json").is_file():
                score_offline(spec, run, report, args.offline_bags)
            continue
        trained_now = trained_iterations(run) < spec.iterations
        if trained_now:
            print(f"[ablation] {row.slug}: training", flush=True)
            done = subprocess.run(
                train_command(spec, row, args.bags, run, args.train_threads), env=env)
            if done.returncode != 0:
                print(f"error: training {row.slug} failed ({done.returncode})", file=sys.stderr)
                return 1
        if trained_now or not (report / "results.json").is_file():  # never an older report
            print(f"[ablation] {row.slug}: {len(episodes)} evaluation episodes", flush=True)
            cfg = RunConfig(str(run / "checkpoint_last.pt"), protocol.keypose_limit)
            results = sorted(run_benchmark(episodes, cfg, ParallelConfig(args.workers)),
                             key=lambda r: (r.task, r.seed))
            write_report(results, report, row.name, command, published=protocol.published)
        save_training_summary(spec, row, run, report,
                              args.train_threads if trained_now else None)
        if args.offline_bags and (trained_now or not (report / OFFLINE / "offline.json").is_file()):
            score_offline(spec, run, report, args.offline_bags)
    done_rows = [(row, json.loads((args.out / row.slug / "results.json").read_text())["summary"],
                  {**json.loads((args.out / row.slug / TRAINING_SUMMARY).read_text()),
                   **offline_overall(args.out / row.slug)})
                 for row in spec.rows if row_done(spec, row, args.out / row.slug)]
    if not done_rows or done_rows[0][0] != spec.rows[0]:
        print("the first (reference) row has no report yet: no table", file=sys.stderr)
        return 0
    text = table_markdown(spec, done_rows, command)
    name = args.spec.stem  # one table and picture per spec: specs may share --out
    (args.out / f"{name}.md").write_text(text)
    if spec.x_label is None:
        save_bars(done_rows, args.out / f"{name}.png")
    else:
        save_curve(spec, done_rows, args.out / f"{name}.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
