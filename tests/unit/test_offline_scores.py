import numpy as np
import pytest

from bi3d.eval.offline import markdown_scores, score_keypose, summarize_scores
from bi3d.types import BimanualKeyposeData, Pose

Z90 = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
ID = np.array([0.0, 0.0, 0.0, 1.0])


def _kp(left, right, q_left=ID, opened=(True, True)):
    return BimanualKeyposeData((Pose(left, q_left), Pose(right, ID)), opened, (False, False))


def test_errors_per_arm_and_threshold_success():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    pred = _kp([0.53, 0.2, 1.04], [0.5, -0.2, 1.0], q_left=Z90, opened=(True, False))
    s = score_keypose("lift_tray", pred, target)
    np.testing.assert_allclose(s.position_error, [0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(s.rotation_error_deg, [90.0, 0.0], atol=1e-6)
    assert s.gripper_correct.tolist() == [True, False]
    far = score_keypose("push_box", _kp([0.7, 0.2, 1.0], [0.5, -0.2, 1.0]), target)
    summary = summarize_scores([s, far], threshold=0.051)
    assert summary["overall"]["within_threshold"] == pytest.approx(0.75)
    assert summary["overall"]["both_arms_within_threshold"] == pytest.approx(0.5)
    assert summary["tasks"]["push_box"]["gripper_accuracy"] == 1.0
    assert "| **overall** | 2 | 75% | 50% |" in markdown_scores(summary, "t")


def test_single_arm_scores_only_that_arm():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    pred = _kp([0.5, 0.2, 1.0], [9.0, 9.0, 9.0])
    assert score_keypose("t", pred, target, arms=(0,)).position_error.tolist() == [0.0]


def test_empty_scores_are_an_error():
    with pytest.raises(ValueError, match="no keyposes"):
        summarize_scores([])
