"""bi3d_compare: reports of several models read back, paired per flag, tabulated, drawn."""

import json

import pytest

from bi3d.eval.compare import (
    PairedEpisodes,
    comparison_markdown,
    curve_x,
    load_model,
    main,
    paired_episodes,
)
from bi3d.eval.learning_curve import curve_points


def _closed_loop(path, rates, solved=None):
    """A results.json; ``solved``: {(task, variation, seed): success} for its episodes."""
    path.mkdir(parents=True)
    summary = {"tasks": {t: {"success_rate": r} for t, r in rates.items()},
               "average_success_rate": sum(rates.values()) / len(rates), "episodes": 8}
    episodes = [{"task": t, "variation": v, "seed": s, "success": ok, "steps": 3}
                for (t, v, s), ok in (solved or {}).items()]
    (path / "results.json").write_text(json.dumps({"summary": summary, "episodes": episodes}))
    return path


def _offline(path, both, median_m):
    path.mkdir(parents=True)
    stats = {"both_arms_within_voxels": both, "both_arms_within_threshold": both,
             "position_error_median_m": median_m}
    summary = {"voxel_threshold": 5.2, "overall": stats, "tasks": {"a": stats}}
    (path / "offline.json").write_text(json.dumps({"summary": summary}))
    return path


def _curve(path, batch):
    path.mkdir(parents=True)
    pts = curve_points([(100, {"average_success_rate": 0.1}), (200, {"average_success_rate": 0.3}),
                        (300, {"average_success_rate": 0.4})], {100: batch, 200: batch})
    (path / "learning_curve.json").write_text(json.dumps({"points": pts}))
    return path


def test_curve_points_need_a_kept_checkpoint_and_count_samples():
    pts = curve_points([(100, {}), (300, {})], {100: 8})
    assert pts == [{"iteration": 100, "batch_size": 8, "samples_seen": 800, "summary": {}}]
    assert curve_x(pts[0], 400) == 2.0
    assert curve_x(pts[0], None) == 800.0


def test_table_puts_every_model_per_task_and_the_average(tmp_path):
    a = load_model("A", _closed_loop(tmp_path / "a", {"a": 0.5, "b": 0.0}),
                   _offline(tmp_path / "ao", 0.25, 0.031))
    b = load_model("B", _closed_loop(tmp_path / "b", {"a": 0.0, "b": 1.0}))
    text = comparison_markdown([a, b], "t", "cmd")
    assert "| a | 50% | 0% | 25% | 3.1 |" in text
    assert "| b | 0% | 100% | - | - |" in text  # A has no offline row for b
    assert "| **average** | **25.0%** | **50.0%** | **25%** | **3.1** |" in text
    assert "A offline both arms ≤ 5.2 vox" in text


def test_cli_writes_table_and_pictures(tmp_path):
    out = tmp_path / "out"
    rc = main(["--model", "A", "--closed-loop", str(_closed_loop(tmp_path / "a", {"a": 1.0})),
               "--curve", str(_curve(tmp_path / "ac", 16)),
               "--model", "B", "--closed-loop", str(_closed_loop(tmp_path / "b", {"a": 0.0})),
               "--curve", str(_curve(tmp_path / "bc", 8)),
               "--dataset-samples", "1600", "--out", str(out)])
    assert rc == 0
    assert "| a | 100% | 0% |" in (out / "comparison.md").read_text()
    for name in ("success_by_task.png", "learning_curves.png"):
        assert (out / name).stat().st_size > 1000


@pytest.mark.parametrize("extra", [["--offline", "x"], []])
def test_cli_refuses_unpaired_or_missing_reports(tmp_path, capsys, extra):
    a = _closed_loop(tmp_path / "a", {"a": 1.0})
    argv = ["--model", "A", "--closed-loop", str(a), "--model", "B", "--closed-loop",
            str(tmp_path / "missing"), *extra, "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--offline given 1 times for 2 --model" in err if extra else "missing" in err


def test_episodes_pair_by_task_variation_and_seed_with_an_exact_mcnemar_p(tmp_path):
    first = {("a", 0, s): s < 6 for s in range(10)}  # seeds 0-5 solved
    second = {("a", 0, s): s >= 4 for s in range(10)}  # seeds 4-9 solved
    second[("a", 1, 0)] = True  # an episode only the second ran: not paired
    a = load_model("A", _closed_loop(tmp_path / "a", {"a": 0.6}, first))
    b = load_model("B", _closed_loop(tmp_path / "b", {"a": 0.6}, second))
    pair = paired_episodes(a, b)
    assert pair == PairedEpisodes(both=2, first_only=4, second_only=4, neither=0)
    assert pair.episodes == 10 and pair.mcnemar_p == pytest.approx(1.0)
    # 8 discordant episodes all one way: p = 2 / 2**8.
    lopsided = PairedEpisodes(both=0, first_only=8, second_only=0, neither=2)
    assert lopsided.mcnemar_p == pytest.approx(2 / 256)
    assert PairedEpisodes(3, 0, 0, 1).mcnemar_p == 1.0
    tiny = load_model("T", _closed_loop(tmp_path / "t", {"a": 0.0},
                                        {k: False for k in first}))
    assert "| T | 10 | 0 | 6 | 0 | 4 | 0.031 |" in comparison_markdown([a, tiny], "t", "c")
    text = comparison_markdown([a, b], "t", "cmd")
    assert "### Per episode, against A" in text
    assert "| B | 10 | 2 | 4 | 4 | 0 | 1.000 |" in text


def test_reports_without_common_episodes_are_not_paired(tmp_path):
    a = load_model("A", _closed_loop(tmp_path / "a", {"a": 1.0}, {("a", 0, 1): True}))
    b = load_model("B", _closed_loop(tmp_path / "b", {"a": 1.0}, {("a", 0, 2): True}))
    old = load_model("C", _closed_loop(tmp_path / "c", {"a": 1.0}))  # no episodes recorded
    assert paired_episodes(a, b) is None and paired_episodes(a, old) is None
    assert "Per episode" not in comparison_markdown([a, b, old], "t", "cmd")
