"""bi3d.policy.checkpoint_info: the facts scripts/run_stack.sh reads from a checkpoint."""

from __future__ import annotations

import pytest

from bi3d.policy.checkpoint_info import main
from bi3d.policy.peract import PerActPolicy
from bi3d.policy.policy import Bi3DPolicy

from .conftest import PERACT_CAMERAS, TINY_CAMERAS, tiny_config, tiny_peract


def _answer(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out.strip(), err.strip()


def test_prints_the_tasks_image_size_and_cameras_of_a_bi3d_checkpoint(tmp_path, capsys):
    path = str(Bi3DPolicy(tiny_config()).save(tmp_path / "tiny.pt",
                                              extra={"tasks": ["lift_ball", "push_box"]}))
    assert _answer(capsys, "--tasks", path) == (0, "lift_ball push_box", "")
    assert _answer(capsys, "--image-size", path) == (0, "64", "")
    # A ROS string-array value, as `-p cameras:=...` takes it.
    assert _answer(capsys, "--cameras", path) == (0, "[" + ",".join(TINY_CAMERAS) + "]", "")


def test_reads_the_cameras_of_a_peract_checkpoint(tmp_path, capsys):
    path = str(PerActPolicy(tiny_peract()).save(tmp_path / "peract.pt"))
    assert _answer(capsys, "--cameras", path) == (0, "[" + ",".join(PERACT_CAMERAS) + "]", "")


def test_a_checkpoint_without_tasks_or_a_missing_file_is_an_error(tmp_path, capsys):
    path = str(Bi3DPolicy(tiny_config()).save(tmp_path / "tiny.pt"))
    rc, out, err = _answer(capsys, "--tasks", path)
    assert rc == 1 and out == "" and "does not record its training tasks" in err
    rc, out, err = _answer(capsys, "--cameras", str(tmp_path / "missing.pt"))
    assert rc == 1 and out == "" and err.startswith("error:")
