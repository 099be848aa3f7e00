import numpy as np
import torch

from bi3d import geometry
from bi3d.policy import rotation


def _random_quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quaternion_to_matrix_matches_numpy():
    q = _random_quats(64)
    ours = rotation.quaternion_to_matrix(torch.from_numpy(q)).numpy()
    np.testing.assert_allclose(ours, geometry.quaternion_to_matrix(q), atol=1e-10)


def test_6d_round_trip_matches_numpy():
    q = _random_quats(64, seed=1)
    r6_t = rotation.quaternion_to_rotation_6d(torch.from_numpy(q)).numpy()
    np.testing.assert_allclose(r6_t, geometry.quaternion_to_rotation_6d(q), atol=1e-10)
    # Non-orthonormal 6D (what a network outputs): same Gram-Schmidt result.
    noisy = r6_t + np.random.default_rng(2).normal(scale=0.3, size=r6_t.shape)
    m_t = rotation.rotation_6d_to_matrix(torch.from_numpy(noisy)).numpy()
    np.testing.assert_allclose(m_t, geometry.rotation_6d_to_matrix(noisy), atol=1e-10)
    back = geometry.matrix_to_quaternion(
        rotation.rotation_6d_to_matrix(torch.from_numpy(r6_t)).numpy()
    )
    assert np.degrees(geometry.quaternion_angle(back, q)).max() < 1e-6


def test_geodesic_angle():
    q = _random_quats(8, seed=3)
    p = _random_quats(8, seed=4)
    m1 = rotation.quaternion_to_matrix(torch.from_numpy(q))
    m2 = rotation.quaternion_to_matrix(torch.from_numpy(p))
    np.testing.assert_allclose(
        rotation.geodesic_angle(m1, m2).numpy(), geometry.quaternion_angle(q, p), atol=1e-6
    )
