"""bi3d_ablation: the spec is validated, every row trains with the same budget, the table."""

import json
import sys
from pathlib import Path

import pytest

from bi3d.eval.ablation import AblationSpec, table_markdown, train_command

ROOT = Path(__file__).resolve().parents[2]


def _spec(**over):
    d = {"tasks": ["lift_ball", "push_box"], "iterations": 10, "episodes": 2,
         "base_args": ["--preset", "cpu", "--se3-yaw", "45"],
         "rows": [{"name": "ref", "slug": "ref"},
                  {"name": "no yaw", "slug": "no_yaw", "args": ["--se3-yaw", "0"]}]}
    d.update(over)
    return d


def test_shipped_specs_are_valid():
    for f in sorted((ROOT / "config" / "ablations").glob("*.json")):
        spec = AblationSpec.from_dict(json.loads(f.read_text()))
        assert spec.rows[0].args == (), f"{f.name}: the first row is the unchanged reference"


def test_a_slug_shared_by_shipped_specs_trains_the_same_way_in_each():
    """Specs share --out and so rows (the scaling curve's 100-demo point is an ablation
    row, its 10-demo point the 10-demo spec's reference): a shared slug must be the same
    run and evaluation in each, or the second spec retrains it or is refused."""
    by_slug: dict[tuple[int, str], list[tuple[str, tuple]]] = {}
    for f in sorted((ROOT / "config" / "ablations").glob("*.json")):
        spec = AblationSpec.from_dict(json.loads(f.read_text()))
        for row in spec.rows:  # the iteration budget names the folder the specs write to
            by_slug.setdefault((spec.iterations, row.slug), []).append(
                (f.name, (spec.benchmark, spec.episodes, spec.train_args(row))))
    for (_, slug), uses in by_slug.items():
        assert all(run == uses[0][1] for _, run in uses), f"{slug}: {uses}"
    shared = {slug: [name for name, _ in uses] for (_, slug), uses in by_slug.items()}
    assert shared["no_se3_grounded"] == ["bi3d_4task.json", "bi3d_4task_scaling.json"]
    assert shared["grounded_demos10"] == ["bi3d_4task_demos10.json", "bi3d_4task_scaling.json"]


def test_every_row_gets_the_same_data_tasks_and_budget_then_its_own_flags(tmp_path):
    spec = AblationSpec.from_dict(_spec())
    cmd = train_command(spec, spec.rows[1], [tmp_path / "bags"], tmp_path / "run")
    assert cmd[:3] == [sys.executable, "-m", "bi3d.policy.train"]
    assert cmd[cmd.index("--tasks") + 1:cmd.index("--iterations")] == ["lift_ball", "push_box"]
    assert cmd[cmd.index("--iterations") + 1] == "10" and "--resume" in cmd
    # The row's flag comes after the base one, so argparse keeps the row's value.
    assert cmd[-2:] == ["--se3-yaw", "0"] and cmd.index("45") < len(cmd) - 1


@pytest.mark.parametrize(("over", "message"), [
    ({"rows": []}, "no rows"),
    ({"tasks": ["no_such_task"]}, "not in benchmark"),
    ({"benchmark": "nope"}, "unknown"),
    ({"colour": 1}, "unknown spec keys"),
    ({"iterations": 0}, ">= 1"),
    ({"rows": [{"name": "a", "slug": "A b"}]}, "slug"),
    ({"rows": [{"name": "a", "slug": "a"}, {"name": "b", "slug": "a"}]}, "unique"),
    ({"rows": [{"name": "a", "slug": "a", "args": ["--iterations", "99"]}]}, "runner sets"),
    ({"base_args": ["--tasks=lift_ball"]}, "runner sets"),
])
def test_bad_specs_say_what_is_wrong(over, message):
    with pytest.raises(ValueError, match=message):
        AblationSpec.from_dict(_spec(**over))


def test_table_compares_every_row_with_the_first():
    spec = AblationSpec.from_dict(_spec())

    def summary(a, b):
        return {"average_success_rate": (a + b) / 2,
                "tasks": {"lift_ball": {"success_rate": a}, "push_box": {"success_rate": b}}}

    text = table_markdown(spec, [(spec.rows[0], summary(0.5, 0.0), {"train_seconds": 61.2}),
                                 (spec.rows[1], summary(0.0, 0.0), {})], "cmd")
    assert "| ref | **25.0%** | +0.0 | 50% | 0% | 61 | `(none)` |" in text
    assert "| no yaw | **0.0%** | -25.0 | 0% | 0% | - | `--se3-yaw 0` |" in text


def test_rows_with_a_report_and_training_summary_are_not_trained_again(tmp_path, monkeypatch):
    """A committed row outlives its run folder: the table is rebuilt from the reports alone."""
    from bi3d.eval import ablation

    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(_spec()))
    spec = AblationSpec.from_dict(_spec())
    out = tmp_path / "out"
    for slug, rate in (("ref", 0.5), ("no_yaw", 0.0)):
        (out / slug).mkdir(parents=True)
        (out / slug / "results.json").write_text(json.dumps({"summary": {
            "average_success_rate": rate,
            "tasks": {"lift_ball": {"success_rate": rate}, "push_box": {"success_rate": rate}}}}))
        row = next(r for r in spec.rows if r.slug == slug)
        assert not ablation.row_done(spec, row, out / slug)
        (out / slug / ablation.TRAINING_SUMMARY).write_text(json.dumps(
            {"iterations": 10, "train_seconds": 12.0, "train_args": spec.train_args(row)}))
        assert ablation.row_done(spec, row, out / slug)

    def no_training(*args, **kwargs):
        raise AssertionError("a done row was trained again")

    monkeypatch.setattr(ablation.subprocess, "run", no_training)
    assert ablation.main(["--spec", str(spec_file), "--bags", str(tmp_path / "none"),
                          "--runs", str(tmp_path / "runs"), "--out", str(out)]) == 0
    table = (out / "spec.md").read_text()  # named after the spec: specs may share --out
    assert "| no yaw | **0.0%** | -50.0 | 0% | 0% | 12 |" in table
    assert (out / "spec.png").is_file()

    # A second spec in the same folder reuses a slug only if it was trained the same way.
    other = _spec(iterations=20)
    spec_file.write_text(json.dumps(other))
    assert ablation.main(["--spec", str(spec_file), "--bags", str(tmp_path / "none"),
                          "--runs", str(tmp_path / "runs"), "--out", str(out)]) == 2


def test_a_curve_spec_gives_every_row_an_x(tmp_path):
    from bi3d.eval import ablation

    rows = [{"name": "100 demos", "slug": "ref", "x": 100},
            {"name": "10 demos", "slug": "d10", "x": 10, "args": ["--demos-per-task", "10"]}]
    spec = AblationSpec.from_dict(_spec(rows=rows, x_label="demos per task"))
    assert [r.x for r in spec.rows] == [100.0, 10.0]
    with pytest.raises(ValueError, match="exactly when"):
        AblationSpec.from_dict(_spec(rows=[{"name": "a", "slug": "a", "x": 1}]))

    def summary(a):
        return {"average_success_rate": a,
                "tasks": {"lift_ball": {"success_rate": a}, "push_box": {"success_rate": a}}}

    done = [(spec.rows[0], summary(0.5), {}), (spec.rows[1], summary(0.1), {})]
    assert "## Success against demos per task" in table_markdown(spec, done, "cmd")
    ablation.save_curve(spec, done, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_offline_columns_appear_when_every_row_has_offline_scores():
    spec = AblationSpec.from_dict(_spec())
    s = {"average_success_rate": 0.0,
         "tasks": {"lift_ball": {"success_rate": 0.0}, "push_box": {"success_rate": 0.0}}}
    off = {"offline": {"within_threshold": 0.42, "position_error_median_m": 0.061}}
    both = table_markdown(spec, [(spec.rows[0], s, off), (spec.rows[1], s, off)], "cmd")
    assert "offline within 5 cm" in both and "| 42% | 6.1 |" in both
    one = table_markdown(spec, [(spec.rows[0], s, off), (spec.rows[1], s, {})], "cmd")
    assert "offline" not in one  # not a column with holes


def test_train_threads_set_how_a_row_computes_not_which_row_it_is(tmp_path):
    from bi3d.eval import ablation

    spec = AblationSpec.from_dict(_spec())
    row = spec.rows[1]
    cmd = ablation.train_command(spec, row, [tmp_path], tmp_path / "run", threads=2)
    assert cmd[-2:] == ["--threads", "2"]  # last: it wins over the spec's base_args
    assert ablation.train_command(spec, row, [tmp_path], tmp_path / "run")[-1] != "2"
    assert ablation.without_runtime_flags(["--a", "--threads", "1", "--b"]) == ["--a", "--b"]
    report = tmp_path / row.slug
    report.mkdir()
    (report / "results.json").write_text("{}")
    # A row trained on 2 threads is the same row; one trained with other flags is not.
    (report / ablation.TRAINING_SUMMARY).write_text(json.dumps(
        {"iterations": 10, "train_args": [*spec.train_args(row), "--threads", "2"],
         "train_threads": 2}))
    assert ablation.row_done(spec, row, report)
    (report / ablation.TRAINING_SUMMARY).write_text(json.dumps(
        {"iterations": 10, "train_args": [*spec.train_args(row), "--se3-yaw", "10"]}))
    with pytest.raises(ValueError, match="another slug"):
        ablation.row_done(spec, row, report)


def test_offline_scores_are_of_the_specs_tasks_and_their_bags_are_checked_first(
        tmp_path, monkeypatch, capsys):
    """A folder of every task's evaluation demos scores only the spec's tasks; one with none
    of them is refused before an hour of training, not after it."""
    from bi3d.data.bags import BagWriter
    from bi3d.eval import ablation, offline_cli

    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(_spec()))
    with BagWriter(tmp_path / "eval" / "sweep", {"task": "sweep_to_dustpan", "seed": "1"}):
        pass

    def no_training(*args, **kwargs):
        raise AssertionError("trained with no offline bags of its tasks")

    monkeypatch.setattr(ablation.subprocess, "run", no_training)
    assert ablation.main(["--spec", str(spec_file), "--bags", str(tmp_path / "train"),
                          "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
                          "--offline-bags", str(tmp_path / "eval")]) == 2
    assert "--offline-bags: no bags of tasks ['lift_ball', 'push_box']" in capsys.readouterr().err
    # One of the two tasks is not enough: the offline column would average other tasks.
    with BagWriter(tmp_path / "eval" / "ball", {"task": "lift_ball", "seed": "1"}):
        pass
    assert ablation.main(["--spec", str(spec_file), "--bags", str(tmp_path / "train"),
                          "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
                          "--offline-bags", str(tmp_path / "eval")]) == 2
    assert "no bags of tasks ['push_box']" in capsys.readouterr().err

    seen = []
    monkeypatch.setattr(offline_cli, "main", lambda argv: seen.append(argv) or 0)
    spec = AblationSpec.from_dict(_spec())
    ablation.score_offline(spec, tmp_path / "run", tmp_path / "out" / "ref", [tmp_path / "eval"])
    argv = seen[0]
    assert argv[argv.index("--tasks") + 1:argv.index("--out")] == ["lift_ball", "push_box"]
    monkeypatch.setattr(offline_cli, "main", lambda argv: 2)
    with pytest.raises(RuntimeError, match="bi3d_offline_eval failed for ref"):
        ablation.score_offline(spec, tmp_path / "run", tmp_path / "out" / "ref", [])
