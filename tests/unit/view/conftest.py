"""A small episode bag written without ROS: rosbags messages of the bi3d typestore, built
from the synthetic ray-cast scenes (``bi3d.policy.synthetic``: exact depth, intrinsics and
camera poses), so the viewer's output can be checked against known geometry."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bi3d import robot
from bi3d.data.bags import BagWriter, bi3d_typestore
from bi3d.policy.synthetic import make_sample
from bi3d.types import ObservationData, Pose

CAMERAS = ("front", "left_shoulder")
IMAGE_SIZE = 32
T0 = 1_700_000_000 * 10**9  # bag log time of the first message, ns


class _Msgs:
    """Builders of rosbags message objects by type name, with the fields the tests set."""

    def __init__(self) -> None:
        self.store = bi3d_typestore()

    def __call__(self, type_name: str, **fields: Any) -> Any:
        return self.store.types[type_name](**fields)

    def header(self, stamp_ns: int = 0, frame_id: str = "world") -> Any:
        return self("std_msgs/msg/Header", frame_id=frame_id, stamp=self(
            "builtin_interfaces/msg/Time", sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9))

    def pose(self, p: Pose) -> Any:
        x, y, z = (float(v) for v in p.position)
        qx, qy, qz, qw = (float(v) for v in p.orientation_xyzw)
        return self("geometry_msgs/msg/Pose",
                    position=self("geometry_msgs/msg/Point", x=x, y=y, z=z),
                    orientation=self("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw))

    def image(self, array: np.ndarray, encoding: str, frame: str) -> Any:
        h, w = array.shape[:2]
        data = np.ascontiguousarray(array).view(np.uint8).reshape(-1)
        return self("sensor_msgs/msg/Image", header=self.header(0, frame), height=h, width=w,
                    encoding=encoding, is_bigendian=0, step=data.size // h, data=data)

    def joint_state(self, names: list[str], positions: np.ndarray) -> Any:
        return self("sensor_msgs/msg/JointState", header=self.header(0, ""), name=list(names),
                    position=np.asarray(positions, dtype=np.float64),
                    velocity=np.zeros(0), effort=np.zeros(0))

    def observation(self, obs: ObservationData) -> Any:
        views = []
        for cam in obs.cameras:
            frame = f"{cam.name}_optical"
            h, w = cam.depth.shape
            info = self("sensor_msgs/msg/CameraInfo", header=self.header(0, frame), height=h,
                        width=w, distortion_model="plumb_bob", d=np.zeros(5),
                        k=cam.intrinsics.reshape(-1).astype(np.float64), r=np.eye(3).reshape(-1),
                        p=np.zeros(12), binning_x=0, binning_y=0,
                        roi=self("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0,
                                 height=0, width=0, do_rectify=False))
            views.append(self("bi3d_msgs/msg/CameraView", name=cam.name,
                              rgb=self.image(cam.rgb, "rgb8", frame),
                              depth=self.image(cam.depth.astype("<f4"), "32FC1", frame),
                              info=info, pose=self.pose(cam.pose)))
        objects = []
        for o in obs.objects:
            objects.append(self(
                "bi3d_msgs/msg/SceneObject", name=o.name, pose=self.pose(o.pose),
                primitives=[self("shape_msgs/msg/SolidPrimitive", type=int(p.shape),
                                 dimensions=np.array(p.dimensions, dtype=np.float64),
                                 polygon=self("geometry_msgs/msg/Polygon", points=[]))
                            for p in o.primitives],
                primitive_poses=[self.pose(p.pose) for p in o.primitives], attached_to=0))
        return self("bi3d_msgs/msg/Observation", header=self.header(), episode_id=obs.episode_id,
                    step=obs.step, task=obs.task, variation=obs.variation,
                    instruction=obs.instruction, cameras=views,
                    joint_state=self.joint_state(obs.joint_state.names,
                                                 obs.joint_state.positions),
                    left_ee_pose=self.pose(obs.ee_poses[0]),
                    right_ee_pose=self.pose(obs.ee_poses[1]),
                    left_open=True, right_open=True, objects=objects)


@dataclass
class SyntheticBag:
    """The bag and what went into it (for the tests' expectations)."""

    path: Path
    observations: list[ObservationData]
    keyposes: list[Any]  # BimanualKeypose rosbags messages, one per step
    joint_positions: list[np.ndarray]  # every JointState's positions, in order
    planned: list[np.ndarray]  # each step's JointTrajectory positions (points, 14)


def home(offset: float = 0.0) -> np.ndarray:
    """Both arms at the Panda home pose (plus ``offset`` on every arm joint), fingers open."""
    arm = np.concatenate([robot.JOINT_HOME + offset, robot.JOINT_HOME + offset])
    return np.concatenate([arm, np.full(4, robot.FINGER_OPEN_WIDTH)])


def write_synthetic_bag(path: Path, steps: int = 2) -> SyntheticBag:
    """An episode of ``steps`` steps, each: observation, two joint states, keypose, plan
    status (step 1's is IK_FAILED), policy status, trajectory, then the episode status."""
    m = _Msgs()
    names = robot.all_joint_names()
    t = T0
    observations, keyposes, joints, planned = [], [], [], []
    with BagWriter(path, {"task": "synthetic_boxes", "seed": "3", "episode_id": "syn-3"}) as bag:
        def put(topic: str, type_name: str, msg: Any) -> None:
            nonlocal t
            t += 10_000_000  # 10 ms apart
            bag.write(f"/bi3d/{topic}", type_name, t, msg)

        put("episode_status", "bi3d_msgs/msg/EpisodeStatus", m(
            "bi3d_msgs/msg/EpisodeStatus", header=m.header(), episode_id="syn-3",
            task="synthetic_boxes", variation=0, seed=3, step=0, step_limit=steps, state=1,
            success=False, error_code=0, error_msg="running", render_time=0.0,
            execute_time=0.0))
        for step in range(steps):
            obs, target = make_sample(3 + step, image_size=IMAGE_SIZE, cameras=CAMERAS)
            obs.step, obs.episode_id = step, "syn-3"
            obs.joint_state.positions = home(0.1 * step)
            observations.append(obs)
            put("observation", "bi3d_msgs/msg/Observation", m.observation(obs))
            for k in range(2):
                q = home(0.1 * step + 0.05 * k)
                joints.append(q)
                put("joint_states", "sensor_msgs/msg/JointState", m.joint_state(names, q))
            kp = m("bi3d_msgs/msg/BimanualKeypose", header=m.header(), episode_id="syn-3",
                   step=step, left_pose=m.pose(target.poses[0]),
                   right_pose=m.pose(target.poses[1]), left_open=step == 0, right_open=True,
                   left_ignore_collision=False, right_ignore_collision=step == 1,
                   policy_name="synthetic")
            keyposes.append(kp)
            put("keypose", "bi3d_msgs/msg/BimanualKeypose", kp)
            put("policy_status", "bi3d_msgs/msg/PolicyStatus", m(
                "bi3d_msgs/msg/PolicyStatus", header=m.header(), state=1,
                policy_name="synthetic", checkpoint="", episode_id="syn-3", step=step,
                error_code=0, error_msg="ok", inference_time=0.25))
            failed = step == 1
            put("plan_status", "bi3d_msgs/msg/PlanStatus", m(
                "bi3d_msgs/msg/PlanStatus", header=m.header(), episode_id="syn-3", step=step,
                error_code=2 if failed else 0,
                error_msg="left arm: no IK solution" if failed else "ok",
                planning_time=0.012, trajectory_duration=0.0 if failed else 1.5))
            if not failed:
                path_q = np.stack([home(0.1 * step + 0.02 * i)[:14] for i in range(4)])
                planned.append(path_q)
                put("joint_trajectory", "trajectory_msgs/msg/JointTrajectory", m(
                    "trajectory_msgs/msg/JointTrajectory", header=m.header(),
                    joint_names=robot.arm_joint_names(),
                    points=[m("trajectory_msgs/msg/JointTrajectoryPoint", positions=q,
                              velocities=np.zeros(0), accelerations=np.zeros(0),
                              effort=np.zeros(0),
                              time_from_start=m("builtin_interfaces/msg/Duration",
                                                sec=i, nanosec=0))
                            for i, q in enumerate(path_q)]))
        put("episode_status", "bi3d_msgs/msg/EpisodeStatus", m(
            "bi3d_msgs/msg/EpisodeStatus", header=m.header(), episode_id="syn-3",
            task="synthetic_boxes", variation=0, seed=3, step=steps, step_limit=steps,
            state=3, success=False, error_code=0, error_msg="step limit reached",
            render_time=0.0, execute_time=0.0))
    return SyntheticBag(path, observations, keyposes, joints, planned)


@pytest.fixture(scope="module")
def synthetic_bag(tmp_path_factory: pytest.TempPathFactory) -> SyntheticBag:
    return write_synthetic_bag(tmp_path_factory.mktemp("view") / "syn-3")
