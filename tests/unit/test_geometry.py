import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bi3d import geometry


@pytest.fixture
def quats() -> np.ndarray:
    return Rotation.random(64, random_state=0).as_quat()  # xyzw


def test_quaternion_matrix_round_trip_keeps_rotation(quats):
    back = geometry.matrix_to_quaternion(geometry.quaternion_to_matrix(quats))
    assert np.all(geometry.quaternion_angle(quats, back) < 1e-7)
    assert np.all(back[:, 3] >= 0)


def test_xyzw_order_matches_pybullet_convention():
    # 90 degrees about z: x = 0, y = 0, z = sin(45), w = cos(45).
    q = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    m = geometry.quaternion_to_matrix(q)
    np.testing.assert_allclose(m @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


def test_rotation_6d_round_trip(quats):
    rot6d = geometry.quaternion_to_rotation_6d(quats)
    assert rot6d.shape == (64, 6)
    back = geometry.rotation_6d_to_quaternion(rot6d)
    assert np.all(geometry.quaternion_angle(quats, back) < 1e-7)


def test_rotation_6d_is_first_two_columns():
    m = Rotation.random(random_state=1).as_matrix()
    np.testing.assert_allclose(geometry.matrix_to_rotation_6d(m), np.r_[m[:, 0], m[:, 1]])


def test_rotation_6d_to_matrix_orthonormalises_noisy_input(quats):
    noisy = geometry.quaternion_to_rotation_6d(quats) + np.random.default_rng(0).normal(
        0, 0.05, (64, 6))
    m = geometry.rotation_6d_to_matrix(noisy)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


def test_zero_quaternion_is_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="zero or not finite"):
        geometry.normalize_quaternion(np.zeros(4))
    with pytest.raises(ValueError, match="4 components"):
        geometry.normalize_quaternion(np.zeros(3))


def test_pose_matrix_round_trip(quats):
    positions = np.random.default_rng(2).normal(size=(64, 3))
    t = geometry.pose_to_matrix(positions, quats)
    p, q = geometry.matrix_to_pose(t)
    np.testing.assert_allclose(p, positions)
    assert np.all(geometry.quaternion_angle(q, quats) < 1e-7)


def test_degenerate_rotation_6d_still_gives_a_rotation():
    degenerate = np.array([[1.0, 0.0, 0.0, 2.0, 0.0, 0.0],  # parallel columns
                           [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],  # zero first column
                           [-0.577, 0.577, -0.577, -2e-8, 2e-8, -2e-8]])
    m = geometry.rotation_6d_to_matrix(degenerate)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-9)
    assert np.all(np.isfinite(geometry.rotation_6d_to_quaternion(degenerate)))
