import json

from bi3d.eval.closed_loop import EpisodeResult, StageTimes
from bi3d.eval.report import summarize, write_report


def _results():
    return [
        EpisodeResult("lift_tray", 0, 1, True, 3, "SUCCESS", times=StageTimes(1, 2, 3, 4)),
        EpisodeResult("lift_tray", 0, 2, False, 25, "STEP_LIMIT", times=StageTimes(3, 2, 1, 0)),
        EpisodeResult("push_box", 0, 1, True, 2, "SUCCESS"),
    ]


def test_summary_counts_success_per_task_and_averages_over_tasks():
    s = summarize(_results())
    assert s["tasks"]["lift_tray"]["success_rate"] == 0.5
    assert s["tasks"]["lift_tray"]["seconds_per_episode"]["render"] == 2.0
    assert s["tasks"]["lift_tray"]["failures"] == {2: "STEP_LIMIT"}
    assert s["average_success_rate"] == 0.75


def test_report_files_are_written(tmp_path):
    write_report(_results(), tmp_path, "test eval", command="bi3d_evaluate --episodes 2")
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summary"]["episodes"] == 3
    md = (tmp_path / "results.md").read_text()
    assert "| lift_tray | 50% | 2 |" in md and "bi3d_evaluate --episodes 2" in md
    assert (tmp_path / "success.png").stat().st_size > 1000
