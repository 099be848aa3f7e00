"""Message <-> numpy conversions: the one module that touches bi3d message types.

``*_to_msg`` builds a message from ``bi3d.types``; ``*_from_msg`` validates a received
message and returns numpy types, raising :class:`MessageError` with a text that says what
is wrong (wrong encoding, size mismatch, NaN, zero quaternion) so nodes can report it on
their status topic and keep running.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Quaternion
from geometry_msgs.msg import Pose as PoseMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from shape_msgs.msg import SolidPrimitive
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from bi3d.types import (
    Attachment,
    BimanualKeyposeData,
    CameraFrame,
    JointStateData,
    JointTrajectoryData,
    ObservationData,
    Pose,
    Primitive,
    PrimitiveShape,
    SceneObjectState,
)
from bi3d_msgs.msg import (
    BimanualKeypose,
    CameraView,
    EpisodeStatus,
    Observation,
    PlanStatus,
    PolicyStatus,
    SceneObject,
)

WORLD_FRAME = "world"


class MessageError(ValueError):
    """A received message cannot be used; the text says which field and why."""


# --- time ---------------------------------------------------------------------------


def time_to_msg(seconds: float) -> Time:
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=round((seconds - sec) * 1e9) % 1_000_000_000)


def time_from_msg(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def duration_to_msg(seconds: float) -> Duration:
    sec = math.floor(seconds)
    return Duration(sec=int(sec), nanosec=round((seconds - sec) * 1e9) % 1_000_000_000)


def duration_from_msg(duration: Duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def header(seconds: float, frame_id: str = WORLD_FRAME) -> Header:
    return Header(stamp=time_to_msg(seconds), frame_id=frame_id)


# --- poses --------------------------------------------------------------------------


def pose_to_msg(pose: Pose) -> PoseMsg:
    p, q = pose.position, pose.orientation_xyzw
    return PoseMsg(
        position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
    )


def pose_from_msg(msg: PoseMsg, what: str = "pose") -> Pose:
    """Validated pose: finite position, non-zero finite quaternion (normalised on return)."""
    p = np.array([msg.position.x, msg.position.y, msg.position.z])
    q = np.array([msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w])
    if not np.all(np.isfinite(p)):
        raise MessageError(f"{what}: position is not finite ({p.tolist()})")
    if not np.all(np.isfinite(q)):
        raise MessageError(f"{what}: orientation is not finite ({q.tolist()})")
    norm = float(np.linalg.norm(q))
    if norm < 1e-6:
        raise MessageError(f"{what}: orientation is a zero quaternion; send a unit xyzw quaternion")
    return Pose(p, q / norm)


# --- images -------------------------------------------------------------------------


def rgb_to_msg(rgb: np.ndarray, stamp: float, frame_id: str) -> Image:
    """(H, W, 3) uint8 -> Image rgb8."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h, w, _ = rgb.shape
    return Image(
        header=header(stamp, frame_id), height=h, width=w, encoding="rgb8",
        is_bigendian=0, step=w * 3, data=np.ascontiguousarray(rgb).tobytes(),
    )


def depth_to_msg(depth: np.ndarray, stamp: float, frame_id: str) -> Image:
    """(H, W) float32 metres -> Image 32FC1."""
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got {depth.shape}")
    h, w = depth.shape
    data = np.ascontiguousarray(depth, dtype="<f4")
    return Image(
        header=header(stamp, frame_id), height=h, width=w, encoding="32FC1",
        is_bigendian=0, step=w * 4, data=data.tobytes(),
    )


def _image_buffer(msg: Image, what: str, encoding: str, bytes_per_pixel: int) -> memoryview:
    if msg.encoding != encoding:
        raise MessageError(f"{what}: encoding is {msg.encoding!r}, expected {encoding!r}")
    if msg.height == 0 or msg.width == 0:
        raise MessageError(f"{what}: image is empty ({msg.width}x{msg.height})")
    if msg.step != msg.width * bytes_per_pixel:
        raise MessageError(f"{what}: step {msg.step} != width {msg.width} x {bytes_per_pixel}")
    data = msg.data
    expected = msg.step * msg.height
    if len(data) != expected:
        raise MessageError(f"{what}: {len(data)} data bytes, expected {expected}")
    return memoryview(bytes(data)) if isinstance(data, list) else memoryview(data)


def rgb_from_msg(msg: Image, what: str = "rgb") -> np.ndarray:
    """Image rgb8 -> (H, W, 3) uint8 (a copy, so the message can be released)."""
    buf = _image_buffer(msg, what, "rgb8", 3)
    return np.frombuffer(buf, dtype=np.uint8).reshape(msg.height, msg.width, 3).copy()


def depth_from_msg(msg: Image, what: str = "depth") -> np.ndarray:
    """Image 32FC1 -> (H, W) float32 metres."""
    buf = _image_buffer(msg, what, "32FC1", 4)
    dtype = ">f4" if msg.is_bigendian else "<f4"
    return np.frombuffer(buf, dtype=dtype).reshape(msg.height, msg.width).astype(np.float32)


def camera_info_to_msg(intrinsics: np.ndarray, width: int, height: int, stamp: float,
                       frame_id: str) -> CameraInfo:
    k = np.asarray(intrinsics, dtype=np.float64).reshape(3, 3)
    p = np.zeros((3, 4))
    p[:, :3] = k
    return CameraInfo(
        header=header(stamp, frame_id), height=height, width=width,
        distortion_model="plumb_bob", d=[0.0] * 5, k=k.flatten().tolist(),
        r=np.eye(3).flatten().tolist(), p=p.flatten().tolist(),
    )


def intrinsics_from_msg(msg: CameraInfo, what: str = "camera_info") -> np.ndarray:
    k = np.array(msg.k, dtype=np.float64).reshape(3, 3)  # a copy: bag buffers are read-only
    if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise MessageError(f"{what}: intrinsics must be finite with positive focal lengths")
    return k


def camera_to_msg(frame: CameraFrame, stamp: float) -> CameraView:
    frame_id = f"{frame.name}_optical"
    h, w = frame.depth.shape
    return CameraView(
        name=frame.name,
        rgb=rgb_to_msg(frame.rgb, stamp, frame_id),
        depth=depth_to_msg(frame.depth, stamp, frame_id),
        info=camera_info_to_msg(frame.intrinsics, w, h, stamp, frame_id),
        pose=pose_to_msg(frame.pose),
    )


def camera_from_msg(msg: CameraView) -> CameraFrame:
    what = f"camera {msg.name!r}"
    rgb = rgb_from_msg(msg.rgb, f"{what} rgb")
    depth = depth_from_msg(msg.depth, f"{what} depth")
    if rgb.shape[:2] != depth.shape:
        raise MessageError(f"{what}: rgb is {rgb.shape[:2]} but depth is {depth.shape}")
    if (msg.info.height, msg.info.width) != depth.shape:
        raise MessageError(
            f"{what}: camera_info is {msg.info.height}x{msg.info.width}, images {depth.shape}"
        )
    return CameraFrame(
        name=msg.name, rgb=rgb, depth=depth,
        intrinsics=intrinsics_from_msg(msg.info, f"{what} camera_info"),
        pose=pose_from_msg(msg.pose, f"{what} pose"),
    )


# --- joints -------------------------------------------------------------------------


def joint_state_to_msg(state: JointStateData, stamp: float) -> JointState:
    velocities = [] if state.velocities is None else [float(v) for v in state.velocities]
    return JointState(
        header=header(stamp, ""), name=list(state.names),
        position=[float(v) for v in state.positions], velocity=velocities, effort=[],
    )


def joint_state_from_msg(msg: JointState, what: str = "joint_state") -> JointStateData:
    names = list(msg.name)
    positions = np.array(msg.position, dtype=np.float64)
    if len(names) != len(positions):
        raise MessageError(f"{what}: {len(names)} names but {len(positions)} positions")
    if len(set(names)) != len(names):
        raise MessageError(f"{what}: duplicate joint names")
    if not np.all(np.isfinite(positions)):
        raise MessageError(f"{what}: positions contain NaN or inf")
    velocities = None
    if len(msg.velocity):
        velocities = np.array(msg.velocity, dtype=np.float64)
        if len(velocities) != len(names):
            raise MessageError(f"{what}: {len(names)} names but {len(velocities)} velocities")
    return JointStateData(names=names, positions=positions, velocities=velocities)


def trajectory_to_msg(traj: JointTrajectoryData, stamp: float) -> JointTrajectory:
    points = []
    for i, t in enumerate(traj.times):
        point = JointTrajectoryPoint(
            positions=[float(v) for v in traj.positions[i]],
            time_from_start=duration_to_msg(float(t)),
        )
        if traj.velocities is not None:
            point.velocities = [float(v) for v in traj.velocities[i]]
        if traj.accelerations is not None:
            point.accelerations = [float(v) for v in traj.accelerations[i]]
        points.append(point)
    return JointTrajectory(header=header(stamp), joint_names=list(traj.joint_names), points=points)


def trajectory_from_msg(msg: JointTrajectory) -> JointTrajectoryData:
    """Validated trajectory: consistent lengths, finite values, increasing times."""
    names = list(msg.joint_names)
    if not names:
        raise MessageError("joint_trajectory: no joint names")
    if len(set(names)) != len(names):
        raise MessageError("joint_trajectory: duplicate joint names")
    if not msg.points:
        raise MessageError("joint_trajectory: no points")
    n = len(names)
    for i, point in enumerate(msg.points):
        if len(point.positions) != n:
            raise MessageError(
                f"joint_trajectory: point {i} has {len(point.positions)} positions for {n} joints"
            )
        if len(point.velocities) not in (0, n):
            raise MessageError(
                f"joint_trajectory: point {i} has {len(point.velocities)} velocities for {n} joints"
            )
    positions = np.array([p.positions for p in msg.points], dtype=np.float64)
    times = np.array([duration_from_msg(p.time_from_start) for p in msg.points])
    if not np.all(np.isfinite(positions)):
        raise MessageError("joint_trajectory: positions contain NaN or inf")
    if np.any(np.diff(times) <= 0):
        raise MessageError("joint_trajectory: time_from_start must be strictly increasing")
    velocities = None
    if all(len(p.velocities) == n for p in msg.points):
        velocities = np.array([p.velocities for p in msg.points], dtype=np.float64)
        if not np.all(np.isfinite(velocities)):
            raise MessageError("joint_trajectory: velocities contain NaN or inf")
    return JointTrajectoryData(joint_names=names, times=times, positions=positions,
                               velocities=velocities)


# --- scene objects ------------------------------------------------------------------


def scene_object_to_msg(obj: SceneObjectState) -> SceneObject:
    return SceneObject(
        name=obj.name,
        pose=pose_to_msg(obj.pose),
        primitives=[
            SolidPrimitive(type=int(p.shape), dimensions=[float(d) for d in p.dimensions])
            for p in obj.primitives
        ],
        primitive_poses=[pose_to_msg(p.pose) for p in obj.primitives],
        attached_to=int(obj.attached_to),
    )


def scene_object_from_msg(msg: SceneObject) -> SceneObjectState:
    what = f"object {msg.name!r}"
    if len(msg.primitives) != len(msg.primitive_poses):
        raise MessageError(
            f"{what}: {len(msg.primitives)} primitives but {len(msg.primitive_poses)} poses"
        )
    primitives = []
    for i, (prim, pose) in enumerate(zip(msg.primitives, msg.primitive_poses, strict=True)):
        try:
            shape = PrimitiveShape(prim.type)
        except ValueError:
            raise MessageError(f"{what}: primitive {i} has unsupported type {prim.type}") from None
        dims = tuple(float(d) for d in prim.dimensions)
        if not dims or not all(math.isfinite(d) and d > 0 for d in dims):
            raise MessageError(f"{what}: primitive {i} dimensions must be positive: {dims}")
        primitives.append(Primitive(shape, dims, pose_from_msg(pose, f"{what} primitive {i}")))
    try:
        attached = Attachment(msg.attached_to)
    except ValueError:
        raise MessageError(
            f"{what}: attached_to {msg.attached_to} is not an ATTACHED_* value") from None
    return SceneObjectState(msg.name, pose_from_msg(msg.pose, what), primitives, attached)


# --- observation and keypose ---------------------------------------------------------


def observation_to_msg(obs: ObservationData) -> Observation:
    return Observation(
        header=header(obs.stamp),
        episode_id=obs.episode_id,
        step=obs.step,
        task=obs.task,
        variation=obs.variation,
        instruction=obs.instruction,
        cameras=[camera_to_msg(c, obs.stamp) for c in obs.cameras],
        joint_state=joint_state_to_msg(obs.joint_state, obs.stamp),
        left_ee_pose=pose_to_msg(obs.ee_poses[0]),
        right_ee_pose=pose_to_msg(obs.ee_poses[1]),
        left_open=bool(obs.gripper_open[0]),
        right_open=bool(obs.gripper_open[1]),
        objects=[scene_object_to_msg(o) for o in obs.objects],
    )


def observation_from_msg(msg: Observation) -> ObservationData:
    """Validated observation. Camera set, image size and depth checks that depend on the
    consumer (e.g. the policy's expected cameras) are left to it."""
    names = [c.name for c in msg.cameras]
    if len(set(names)) != len(names):
        raise MessageError(f"observation: duplicate camera names {names}")
    return ObservationData(
        episode_id=msg.episode_id,
        step=msg.step,
        task=msg.task,
        variation=msg.variation,
        instruction=msg.instruction,
        cameras=[camera_from_msg(c) for c in msg.cameras],
        joint_state=joint_state_from_msg(msg.joint_state, "observation joint_state"),
        ee_poses=(
            pose_from_msg(msg.left_ee_pose, "left_ee_pose"),
            pose_from_msg(msg.right_ee_pose, "right_ee_pose"),
        ),
        gripper_open=(bool(msg.left_open), bool(msg.right_open)),
        objects=[scene_object_from_msg(o) for o in msg.objects],
        stamp=time_from_msg(msg.header.stamp),
    )


def keypose_to_msg(keypose: BimanualKeyposeData) -> BimanualKeypose:
    return BimanualKeypose(
        header=header(keypose.stamp),
        episode_id=keypose.episode_id,
        step=keypose.step,
        left_pose=pose_to_msg(keypose.poses[0]),
        right_pose=pose_to_msg(keypose.poses[1]),
        left_open=bool(keypose.gripper_open[0]),
        right_open=bool(keypose.gripper_open[1]),
        left_ignore_collision=bool(keypose.ignore_collision[0]),
        right_ignore_collision=bool(keypose.ignore_collision[1]),
        policy_name=keypose.policy_name,
    )


def keypose_from_msg(msg: BimanualKeypose) -> BimanualKeyposeData:
    return BimanualKeyposeData(
        poses=(
            pose_from_msg(msg.left_pose, "keypose left_pose"),
            pose_from_msg(msg.right_pose, "keypose right_pose"),
        ),
        gripper_open=(bool(msg.left_open), bool(msg.right_open)),
        ignore_collision=(bool(msg.left_ignore_collision), bool(msg.right_ignore_collision)),
        episode_id=msg.episode_id,
        step=msg.step,
        policy_name=msg.policy_name,
        stamp=time_from_msg(msg.header.stamp),
    )


# --- status messages ------------------------------------------------------------------


def plan_status_to_msg(error_code: int, error_msg: str, episode_id: str, step: int,
                       stamp: float, planning_time: float = 0.0,
                       trajectory_duration: float = 0.0) -> PlanStatus:
    return PlanStatus(
        header=header(stamp), episode_id=episode_id, step=step, error_code=int(error_code),
        error_msg=error_msg, planning_time=float(planning_time),
        trajectory_duration=float(trajectory_duration),
    )


def policy_status_to_msg(state: int, error_code: int, error_msg: str, stamp: float,
                         policy_name: str = "", checkpoint: str = "", episode_id: str = "",
                         step: int = 0, inference_time: float = 0.0) -> PolicyStatus:
    return PolicyStatus(
        header=header(stamp), state=int(state), policy_name=policy_name, checkpoint=checkpoint,
        episode_id=episode_id, step=step, error_code=int(error_code), error_msg=error_msg,
        inference_time=float(inference_time),
    )


def episode_status_to_msg(episode_id: str, task: str, variation: int, seed: int, step: int,
                          step_limit: int, state: int, error_code: int, error_msg: str,
                          stamp: float, render_time: float = 0.0,
                          execute_time: float = 0.0) -> EpisodeStatus:
    return EpisodeStatus(
        header=header(stamp), episode_id=episode_id, task=task, variation=int(variation),
        seed=int(seed), step=int(step), step_limit=int(step_limit), state=int(state),
        success=int(state) == EpisodeStatus.STATE_SUCCESS, error_code=int(error_code),
        error_msg=error_msg, render_time=float(render_time), execute_time=float(execute_time),
    )
