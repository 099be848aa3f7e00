"""Geometrically consistent synthetic demos (numpy ray casting), for tests and benchmarks.

A table with two coloured boxes (red on the left half, blue on the right) is rendered by
every camera as RGB + metric depth with exact intrinsics and poses; the expert keypose puts
each gripper top-down above its box, turned to the box's yaw. The instruction decides the
gripper state ("pick up" closes, "point at" keeps open).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bi3d.robot import TABLE_TOP_HEIGHT, all_joint_names
from bi3d.sim.config import DEPTH_FAR
from bi3d.types import (
    CAMERA_NAMES,
    BimanualKeyposeData,
    CameraFrame,
    JointStateData,
    ObservationData,
    Pose,
    Primitive,
    PrimitiveShape,
    SceneObjectState,
)

TABLE_X = (0.1, 1.1)
TABLE_Y = (-0.8, 0.8)
INSTRUCTIONS = {  # instruction -> gripper open at the keypose
    "pick up the red and the blue box": False,
    "point at the red and the blue box": True,
}
_COLORS = {
    "table": (150, 110, 70),
    "floor": (90, 90, 90),
    "red": (200, 30, 30),
    "blue": (30, 50, 200),
}


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of an optical frame (x right, y down, z forward) looking at target."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def intrinsics(size: int, fov_deg: float = 60.0) -> np.ndarray:
    f = (size / 2) / np.tan(np.radians(fov_deg) / 2)
    c = (size - 1) / 2
    return np.array([[f, 0, c], [0, f, c], [0, 0, 1.0]])


def render(
    eye: np.ndarray, R: np.ndarray, K: np.ndarray, size: int, boxes: list[dict]
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast (size, size, 3) uint8 RGB and (size, size) depth m (0 where nothing is hit).

    Depth stops at the sim cameras' far plane (``DEPTH_FAR``), as PyBullet's does: a
    consumer refuses depth beyond it (bi3d.policy.observation_check)."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    rays_cam = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # cam z = 1
    d = rays_cam @ R.T  # world directions; ray parameter t equals optical depth
    depth = np.full((size, size), np.inf)
    rgb = np.zeros((size, size, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        for height, name in ((TABLE_TOP_HEIGHT, "table"), (0.0, "floor")):
            t = (height - eye[2]) / d[..., 2]
            p = eye + t[..., None] * d
            hit = (t > 0) & (t < depth)
            if name == "table":
                hit &= (p[..., 0] > TABLE_X[0]) & (p[..., 0] < TABLE_X[1])
                hit &= (p[..., 1] > TABLE_Y[0]) & (p[..., 1] < TABLE_Y[1])
            depth[hit], rgb[hit] = t[hit], _COLORS[name]
        for box in boxes:  # slab test in the box frame
            Rb = Rotation.from_euler("z", box["yaw"]).as_matrix()
            o = (eye - box["center"]) @ Rb
            db = d @ Rb
            half = np.asarray(box["size"]) / 2
            t1, t2 = (-half - o) / db, (half - o) / db
            tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
            t_near, t_far = tmin.max(-1), tmax.min(-1)
            hit = (t_near <= t_far) & (t_near > 0) & (t_near < depth)
            face = tmin.argmax(-1)  # 2 = top face: brighter, a cue for the yaw
            shade = np.where(face == 2, 1.0, np.where(face == 0, 0.75, 0.55))
            depth[hit] = t_near[hit]
            rgb[hit] = np.asarray(_COLORS[box["color"]]) * shade[hit][:, None]
    depth[~np.isfinite(depth)] = 0.0
    depth = np.minimum(depth, DEPTH_FAR)
    return rgb.clip(0, 255).astype(np.uint8), depth.astype(np.float32)


def _down_pose(position: np.ndarray, yaw: float) -> Pose:
    """TCP pose pointing down (tool z = world -z), turned by ``yaw`` about world z."""
    rot = Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)
    return Pose(position, rot.as_quat())


def camera_poses(ee_poses: tuple[Pose, Pose]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Camera name -> (eye (3,), rotation (3, 3)) for the five standard cameras."""
    table_c = np.array([0.55, 0.0, TABLE_TOP_HEIGHT])
    eyes = {
        "front": (np.array([1.6, 0.0, 1.45]), table_c),
        "left_shoulder": (np.array([0.1, 0.75, 1.4]), table_c + np.array([0.1, -0.2, 0.0])),
        "right_shoulder": (np.array([0.1, -0.75, 1.4]), table_c + np.array([0.1, 0.2, 0.0])),
    }
    for arm, pose in zip(("left", "right"), ee_poses, strict=True):
        eye = pose.position + np.array([0.0, 0.0, 0.05])
        eyes[f"{arm}_wrist"] = (eye, eye + np.array([0.25, 0.0, -0.5]))
    return {name: (eye, look_at(eye, tgt)) for name, (eye, tgt) in eyes.items()}


def make_sample(
    seed: int,
    image_size: int = 128,
    cameras: tuple[str, ...] = CAMERA_NAMES,
    task: str = "synthetic_boxes",
) -> tuple[ObservationData, BimanualKeyposeData]:
    rng = np.random.default_rng(seed)
    boxes = []
    for color, y_range in (("red", (0.12, 0.4)), ("blue", (-0.4, -0.12))):
        size = rng.uniform(0.05, 0.1, 3)
        center = np.array(
            [rng.uniform(0.4, 0.75), rng.uniform(*y_range), TABLE_TOP_HEIGHT + size[2] / 2]
        )
        boxes.append(
            {
                "color": color,
                "size": size,
                "center": center,
                "yaw": rng.uniform(-np.pi / 2, np.pi / 2),
            }
        )
    instruction = list(INSTRUCTIONS)[int(rng.integers(len(INSTRUCTIONS)))]
    ee = tuple(
        _down_pose(
            np.array([rng.uniform(0.3, 0.6), sign * rng.uniform(0.2, 0.45), rng.uniform(0.9, 1.1)]),
            rng.uniform(-1, 1),
        )
        for sign in (1, -1)
    )
    K = intrinsics(image_size)
    frames = []
    poses = camera_poses(ee)
    for name in cameras:
        eye, R = poses[name]
        rgb, depth = render(eye, R, K, image_size, boxes)
        frames.append(
            CameraFrame(name, rgb, depth, K.copy(), Pose(eye, Rotation.from_matrix(R).as_quat()))
        )
    names = all_joint_names()
    obs = ObservationData(
        episode_id=f"synthetic-{seed}",
        step=0,
        task=task,
        variation=0,
        instruction=instruction,
        cameras=frames,
        joint_state=JointStateData(names, np.zeros(len(names))),
        ee_poses=ee,
        gripper_open=(True, True),
        objects=[
            SceneObjectState(
                f"{b['color']}_box",
                Pose(b["center"], Rotation.from_euler("z", b["yaw"]).as_quat()),
                [Primitive(PrimitiveShape.BOX, tuple(b["size"]), Pose.identity())],
            )
            for b in boxes
        ],
    )
    targets = tuple(
        _down_pose(b["center"] + [0.0, 0.0, b["size"][2] / 2 + 0.02], b["yaw"]) for b in boxes
    )
    opened = INSTRUCTIONS[instruction]
    target = BimanualKeyposeData(
        poses=targets,
        gripper_open=(opened, opened),
        ignore_collision=(False, False),
        episode_id=obs.episode_id,
        step=0,
    )
    return obs, target


def make_samples(
    n: int, seed: int = 0, image_size: int = 128, cameras: tuple[str, ...] = CAMERA_NAMES
) -> list[tuple[ObservationData, BimanualKeyposeData]]:
    return [make_sample(seed + i, image_size, cameras) for i in range(n)]
