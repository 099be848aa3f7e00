import json

import pytest

from bi3d.codes import EpisodeState, Failure, PlanStatusCode, Stage
from bi3d.eval.closed_loop import EpisodeResult, StageTimes
from bi3d.eval.report import markdown_table, summarize, write_report

SUCCESS, STEP_LIMIT, ERROR = EpisodeState.SUCCESS, EpisodeState.STEP_LIMIT, EpisodeState.ERROR
NO_PATH = Failure(Stage.PLANNER, PlanStatusCode.NO_PATH, "planner failed at step 1: no path")


def _results():
    return [
        EpisodeResult("lift_tray", 0, 1, True, 3, SUCCESS, times=StageTimes(1, 2, 3, 4)),
        EpisodeResult("lift_tray", 0, 2, False, 25, STEP_LIMIT, times=StageTimes(3, 2, 1, 0)),
        EpisodeResult("push_box", 0, 1, True, 2, SUCCESS),
    ]


def test_summary_counts_success_per_task_and_averages_over_tasks():
    s = summarize(_results())
    assert s["tasks"]["lift_tray"]["success_rate"] == 0.5
    assert s["tasks"]["lift_tray"]["seconds_per_episode"]["render"] == 2.0
    assert s["tasks"]["lift_tray"]["failures"] == {2: "STEP_LIMIT"}
    assert s["average_success_rate"] == 0.75


def test_failures_are_counted_by_stage_and_code_name():
    results = [*_results(), EpisodeResult("push_box", 0, 2, False, 1, ERROR, NO_PATH),
               EpisodeResult("push_box", 0, 3, False, 1, ERROR, NO_PATH)]
    s = summarize(results)
    assert s["tasks"]["push_box"]["failures"] == {2: "planner:NO_PATH", 3: "planner:NO_PATH"}
    assert s["tasks"]["push_box"]["failure_counts"] == {"planner:NO_PATH": 2}
    assert s["tasks"]["lift_tray"]["failure_counts"] == {"STEP_LIMIT": 1}
    md = markdown_table(s, "t")
    assert md.splitlines()[-2].endswith("| planner:NO_PATH 2 |")
    assert len({line.count("|") for line in md.splitlines() if line.startswith("|")}) == 1


def test_result_refuses_a_state_that_is_no_episode_state():
    with pytest.raises(ValueError):
        EpisodeResult("push_box", 0, 1, True, 2, "SUCCESS")


def test_report_files_are_written(tmp_path):
    write_report(_results(), tmp_path, "test eval", command="bi3d_evaluate --episodes 2")
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summary"]["episodes"] == 3
    assert [e["state"] for e in data["episodes"]] == ["SUCCESS", "STEP_LIMIT", "SUCCESS"]
    md = (tmp_path / "results.md").read_text()
    assert "| lift_tray | 50% | 2 |" in md and "bi3d_evaluate --episodes 2" in md
    assert (tmp_path / "success.png").stat().st_size > 1000


def test_json_names_the_failure_and_reads_back(tmp_path):
    failed = EpisodeResult("push_box", 0, 2, False, 1, ERROR, NO_PATH)
    write_report([failed], tmp_path, "test eval")
    episode = json.loads((tmp_path / "results.json").read_text())["episodes"][0]
    assert episode["state"] == "ERROR"
    assert episode["failure"] == {"stage": "planner", "code": "NO_PATH",
                                  "text": "planner failed at step 1: no path"}
    assert Failure.from_dict(episode["failure"]) == NO_PATH
