"""Checks an observation against what a policy needs before it is run.

The policy server reports the problems as BAD_OBSERVATION instead of failing inside the
model: a missing camera, images smaller than the model input or not square, rgb/depth
sizes that differ, non-finite depth.
"""

from __future__ import annotations

import numpy as np

from bi3d.types import ObservationData


def observation_problems(
    obs: ObservationData, cameras: tuple[str, ...], input_size: int
) -> list[str]:
    """Human-readable problems of ``obs`` for a policy reading ``cameras`` at ``input_size``².

    Images may be larger than the model input (they are resized down), never smaller.
    Returns an empty list when the observation is usable.
    """
    problems = []
    by_name = {c.name: c for c in obs.cameras}
    missing = [c for c in cameras if c not in by_name]
    if missing:
        problems.append(
            f"cameras {missing} missing: the policy reads {list(cameras)}, "
            f"the observation has {sorted(by_name)}"
        )
    for name in cameras:
        frame = by_name.get(name)
        if frame is None:
            continue
        h, w = frame.depth.shape
        if frame.rgb.shape[:2] != (h, w):
            problems.append(f"camera {name}: rgb {frame.rgb.shape[:2]} and depth {(h, w)} differ")
        if h != w or h < input_size:
            problems.append(
                f"camera {name}: image is {w}x{h}; the policy needs square images of at least "
                f"{input_size}x{input_size}"
            )
        if not np.all(np.isfinite(frame.depth)):
            bad = int(np.count_nonzero(~np.isfinite(frame.depth)))
            problems.append(f"camera {name}: depth has {bad} non-finite pixels (NaN or inf)")
    for i, pose in enumerate(obs.ee_poses):
        if not (np.all(np.isfinite(pose.position)) and np.all(np.isfinite(pose.orientation_xyzw))):
            problems.append(f"{('left', 'right')[i]} end-effector pose is not finite")
    return problems
