"""Five posed RGB-D cameras (six with the optional overhead one) and depth back-projection.

Poses are optical frames (x right, y down, z forward) in world. Fixed cameras look at the
shared workspace (the overhead one straight down, image up = +x, right = the right arm);
wrist cameras ride on each hand (``robot.URDF_HAND_LINK``) looking along
the approach axis. Depth is metric distance along the optical axis.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from bi3d import robot
from bi3d.geometry import matrix_to_pose, pose_to_matrix
from bi3d.sim.config import CameraConfig
from bi3d.types import CameraFrame, Pose

# Fixed cameras: (eye, look-at point) in world, metres; vertical field of view in degrees.
FIXED_CAMERAS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((1.45, 0.0, 1.35), (0.45, 0.0, 0.72)),
    "left_shoulder": ((0.05, 0.75, 1.35), (0.6, 0.0, 0.65)),
    "right_shoulder": ((0.05, -0.75, 1.35), (0.6, 0.0, 0.65)),
    # Optional (config.OPTIONAL_CAMERAS): 1.1 m above the table over the workspace centre,
    # so 55 deg take in the table top from one arm base to the other (about 1.1 m square).
    "overhead": ((0.475, 0.0, 1.75), (0.475, 0.0, 0.625)),
}
# Image-up direction where the default (world z) is parallel to the view axis.
FIXED_CAMERA_UP: dict[str, tuple[float, float, float]] = {"overhead": (1.0, 0.0, 0.0)}
FIXED_FOV_DEG = 55.0
WRIST_FOV_DEG = 75.0
# Wrist camera in the hand frame: behind the fingers, offset along hand x, looking along z.
WRIST_OFFSET = (0.06, 0.0, 0.02)
_RENDERERS = {"tiny": pb.ER_TINY_RENDERER, "opengl": pb.ER_BULLET_HARDWARE_OPENGL}
# Optical (z forward, y down) -> OpenGL camera (z backward, y up).
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> Pose:
    """Optical-frame pose at ``eye`` looking at ``target`` with image-up near ``up``."""
    eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Pose(eye, matrix_to_pose(_homogeneous(np.stack([x, y, z], axis=1), eye))[1])


def _homogeneous(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, pos
    return t


def intrinsics(size: int, fov_deg: float) -> np.ndarray:
    """Pinhole K (3, 3) of a square ``size`` image with vertical field of view ``fov_deg``."""
    f = (size / 2.0) / np.tan(np.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, size / 2.0], [0.0, f, size / 2.0], [0.0, 0.0, 1.0]])


def depth_to_world_points(frame: CameraFrame) -> np.ndarray:
    """Back-project every pixel of ``frame`` to world coordinates: (H*W, 3), row-major.

    Pixel (row v, column u) looks through its centre (u + 0.5, v + 0.5).
    """
    h, w = frame.depth.shape
    k = frame.intrinsics
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    z = frame.depth.astype(np.float64)
    pts = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z], axis=-1)
    t = pose_to_matrix(frame.pose.position, frame.pose.orientation_xyzw)
    return pts.reshape(-1, 3) @ t[:3, :3].T + t[:3, 3]


class Cameras:
    """Renders the configured cameras of one scene (``scene.client`` and its arms)."""

    def __init__(self, scene, config: CameraConfig | None = None) -> None:
        self.scene = scene
        self.config = config or scene.config.cameras

    def pose(self, name: str) -> Pose:
        """Optical-frame pose of camera ``name`` in world, now."""
        if name in FIXED_CAMERAS:
            return look_at(*FIXED_CAMERAS[name], up=FIXED_CAMERA_UP.get(name, (0.0, 0.0, 1.0)))
        arm = {"left_wrist": 0, "right_wrist": 1}[name]
        st = pb.getLinkState(self.scene.arm_ids[arm], robot.URDF_HAND_LINK,
                             computeForwardKinematics=True, physicsClientId=self.scene.client)
        hand = pose_to_matrix(np.array(st[4]), np.array(st[5]))
        # Optical x = hand y, y = -hand x... chosen so image "up" points away from the palm.
        rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        cam = hand @ _homogeneous(rot, np.array(WRIST_OFFSET))
        pos, quat = matrix_to_pose(cam)
        return Pose(pos, quat)

    def fov(self, name: str) -> float:
        return FIXED_FOV_DEG if name in FIXED_CAMERAS else WRIST_FOV_DEG

    def render(self, names: tuple[str, ...] | None = None) -> list[CameraFrame]:
        """Render ``names`` (default: the configured cameras) in that order."""
        return [self.render_one(n)[0] for n in (names or self.config.names)]

    def render_one(self, name: str, segmentation: bool = False
                   ) -> tuple[CameraFrame, np.ndarray | None]:
        """One camera; with ``segmentation`` also the (H, W) int body-id mask."""
        cfg, size = self.config, self.config.image_size
        pose = self.pose(name)
        world_gl = pose_to_matrix(pose.position, pose.orientation_xyzw) @ _OPTICAL_TO_GL
        view = np.linalg.inv(world_gl).T.reshape(-1).tolist()  # column-major for OpenGL
        proj = pb.computeProjectionMatrixFOV(self.fov(name), 1.0, cfg.near, cfg.far)
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth_buf, seg = pb.getCameraImage(
            size, size, view, proj, renderer=_RENDERERS[cfg.renderer], flags=flags,
            shadow=0, physicsClientId=self.scene.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)[:, :, :3].copy()
        d = np.asarray(depth_buf, dtype=np.float64).reshape(size, size)
        depth = (cfg.far * cfg.near / (cfg.far - (cfg.far - cfg.near) * d)).astype(np.float32)
        mask = (np.asarray(seg).reshape(size, size) & ((1 << 24) - 1)) if segmentation else None
        return CameraFrame(name, rgb, depth, intrinsics(size, self.fov(name)), pose), mask
