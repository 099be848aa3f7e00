"""find_task_bags: a demo folder may hold more tasks than a run is about; the task comes
from each bag's metadata, not its folder name."""

from __future__ import annotations

from pathlib import Path

import pytest

from bi3d.data.bags import BagWriter, find_bags, find_task_bags


def _bag(path: Path, task: str) -> Path:
    with BagWriter(path, {"task": task, "seed": "0"}):
        pass
    return path


def test_only_the_named_tasks_bags_in_find_bags_order(tmp_path):
    a = _bag(tmp_path / "demos" / "a", "lift_ball")
    b = _bag(tmp_path / "demos" / "b", "push_box")
    # Named after another task: the metadata, not the name, says which task a bag is.
    c = _bag(tmp_path / "demos" / "lift_ball_c", "sweep_to_dustpan")
    assert find_bags([tmp_path / "demos"]) == [a, b, c]
    assert find_task_bags([tmp_path / "demos"], ["push_box", "lift_ball"]) == [a, b]
    assert find_task_bags([c], ["sweep_to_dustpan"]) == [c]  # a bag itself, as find_bags


def test_no_bag_of_the_tasks_is_an_error_that_names_them(tmp_path):
    _bag(tmp_path / "a", "lift_ball")
    with pytest.raises(FileNotFoundError, match=r"\['push_box'\]"):
        find_task_bags([tmp_path], ["push_box"])
