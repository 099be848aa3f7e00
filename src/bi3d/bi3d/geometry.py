"""Rotation and pose conversions: the one place where representations change.

Quaternions are **xyzw** everywhere (ROS and PyBullet order). The model's 6D rotation is
the first two columns of the rotation matrix, flattened column-major as
``(r00, r10, r20, r01, r11, r21)`` (Zhou et al., 2019). All functions take batched
arrays with the representation in the last axis (or last two for matrices).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-8


def normalize_quaternion(quat_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) ``(..., 4)``; raises ``ValueError`` on a zero or non-finite one."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternion must have 4 components (x, y, z, w), got shape {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(norm < _EPS):
        raise ValueError("quaternion is zero or not finite; expected a unit xyzw quaternion")
    return q / norm


def quaternion_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """``(..., 4)`` xyzw -> ``(..., 3, 3)`` rotation matrices."""
    q = normalize_quaternion(quat_xyzw)
    flat = q.reshape(-1, 4)
    return Rotation.from_quat(flat).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quaternion(matrix: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` -> ``(..., 4)`` xyzw with w >= 0 (a canonical sign)."""
    m = np.asarray(matrix, dtype=np.float64)
    flat = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    flat = np.where(flat[:, 3:4] < 0, -flat, flat)
    return flat.reshape(*m.shape[:-2], 4)


def matrix_to_rotation_6d(matrix: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` -> ``(..., 6)``: first two columns, column-major."""
    m = np.asarray(matrix, dtype=np.float64)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def rotation_6d_to_matrix(rot6d: np.ndarray) -> np.ndarray:
    """``(..., 6)`` -> ``(..., 3, 3)`` by Gram-Schmidt; any 6D input gives a rotation.

    Degenerate inputs (a zero first column, or a second column parallel to the first, as
    an untrained network can produce) fall back to a fixed perpendicular axis instead of
    returning a singular matrix.
    """
    r = np.asarray(rot6d, dtype=np.float64)
    a1, a2 = r[..., 0:3], r[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    b1 = np.where(n1 > _EPS, a1 / np.maximum(n1, _EPS), [1.0, 0.0, 0.0])
    a2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(a2, axis=-1, keepdims=True)
    # Fallback: the world axis least aligned with b1, made perpendicular to it.
    axes = np.eye(3)[np.argmin(np.abs(b1), axis=-1)]
    fallback = axes - np.sum(b1 * axes, axis=-1, keepdims=True) * b1
    fallback /= np.linalg.norm(fallback, axis=-1, keepdims=True)
    b2 = np.where(n2 > 1e-6, a2 / np.maximum(n2, _EPS), fallback)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def quaternion_to_rotation_6d(quat_xyzw: np.ndarray) -> np.ndarray:
    """``(..., 4)`` xyzw -> ``(..., 6)``."""
    return matrix_to_rotation_6d(quaternion_to_matrix(quat_xyzw))


def rotation_6d_to_quaternion(rot6d: np.ndarray) -> np.ndarray:
    """``(..., 6)`` -> ``(..., 4)`` xyzw."""
    return matrix_to_quaternion(rotation_6d_to_matrix(rot6d))


def quaternion_angle(q1_xyzw: np.ndarray, q2_xyzw: np.ndarray) -> np.ndarray:
    """Geodesic angle in radians ``(...,)`` between two rotations, sign-invariant."""
    a, b = normalize_quaternion(q1_xyzw), normalize_quaternion(q2_xyzw)
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def pose_to_matrix(position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """Position ``(..., 3)`` and xyzw ``(..., 4)`` -> homogeneous ``(..., 4, 4)``."""
    p = np.asarray(position, dtype=np.float64)
    t = np.zeros((*p.shape[:-1], 4, 4))
    t[..., :3, :3] = quaternion_to_matrix(quat_xyzw)
    t[..., :3, 3] = p
    t[..., 3, 3] = 1.0
    return t


def matrix_to_pose(transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Homogeneous ``(..., 4, 4)`` -> (position ``(..., 3)``, xyzw ``(..., 4)``)."""
    t = np.asarray(transform, dtype=np.float64)
    return t[..., :3, 3].copy(), matrix_to_quaternion(t[..., :3, :3])
