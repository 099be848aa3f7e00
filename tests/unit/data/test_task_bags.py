"""find_task_bags: a demo folder may hold more tasks than a run is about; the task comes
from each bag's metadata, not its folder name, and every task asked for must have a bag."""

from __future__ import annotations

from pathlib import Path

import pytest

from bi3d.data.bags import BagWriter, find_bags, find_task_bags


def _bag(path: Path, task: str | None) -> Path:
    with BagWriter(path, {"seed": "0"} | ({"task": task} if task else {})):
        pass
    return path.resolve()


def test_only_the_named_tasks_bags_in_find_bags_order_each_once(tmp_path):
    a = _bag(tmp_path / "demos" / "a", "lift_ball")
    b = _bag(tmp_path / "demos" / "b", "push_box")
    # Named after another task: the metadata, not the name, says which task a bag is.
    c = _bag(tmp_path / "demos" / "lift_ball_c", "sweep_to_dustpan")
    assert find_bags([tmp_path / "demos"]) == [a, b, c]
    assert find_task_bags([tmp_path / "demos"], ["push_box", "lift_ball"]) == [a, b]
    assert find_task_bags([c], ("sweep_to_dustpan",)) == [c]  # a bag itself, as find_bags
    assert find_task_bags([tmp_path / "demos", b], ["push_box"]) == [b]  # not twice


def test_a_task_without_bags_is_an_error_that_says_what_there_is(tmp_path):
    _bag(tmp_path / "a", "lift_ball")
    _bag(tmp_path / "b", None)  # an old bag without a task in its metadata
    with pytest.raises(FileNotFoundError, match=r"\['push_box'\].*found: \(no task\) x1, "
                                                r"lift_ball x1"):
        find_task_bags([tmp_path], ["lift_ball", "push_box"])  # one of two is not enough
