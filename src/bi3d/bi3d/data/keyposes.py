"""Keypose discovery in dense bimanual demos (PerAct2's rule).

A frame is a keypose when either gripper's open state changes, when both arms come to
a stop (all 14 joint speeds fall below ``stop_velocity`` after having moved), or when it
is the last frame. Two details make the rule deterministic on physics data: a stop is
an event (moving -> stopped, with hysteresis), so arms resting while a gripper closes
do not add keyposes; and a stop within ``merge_frames`` of a gripper change is the same
keypose as that change (the change frame is kept: it carries the new gripper command).
"""

from __future__ import annotations

import numpy as np


def discover_keyposes(joint_velocities: np.ndarray, gripper_open: np.ndarray,
                      stop_velocity: float = 0.02, moving_velocity: float = 0.06,
                      merge_frames: int = 2) -> list[int]:
    """Keypose frame indices, increasing, of a demo with T frames.

    joint_velocities: (T, J) rad/s of both arms' joints (J = 14).
    gripper_open: (T, A) bool per arm (A = 2).
    """
    qd = np.abs(np.asarray(joint_velocities, dtype=np.float64))
    g = np.asarray(gripper_open, dtype=bool)
    if qd.ndim != 2 or g.ndim != 2 or qd.shape[0] != g.shape[0]:
        raise ValueError(f"need (T, J) velocities and (T, A) gripper states with equal T, "
                         f"got {qd.shape} and {g.shape}")
    if not 0 < stop_velocity < moving_velocity:
        raise ValueError("need 0 < stop_velocity < moving_velocity (e.g. 0.02 and 0.06)")
    t_len = qd.shape[0]
    if t_len == 0:
        return []
    speed = qd.max(axis=1)
    changes = {i for i in range(1, t_len) if np.any(g[i] != g[i - 1])}
    stops = set()
    moving = False
    for i in range(t_len):
        if moving and speed[i] < stop_velocity:
            stops.add(i)
            moving = False
        elif speed[i] > moving_velocity:
            moving = True
    stops = {s for s in stops if not any(abs(s - c) <= merge_frames for c in changes)}
    frames = sorted(changes | stops | {t_len - 1})
    out: list[int] = []
    for f in frames:  # a stop right before the last frame is the last keypose
        if out and f - out[-1] <= merge_frames and f == t_len - 1 and out[-1] not in changes:
            out[-1] = f
        else:
            out.append(f)
    return [f for f in out if f > 0]
