"""``bi3d_view BAG [BAG...]``: an episode bag in Rerun, without ROS.

What one bag becomes (one Rerun recording per bag, its recording id the bag's name):

- ``world/cameras/<name>``: each camera's pose (Transform3D, its optical frame in world) and
  intrinsics (Pinhole, RDF), with ``rgb`` (Image) and ``depth`` (DepthImage, m) beneath, so
  the 3D view draws the frusta with their pictures and each image has a 2D view;
- ``world/point_cloud``: all cameras' depth back-projected with the intrinsics and poses
  the Observation carries (``bi3d.view.cloud``, the policy's math), cropped to the policy's
  scene box by default, coloured by the pixels;
- ``world/keyposes/<arm>``: the predicted keypose of each arm (Transform3D with axes; a
  gripper glyph whose colour says open or closed, its width the opening, and a label with
  the step, gripper state and ``ignore collision``), and ``world/keypose_path/<arm>`` all
  keyposes so far;
- ``world/robot/<arm>/<link>``: the Panda links (collision meshes, with small axes of each
  link frame) placed by the bag's TF tree (``/tf_static`` + ``/tf``: the frames the sim
  bridge published, as a ROS viewer would place them), or, in a bag without ``/tf``, by
  forward kinematics of every recorded joint state; ``world/traces/<arm>/executed`` the
  TCP's path through the joint states (``bi3d.planning.kinematics``) and ``.../planned``
  the path of the step's planned JointTrajectory;
- ``world/markers/<ns>/<id>``: the recorded ``visualization_msgs/MarkerArray`` topics (the
  policy's keypose markers, the planner's path markers) as arrows, spheres, labels and line
  strips, placed through the TF tree when not in ``world``;
- ``world/objects/<name>``: the scene objects' collision primitives (the planner's world);
- ``status/plan``, ``status/episode``, ``status/policy``: every status as a TextLog whose
  level follows its code (``status/episode`` opens with the task and instruction);
  ``status/viewer``: what the viewer could not use, and why;
- ``episode``: the bag's metadata (task, seed, outcome ...; TextDocument).

Two timelines: ``bag_time`` (the bag's log time, when the recorder received each message)
and ``step`` (the observation step each message belongs to). Rerun's own ``log_time`` /
``log_tick`` (the moment of conversion) are turned off: they would say nothing about the
episode.

The Observation is the one source of camera data: the ``cameras/<name>/*`` topics carry
the same pictures but no camera pose, so they are not read twice. A malformed message is
skipped and said on ``status/viewer``; it never stops the viewer.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bi3d import codes, robot, tf_tree
from bi3d.data.bags import BagMessage, bag_metadata, bag_topics, read_bag
from bi3d.data.decode import (
    MessageError,
    camera_from_msg,
    joint_state_from_msg,
    keypose_from_msg,
    scene_object_from_msg,
    trajectory_from_msg,
)
from bi3d.data.topics import TF as TF_TOPIC
from bi3d.frames import WORLD_FRAME, FrameTransform
from bi3d.geometry import pose_to_matrix
from bi3d.planning.kinematics import PandaKinematics
from bi3d.policy.config import VisionConfig
from bi3d.sim.config import DEPTH_FAR
from bi3d.types import CameraFrame, PrimitiveShape
from bi3d.view.cloud import FAR_FRACTION, fused_cloud
from bi3d.view.markers import ARM_COLORS, CLOSED_COLOR, OPEN_COLOR, keypose_label
from bi3d.view.robot_model import PandaModel, panda_model
from bi3d.view.web_server import start_web_server, stop_web_server, web_url

try:
    import rerun as rr
    import rerun.blueprint as rrb
except ImportError:  # the optional extra; main() says how to install it
    rr = None  # type: ignore[assignment]
    rrb = None  # type: ignore[assignment]

APPLICATION_ID = "bi3d_view"
TIME = "bag_time"
STEP = "step"

OBSERVATION = "bi3d_msgs/msg/Observation"
KEYPOSE = "bi3d_msgs/msg/BimanualKeypose"
PLAN_STATUS = "bi3d_msgs/msg/PlanStatus"
EPISODE_STATUS = "bi3d_msgs/msg/EpisodeStatus"
POLICY_STATUS = "bi3d_msgs/msg/PolicyStatus"
JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
# visualization_msgs/Marker type and action constants (the message's own values).
MARKER_ARROW, MARKER_SPHERE, MARKER_LINE_STRIP, MARKER_TEXT = 0, 2, 4, 9
MARKER_DELETE, MARKER_DELETEALL = 2, 3
LINK_AXIS_LENGTH = 0.04  # m: the link frames' axes, small beside the arm

ROBOT_COLOR = (215, 215, 225)
OBJECT_COLOR = (255, 120, 220)
# Gripper glyph in the TCP frame (z: approach, fingers apart along y), m.
FINGER_LENGTH = 0.045
STEM_LENGTH = 0.05
CLOSED_HALF_WIDTH = 0.012  # drawn a little wider than a closed Panda so it stays visible
LABEL_OFFSET = (0.0, 0.0, -0.16)
DEFAULT_BOUNDS: tuple[float, ...] = VisionConfig().scene_bounds


@dataclass
class ViewOptions:
    """What to draw. ``bounds``: the world box the point cloud is cropped to (None: all
    points, the floor and the far walls included); default the policy's scene box, the
    points its context set may come from."""

    cloud_stride: int = 1
    bounds: tuple[float, ...] | None = DEFAULT_BOUNDS
    robot: bool = True
    point_radius: float = 0.004


@dataclass
class BagSummary:
    """What one bag gave: messages logged per kind, and what was skipped and why."""

    bag: Path
    recording_id: str
    logged: Counter[str] = field(default_factory=Counter)
    skipped: list[str] = field(default_factory=list)
    cameras: list[str] = field(default_factory=list)
    last_step: int = 0


def _require_rerun() -> None:
    if rr is None:
        raise RuntimeError("rerun-sdk is not installed: pip install 'bi3d[view]' "
                           "(or rerun-sdk==0.41.0 as pinned in requirements.txt)")


def _part(name: str) -> str:
    """A message-given name as one entity path part (slashes and spaces are escaped)."""
    return rr.escape_entity_path_part(name)


def gripper_glyph(open_: bool) -> list[np.ndarray]:
    """Line strips of a parallel gripper in the TCP frame: two fingers ending at the TCP,
    the palm and a stem; fingers at the Panda's full opening when open."""
    w = robot.FINGER_OPEN_WIDTH if open_ else CLOSED_HALF_WIDTH
    palm = -FINGER_LENGTH
    return [
        np.array([[0.0, w, palm], [0.0, w, 0.0]]),
        np.array([[0.0, -w, palm], [0.0, -w, 0.0]]),
        np.array([[0.0, -w, palm], [0.0, w, palm]]),
        np.array([[0.0, 0.0, palm], [0.0, 0.0, palm - STEM_LENGTH]]),
    ]


def frustum_depth(depth: np.ndarray) -> float:
    """How far from its camera the 3D view draws the picture: a tenth of the median valid
    depth (at most 0.15 m), so a wrist camera's frustum, 0.3 m from what it sees, does not
    cover the gripper and the keypose it looks at, and the front camera's stays visible."""
    valid = depth[depth > 0]
    return float(min(0.15, 0.1 * np.median(valid))) if valid.size else 0.1


def _vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals: without them Rerun draws a mesh unlit, a flat blob."""
    v = vertices.astype(np.float64)
    a, b, c = (v[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    normals = np.zeros_like(v)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    return (normals / np.where(norm > 0, norm, 1.0)).astype(np.float32)


def _transform(matrix: np.ndarray) -> Any:
    return rr.Transform3D(translation=matrix[:3, 3], mat3x3=matrix[:3, :3])


def _pose_transform(position: np.ndarray, xyzw: np.ndarray) -> Any:
    return rr.Transform3D(translation=position, quaternion=rr.Quaternion(xyzw=xyzw))


class BagLogger:
    """Turns one bag's messages, in time order, into entities of one RecordingStream."""

    def __init__(self, rec: Any, options: ViewOptions | None = None,
                 joint_states_topic: bool = True, model: PandaModel | None = None,
                 tf_topic: bool = False) -> None:
        """joint_states_topic: the bag has a joint_states topic; without one the arms are
        drawn from each Observation's joint state instead. tf_topic: the bag has ``/tf``,
        which then places the links (not the joint states' kinematics)."""
        _require_rerun()
        self.rec = rec
        self.options = options or ViewOptions()
        self.model = model if model is not None else (panda_model() if self.options.robot
                                                       else None)
        self.kinematics = {arm: PandaKinematics(arm) for arm in robot.ARMS}
        self.joint_states_topic = joint_states_topic
        self.tf_topic = tf_topic
        self._tf: dict[str, FrameTransform] = {}  # child -> latest transform (a TF buffer)
        self._link_frames = {arm: {tf_tree.link_frame(arm, link): link
                                   for link in (self.model.links if self.model else ())}
                             for arm in robot.ARMS}
        self.step = 0
        self.summary = BagSummary(Path(), rec.get_recording_id() or "")
        self._executed: dict[str, list[np.ndarray]] = {arm: [] for arm in robot.ARMS}
        self._keyposes: dict[str, list[tuple[np.ndarray, bool]]] = {arm: [] for arm in robot.ARMS}
        self._meshes_logged = False
        self._objects: set[str] = set()
        self._instruction_logged = False
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # --- helpers -----------------------------------------------------------------------

    def _at(self, timestamp_ns: int, step: int) -> None:
        self.rec.set_time(TIME, timestamp=np.datetime64(int(timestamp_ns), "ns"))
        self.rec.set_time(STEP, sequence=int(step))
        self.summary.last_step = max(self.summary.last_step, int(step))

    def _skip(self, what: str, why: str) -> None:
        text = f"{what}: {why}"
        self.summary.skipped.append(text)
        self.rec.log("status/viewer", rr.TextLog(f"skipped {text}", level="WARN"))

    # --- dispatch ----------------------------------------------------------------------

    def log(self, m: BagMessage) -> None:
        """Log one bag message (types the viewer does not draw are counted as ignored)."""
        handler = {
            OBSERVATION: self._observation, KEYPOSE: self._keypose,
            JOINT_STATE: self._joint_state, JOINT_TRAJECTORY: self._trajectory,
            PLAN_STATUS: self._plan_status, EPISODE_STATUS: self._episode_status,
            POLICY_STATUS: self._policy_status, TF_MESSAGE: self._tf_message,
            MARKER_ARRAY: self._marker_array,
        }.get(m.type_name)
        if handler is None:
            self.summary.logged["ignored"] += 1
            return
        try:
            handler(m)
        except (MessageError, KeyError, ValueError) as e:
            self._at(m.timestamp_ns, self.step)
            self._skip(f"{m.topic} at {m.timestamp_ns} ns", str(e))
            return
        self.summary.logged[m.type_name.rsplit("/", 1)[-1]] += 1

    # --- observation -------------------------------------------------------------------

    def _observation(self, m: BagMessage) -> None:
        msg = m.message
        self.step = int(msg.step)
        self._at(m.timestamp_ns, self.step)
        if not self._instruction_logged:
            self.rec.log("status/episode", rr.TextLog(
                f"{msg.episode_id}: {msg.task} variation {msg.variation}: "
                f"\"{msg.instruction}\"", level="INFO"))
            self._instruction_logged = True
        cameras: list[CameraFrame] = []
        for view in msg.cameras:
            try:
                cam = camera_from_msg(view)
            except MessageError as e:
                self._skip(f"observation step {msg.step} camera {view.name!r}", str(e))
                continue
            cameras.append(cam)
            self._camera(cam)
        cloud = fused_cloud(cameras, self.options.cloud_stride, self.options.bounds)
        self.rec.log("world/point_cloud", rr.Points3D(
            cloud.points, colors=cloud.colors, radii=self.options.point_radius))
        self._scene_objects(msg)
        if not self.joint_states_topic:
            self._arms(joint_state_from_msg(msg.joint_state, "observation joint_state"))

    def _camera(self, cam: CameraFrame) -> None:
        path = f"world/cameras/{_part(cam.name)}"
        if cam.name not in self.summary.cameras:
            self.summary.cameras.append(cam.name)
        H, W = cam.depth.shape
        # Far-plane pixels ("nothing hit") as 0, Rerun's "no depth", so they neither
        # stretch the colour map nor become a wall of points in Rerun's own projection.
        depth = np.where((cam.depth < DEPTH_FAR * FAR_FRACTION) & np.isfinite(cam.depth),
                         cam.depth, 0.0).astype(np.float32)
        self.rec.log(path, _pose_transform(cam.pose.position, cam.pose.orientation_xyzw))
        self.rec.log(path, rr.Pinhole(image_from_camera=cam.intrinsics, resolution=[W, H],
                                      camera_xyz=rr.ViewCoordinates.RDF,
                                      image_plane_distance=frustum_depth(depth)))
        self.rec.log(f"{path}/rgb", rr.Image(cam.rgb))
        self.rec.log(f"{path}/depth", rr.DepthImage(depth, meter=1.0))

    def _scene_objects(self, msg: Any) -> None:
        seen = set()
        for obj_msg in msg.objects:
            try:
                obj = scene_object_from_msg(obj_msg)
            except MessageError as e:
                self._skip(f"observation step {msg.step} object", str(e))
                continue
            path = f"world/objects/{_part(obj.name)}"
            seen.add(path)
            self.rec.log(path, _pose_transform(obj.pose.position, obj.pose.orientation_xyzw))
            wireframe = rr.components.FillMode.MajorWireframe
            for i, prim in enumerate(obj.primitives):
                sub = f"{path}/{i}"
                self.rec.log(sub, _pose_transform(prim.pose.position, prim.pose.orientation_xyzw))
                d = prim.dimensions
                shape: Any
                if prim.shape == PrimitiveShape.BOX:
                    shape = rr.Boxes3D(sizes=[d[:3]], colors=OBJECT_COLOR, fill_mode=wireframe)
                elif prim.shape == PrimitiveShape.SPHERE:
                    shape = rr.Ellipsoids3D(half_sizes=[[d[0]] * 3], colors=OBJECT_COLOR,
                                            fill_mode=wireframe)
                else:  # CYLINDER: (height, radius), axis along z
                    shape = rr.Cylinders3D(lengths=[d[0]], radii=[d[1]], colors=OBJECT_COLOR,
                                           fill_mode=wireframe)
                self.rec.log(sub, shape)
        for gone in self._objects - seen:
            self.rec.log(gone, rr.Clear(recursive=True))
        self._objects = seen

    # --- arms --------------------------------------------------------------------------

    def _joint_state(self, m: BagMessage) -> None:
        self._at(m.timestamp_ns, self.step)
        self._arms(joint_state_from_msg(m.message))

    def _arms(self, state: Any) -> None:
        positions = dict(zip(state.names, np.asarray(state.positions, dtype=float),
                             strict=True))
        for arm in robot.ARMS:
            q = state.position_of(robot.ArmJointNames(arm).arm_joints)
            tcp = self.kinematics[arm].tcp_transform(q)[:3, 3]
            self._executed[arm].append(tcp)
            self.rec.log(f"world/traces/{arm}/executed", rr.LineStrips3D(
                [np.array(self._executed[arm])], colors=ARM_COLORS[arm], radii=0.003))
            if self.model is None or self.tf_topic:
                continue  # no robot drawn, or the TF tree places it (_tf_message)
            self._meshes()
            for link, matrix in self.model.link_transforms(arm, positions).items():
                self.rec.log(f"world/robot/{arm}/{link}", _transform(matrix))

    def _meshes(self) -> None:
        """The links' meshes, once (static: they move with their link's transform)."""
        if self._meshes_logged or self.model is None:
            return
        for arm in robot.ARMS:
            for mesh in self.model.meshes():
                self.rec.log(f"world/robot/{arm}/{mesh.link}/mesh", rr.Mesh3D(
                    vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                    vertex_normals=_vertex_normals(mesh.vertices, mesh.triangles),
                    albedo_factor=ROBOT_COLOR), static=True)
        self._meshes_logged = True

    # --- TF and markers ------------------------------------------------------------------

    def _tf_message(self, m: BagMessage) -> None:
        """/tf or /tf_static: into the buffer; then every link frame reachable from world
        placed where the tree puts it (the robot as a TF viewer draws it)."""
        self._at(m.timestamp_ns, self.step)
        for t in m.message.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            self._tf[t.child_frame_id] = FrameTransform(
                t.header.frame_id, t.child_frame_id,
                pose_to_matrix(np.array([tr.x, tr.y, tr.z]), np.array([r.x, r.y, r.z, r.w])))
        if self.model is None:
            return
        poses = tf_tree.world_poses(self._tf.values())
        self._meshes()
        for arm in robot.ARMS:
            for frame, link in self._link_frames[arm].items():
                if frame in poses:
                    self.rec.log(f"world/robot/{arm}/{link}", _transform(poses[frame]),
                                 rr.TransformAxes3D(axis_length=LINK_AXIS_LENGTH))

    def _marker_array(self, m: BagMessage) -> None:
        self._at(m.timestamp_ns, self.step)
        poses: dict[str, np.ndarray] | None = None
        for marker in m.message.markers:
            # A namespace's slashes nest (keypose/left -> world/markers/keypose/left).
            base = "/".join(["world/markers", *(_part(p) for p in marker.ns.split("/") if p)])
            if marker.action == MARKER_DELETEALL:
                self.rec.log("world/markers", rr.Clear(recursive=True))
                continue
            path = f"{base}/{marker.id}"
            if marker.action == MARKER_DELETE:
                self.rec.log(path, rr.Clear(recursive=True))
                continue
            frame = marker.header.frame_id
            if frame == WORLD_FRAME:
                in_world = np.eye(4)
            else:
                poses = poses if poses is not None else tf_tree.world_poses(self._tf.values())
                if frame not in poses:
                    self._skip(f"{m.topic} marker {marker.ns}/{marker.id}",
                               f"frame {frame!r} is not in the bag's TF tree")
                    continue
                in_world = poses[frame]
            p, q = marker.pose.position, marker.pose.orientation
            pose = in_world @ pose_to_matrix(np.array([p.x, p.y, p.z]),
                                             np.array([q.x, q.y, q.z, q.w]))
            c = marker.color
            color = [round(255 * v) for v in (c.r, c.g, c.b, c.a)]
            self.rec.log(path, self._marker_shape(marker, pose, color))

    @staticmethod
    def _marker_shape(marker: Any, pose: np.ndarray, color: list[int]) -> Any:
        """The Rerun archetype drawing one marker (posed in world) the way RViz would."""
        origin, scale = pose[:3, 3], marker.scale
        if marker.type == MARKER_ARROW:  # along the pose's x axis, scale.x long
            return rr.Arrows3D(origins=[origin], vectors=[pose[:3, 0] * scale.x],
                               colors=[color], radii=scale.y / 2)
        if marker.type == MARKER_SPHERE:
            return rr.Points3D([origin], colors=[color], radii=scale.x / 2)
        if marker.type == MARKER_TEXT:
            return rr.Points3D([origin], colors=[color], radii=0.002, labels=[marker.text],
                               show_labels=True)
        if marker.type == MARKER_LINE_STRIP:
            points = np.array([[p.x, p.y, p.z] for p in marker.points]).reshape(-1, 3)
            points = points @ pose[:3, :3].T + origin
            return rr.LineStrips3D([points], colors=[color], radii=scale.x / 2)
        return rr.Clear(recursive=False)  # a marker type bi3d does not publish

    def _trajectory(self, m: BagMessage) -> None:
        traj = trajectory_from_msg(m.message)
        self._at(m.timestamp_ns, self.step)
        index = {n: i for i, n in enumerate(traj.joint_names)}
        for arm in robot.ARMS:
            names = robot.ArmJointNames(arm).arm_joints
            if not all(n in index for n in names):
                continue  # a one-arm trajectory leaves the other arm's path as it was
            cols = [index[n] for n in names]
            path = np.array([self.kinematics[arm].tcp_transform(q)[:3, 3]
                             for q in traj.positions[:, cols]])
            self.rec.log(f"world/traces/{arm}/planned", rr.LineStrips3D(
                [path], colors=(*ARM_COLORS[arm], 110), radii=0.0015))

    # --- keyposes ----------------------------------------------------------------------

    def _keypose(self, m: BagMessage) -> None:
        kp = keypose_from_msg(m.message)
        self.step = int(kp.step)
        self._at(m.timestamp_ns, self.step)
        for i, arm in enumerate(robot.ARMS):
            pose, open_, ignore = kp.poses[i], kp.gripper_open[i], kp.ignore_collision[i]
            color = OPEN_COLOR if open_ else CLOSED_COLOR
            path = f"world/keyposes/{arm}"
            self.rec.log(path, _pose_transform(pose.position, pose.orientation_xyzw),
                         rr.TransformAxes3D(axis_length=0.1))
            self.rec.log(f"{path}/gripper", rr.LineStrips3D(
                gripper_glyph(open_), colors=color, radii=0.005))
            # The label sits up the approach axis, behind the stem, so its box does not
            # hide the glyph it names.
            self.rec.log(f"{path}/label", rr.Points3D(
                [LABEL_OFFSET], colors=color, radii=0.006,
                labels=[keypose_label(arm, kp.step, open_, ignore)], show_labels=True))
            self._keyposes[arm].append((pose.position, open_))
            positions = np.array([p for p, _ in self._keyposes[arm]])
            self.rec.log(f"world/keypose_path/{arm}", rr.Points3D(
                positions, radii=0.006,
                colors=[OPEN_COLOR if o else CLOSED_COLOR for _, o in self._keyposes[arm]]))
            self.rec.log(f"world/keypose_path/{arm}/line", rr.LineStrips3D(
                [positions], colors=(*ARM_COLORS[arm], 140), radii=0.0015))

    # --- statuses ----------------------------------------------------------------------

    def _plan_status(self, m: BagMessage) -> None:
        msg = m.message
        self._at(m.timestamp_ns, msg.step)
        text = (f"step {msg.step}: {_code(codes.PlanStatusCode, msg.error_code)}"
                f"{msg.error_msg} (planning {msg.planning_time * 1e3:.0f} ms, trajectory "
                f"{msg.trajectory_duration:.2f} s)")
        self.rec.log("status/plan", rr.TextLog(text, level="INFO" if msg.error_code == 0
                                                else "ERROR"))

    def _policy_status(self, m: BagMessage) -> None:
        msg = m.message
        self._at(m.timestamp_ns, msg.step)
        state = codes.name_of(codes.PolicyState, msg.state, f"state {msg.state}")
        text = (f"step {msg.step}: {state}: {_code(codes.PolicyErrorCode, msg.error_code)}"
                f"{msg.error_msg} (inference {msg.inference_time:.2f} s, "
                f"{msg.policy_name or 'no policy'})")
        self.rec.log("status/policy", rr.TextLog(text, level="INFO" if msg.error_code == 0
                                                  else "ERROR"))

    def _episode_status(self, m: BagMessage) -> None:
        msg = m.message
        self.step = max(self.step, int(msg.step))
        self._at(m.timestamp_ns, msg.step)
        state = codes.name_of(codes.EpisodeState, msg.state, f"state {msg.state}")
        text = (f"step {msg.step}/{msg.step_limit}: {state}: "
                f"{_code(codes.EpisodeErrorCode, msg.error_code)}{msg.error_msg}")
        if msg.state == codes.EpisodeState.ERROR or msg.error_code != 0:
            level = "ERROR"
        elif msg.state == codes.EpisodeState.STEP_LIMIT:
            level = "WARN"
        else:
            level = "INFO"
        self.rec.log("status/episode", rr.TextLog(text, level=level))


def _code(enum: Any, value: int) -> str:
    """``"IK_FAILED: "`` for an error code, nothing for NONE (the text says "ok")."""
    return "" if value == 0 else f"{codes.name_of(enum, value, f'code {value}')}: "


def episode_document(bag: Path) -> str:
    """Markdown of the bag's metadata (task, seed, outcome ...) for the ``episode`` entity."""
    meta = bag_metadata(bag)
    lines = [f"# {bag.name}", ""] + [f"- **{k}**: {v}" for k, v in sorted(meta.items())]
    return "\n".join(lines) + "\n"


def blueprint(cameras: Sequence[str]) -> Any:
    """The layout: the 3D scene (cameras, cloud, arms, keyposes; not the depth images,
    whose own projection would double the cloud) beside each camera's RGB and depth, the
    status log under the scene, the step timeline following the end (collapsed to its
    scrubber; expand it to see every entity's events)."""
    _require_rerun()
    cams = [_part(c) for c in cameras]
    scene = rrb.Spatial3DView(
        origin="world", name="scene",
        contents=["+ $origin/**", *[f"- $origin/cameras/{c}/depth" for c in cams]],
        # From the front right, above the table: both arms, the tray area and the front
        # and shoulder cameras in view.
        eye_controls=rrb.EyeControls3D(position=(1.3, -1.0, 1.35),
                                       look_target=(0.4, 0.0, 0.74), eye_up=(0.0, 0.0, 1.0)))
    rgb = [rrb.Spatial2DView(origin=f"world/cameras/{c}", contents=["+ $origin/rgb"],
                             name=f"{c} rgb") for c in cams]
    depth = [rrb.Spatial2DView(origin=f"world/cameras/{c}", contents=["+ $origin/depth"],
                               name=f"{c} depth") for c in cams]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, rrb.TextLogView(origin="status", name="status"),
                         row_shares=[3, 1]),
            rrb.Vertical(rrb.Grid(*rgb, name="rgb"), rrb.Grid(*depth, name="depth")),
            column_shares=[3, 2]),
        rrb.TimePanel(timeline=STEP, play_state="following", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def new_recording(recording_id: str) -> Any:
    """A RecordingStream for one bag, without Rerun's conversion-time timelines."""
    _require_rerun()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def log_bag(bag: Path | str, rec: Any, options: ViewOptions | None = None) -> BagSummary:
    """Log every message of ``bag`` into ``rec``; returns what was logged and skipped."""
    bag = Path(bag)
    topics = bag_topics(bag)
    logger = BagLogger(rec, options,
                       joint_states_topic=any(t == JOINT_STATE for t, _ in topics.values()),
                       tf_topic=TF_TOPIC in topics)
    logger.summary.bag = bag
    rec.log("episode", rr.TextDocument(episode_document(bag), media_type="text/markdown"),
            static=True)
    for m in read_bag(bag):
        logger.log(m)
    return logger.summary


def resolve_bags(paths: Sequence[str]) -> list[Path]:
    """Bag directories from the arguments: a bag, a folder of bags, or a bag's ``.mcap``.
    Raises ``FileNotFoundError`` saying which argument is not one."""
    out: list[Path] = []
    for arg in paths:
        p = Path(arg)
        if p.is_file() and p.suffix == ".mcap" and (p.parent / "metadata.yaml").is_file():
            out.append(p.parent)
        elif (p / "metadata.yaml").is_file():
            out.append(p)
        elif p.is_dir() and (found := sorted(d for d in p.iterdir()
                                             if (d / "metadata.yaml").is_file())):
            out.extend(found)
        elif not p.exists():
            raise FileNotFoundError(f"{arg}: no such file or folder")
        else:
            raise FileNotFoundError(
                f"{arg} is not a bag: expected a bag folder (with metadata.yaml and an .mcap), "
                "its .mcap file, or a folder of bags")
    return out


def save_paths(bags: Sequence[Path], save: Path) -> list[Path]:
    """Where each bag's recording goes: ``save`` itself for one bag given as ``*.rrd``,
    otherwise ``save/<bag name>.rrd`` (a folder)."""
    if save.suffix == ".rrd":
        if len(bags) != 1:
            raise ValueError(f"--save {save} names one file but {len(bags)} bags were given: "
                             "pass a folder to get one .rrd per bag")
        return [save]
    return [save / f"{b.name}.rrd" for b in bags]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="bi3d_view",
        description="Log episode bags to Rerun: cameras, fused point cloud, predicted "
                    "keyposes, the arms and their end-effector traces, and the statuses, on "
                    "the bag's time and step timelines. Needs the 'view' extra (rerun-sdk).")
    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="a bag folder, its .mcap file, or a folder of bags")
    p.add_argument("--save", type=Path, metavar="OUT",
                   help="write the recording to OUT.rrd (one bag) or one .rrd per bag into "
                        "the folder OUT; open with `rerun OUT.rrd`")
    p.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer on 127.0.0.1 (only) until Ctrl-C")
    p.add_argument("--web-port", type=int, default=9090, help="web viewer HTTP port (9090)")
    p.add_argument("--grpc-port", type=int, default=9876,
                   help="port the web viewer reads the recordings from (9876)")
    p.add_argument("--cloud-stride", type=int, default=1, metavar="N",
                   help="keep every N-th pixel per direction in the point cloud (1: all)")
    p.add_argument("--no-crop", action="store_true",
                   help="keep every valid depth point, not only the policy's scene box "
                        f"{DEFAULT_BOUNDS}")
    p.add_argument("--no-robot", action="store_true",
                   help="draw the end-effector traces only, not the Panda links")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if rr is None:
        parser.error("rerun-sdk is not installed: pip install 'bi3d[view]' (rerun-sdk==0.41.0)")
    if args.save is None and not args.web:
        parser.error("nothing to do: give --save OUT.rrd (then `rerun OUT.rrd`) and/or --web")
    if args.cloud_stride < 1:
        parser.error("--cloud-stride must be >= 1")
    try:
        bags = resolve_bags(args.bags)
    except FileNotFoundError as e:
        parser.error(str(e))
    options = ViewOptions(cloud_stride=args.cloud_stride,
                          bounds=None if args.no_crop else DEFAULT_BOUNDS,
                          robot=not args.no_robot)
    tmp = None
    if args.save is None:
        tmp = Path(tempfile.mkdtemp(prefix="bi3d_view_"))
    try:
        try:
            outputs = save_paths(bags, args.save if args.save is not None else tmp)
        except ValueError as e:
            parser.error(str(e))
        for bag, out in zip(bags, outputs, strict=True):
            out.parent.mkdir(parents=True, exist_ok=True)
            rec = new_recording(bag.name)
            try:
                rec.save(out, default_blueprint=blueprint(_camera_names(bag)))
                summary = log_bag(bag, rec, options)
            except Exception as e:  # a bag rosbags cannot read: say which and why
                rec.disconnect()
                print(f"bi3d_view: {bag}: cannot read the bag: {type(e).__name__}: {e}",
                      file=sys.stderr)
                return 1
            rec.flush()
            rec.disconnect()
            counts = ", ".join(f"{n} {k}" for k, n in sorted(summary.logged.items()))
            print(f"{bag.name}: {counts}; steps 0..{summary.last_step}; "
                  f"{len(summary.skipped)} skipped -> {out if args.save else 'web'}")
            for text in summary.skipped[:10]:
                print(f"  skipped {text}", file=sys.stderr)
        if args.web:
            return _serve(outputs, args.web_port, args.grpc_port)
        return 0
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _camera_names(bag: Path) -> list[str]:
    """The first Observation's camera names (for the layout), in their order."""
    wanted = [t for t, (ty, _) in bag_topics(bag).items() if ty == OBSERVATION]
    if not wanted:  # (an empty topic list would read every message)
        return []
    for m in read_bag(bag, topics=wanted):
        return [c.name for c in m.message.cameras]
    return []


def _serve(rrd_files: Sequence[Path], web_port: int, grpc_port: int) -> int:
    """Run the Rerun CLI's web viewer on loopback until Ctrl-C (or SIGTERM)."""
    print(f"web viewer: {web_url(web_port, grpc_port)}  (Ctrl-C to stop)", flush=True)
    proc = start_web_server(rrd_files, web_port, grpc_port)
    previous = signal.signal(signal.SIGTERM, lambda *_: proc.terminate())
    try:
        return proc.wait()
    except KeyboardInterrupt:
        stop_web_server(proc)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
