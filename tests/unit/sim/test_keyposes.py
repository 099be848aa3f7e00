import numpy as np
import pytest

from bi3d.data.keyposes import discover_keyposes


def test_rule_on_synthetic_demo():
    t = 100
    qd = np.zeros((t, 14))
    qd[5:30, 0] = 0.5  # move, stop at 30
    qd[50:80, 9] = 0.5  # move, stop at 80
    g = np.ones((t, 2), dtype=bool)
    g[31:, 0] = False  # left closes right after the stop -> merged into frame 31
    assert discover_keyposes(qd, g) == [31, 80, 99]


def test_resting_while_gripper_moves_adds_no_keypose():
    qd = np.zeros((60, 14))
    g = np.ones((60, 2), dtype=bool)
    g[20:, 1] = False
    assert discover_keyposes(qd, g) == [20, 59]


def test_bad_shapes():
    with pytest.raises(ValueError, match="equal T"):
        discover_keyposes(np.zeros((5, 14)), np.ones((4, 2), dtype=bool))
