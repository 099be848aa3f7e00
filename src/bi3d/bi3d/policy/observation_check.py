"""Checks an observation against what a policy needs before it is run.

The policy server reports the problems as BAD_OBSERVATION instead of failing inside the
model: an observation without an episode id, framed outside ``world`` or with images
outside their camera's optical frame, a missing camera, images smaller than the model input
or not square, rgb/depth sizes that differ, depth outside the cameras' near/far range, or
no depth return (every pixel 0) in any of the policy's cameras.

Only what the policy reads is decoded and checked (its cameras, the end-effector poses and
gripper states, the instruction): a malformed scene object, joint state or unused camera
is the planner's or nobody's business and must not refuse the observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bi3d.codes import InputCheck, PolicyErrorCode, Rejection
from bi3d.data.decode import MessageError, observation_from_msg
from bi3d.frames import observation_frame_problems
from bi3d.sim.config import DEPTH_FAR, DEPTH_NEAR
from bi3d.types import CameraFrame, ObservationData

# Relative slack on the near/far planes: the sim's float32 depth of the near plane
# (0.01 m) is 2e-10 m below it.
DEPTH_TOLERANCE = 1e-4


def depth_problem(frame: CameraFrame, near: float = DEPTH_NEAR,
                  far: float = DEPTH_FAR) -> str | None:
    """Why ``frame``'s depth is unusable, or None. Every pixel must be finite and in
    [near, far], or exactly 0: "no return", the convention the model masks out
    (``bi3d.policy.vision``) and synthetic renders use where a ray hits nothing. A
    negative depth or one past the far plane is no measurement, and read as one it puts
    points behind the camera or beyond the scene."""
    d = frame.depth
    finite = np.isfinite(d)
    if not finite.all():
        return (f"camera {frame.name}: depth has {int(np.count_nonzero(~finite))} non-finite "
                "pixels (NaN or inf)")
    lo, hi = near * (1 - DEPTH_TOLERANCE), far * (1 + DEPTH_TOLERANCE)
    bad = (d != 0) & ((d < lo) | (d > hi))
    if bad.any():
        return (f"camera {frame.name}: {int(np.count_nonzero(bad))} depth pixels outside "
                f"[{near:g}, {far:g}] m (min {float(d.min()):.3f}, max {float(d.max()):.3f})")
    return None


def observation_problems(
    obs: ObservationData, cameras: tuple[str, ...], input_size: int
) -> list[str]:
    """Human-readable problems of ``obs`` for a policy reading ``cameras`` at ``input_size``².

    Images may be larger than the model input (they are resized down), never smaller.
    Returns an empty list when the observation is usable. Depth values are
    ``depth_problem``'s.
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
    read = [by_name[name] for name in cameras if name in by_name]
    if read and not any(np.any(frame.depth != 0) for frame in read):
        problems.append(f"no depth return in cameras {[f.name for f in read]}: every pixel is "
                        "0, so the policy has no scene to act on")
    for i, pose in enumerate(obs.ee_poses):
        if not (np.all(np.isfinite(pose.position)) and np.all(np.isfinite(pose.orientation_xyzw))):
            problems.append(f"{('left', 'right')[i]} end-effector pose is not finite")
    return problems


def read_observation(msg: Any, cameras: tuple[str, ...], input_size: int,
                     near: float = DEPTH_NEAR, far: float = DEPTH_FAR
                     ) -> ObservationData | Rejection:
    """A bi3d_msgs/Observation (rclpy or rosbags: fields read by name) as the policy reads
    it, or the BAD_OBSERVATION ``Rejection`` naming the first failed check."""
    episode_id, step = msg.episode_id, msg.step

    def refuse(check: InputCheck, text: str) -> Rejection:
        return Rejection(PolicyErrorCode.BAD_OBSERVATION, check, text, episode_id, step)

    if not episode_id:
        return refuse(InputCheck.EMPTY_EPISODE_ID, "observation has an empty episode_id")
    frames = observation_frame_problems(msg, cameras)
    if frames:
        return refuse(InputCheck.WRONG_FRAME, "; ".join(frames))
    try:
        obs = observation_from_msg(msg, cameras=cameras, scene=False)
    except MessageError as err:
        return refuse(InputCheck.MALFORMED, str(err))
    problems = observation_problems(obs, cameras, input_size)
    if problems:
        return refuse(InputCheck.UNUSABLE, "; ".join(problems))
    depth = [p for p in (depth_problem(c, near, far) for c in obs.cameras) if p]
    if depth:
        return refuse(InputCheck.DEPTH_OUT_OF_RANGE, "; ".join(depth))
    return obs
