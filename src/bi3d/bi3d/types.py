"""Plain-numpy data types shared by the sim, planner, policy and the ROS conversions.

They mirror the bi3d_msgs messages one to one, so ``bi3d_ros.conversions`` is the only
place that maps between them. Poses are ``(position (3,), quaternion xyzw (4,))`` in the
world frame; arrays of both arms are ordered left, then right.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

CAMERA_NAMES: tuple[str, ...] = (
    "front",
    "left_shoulder",
    "right_shoulder",
    "left_wrist",
    "right_wrist",
)


@dataclass
class Pose:
    """A rigid pose in the world frame: position (3,) m and unit quaternion xyzw (4,)."""

    position: np.ndarray
    orientation_xyzw: np.ndarray

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=np.float64).reshape(3)
        self.orientation_xyzw = np.asarray(self.orientation_xyzw, dtype=np.float64).reshape(4)

    @classmethod
    def identity(cls) -> Pose:
        return cls(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))


@dataclass
class CameraFrame:
    """One posed RGB-D view.

    rgb: (H, W, 3) uint8. depth: (H, W) float32 metres along the optical axis.
    intrinsics: (3, 3) pinhole matrix K. pose: optical frame (x right, y down, z forward)
    in world.
    """

    name: str
    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: np.ndarray
    pose: Pose


class PrimitiveShape(IntEnum):
    """Values match shape_msgs/SolidPrimitive."""

    BOX = 1
    SPHERE = 2
    CYLINDER = 3


@dataclass
class Primitive:
    """A collision primitive in its object's body frame.

    dimensions follow shape_msgs/SolidPrimitive: BOX (x, y, z) full extents m,
    SPHERE (radius,), CYLINDER (height, radius).
    """

    shape: PrimitiveShape
    dimensions: tuple[float, ...]
    pose: Pose


class Attachment(IntEnum):
    """Which hand holds an object; values match bi3d_msgs/SceneObject.ATTACHED_*."""

    NONE = 0
    LEFT = 1
    RIGHT = 2


@dataclass
class SceneObjectState:
    """A scene object as collision geometry: primitives rigidly fixed to a body pose."""

    name: str
    pose: Pose
    primitives: list[Primitive]
    attached_to: Attachment = Attachment.NONE


@dataclass
class JointStateData:
    """Joint names with positions (rad or m) and velocities, in the same order."""

    names: list[str]
    positions: np.ndarray
    velocities: np.ndarray | None = None

    def position_of(self, names: list[str]) -> np.ndarray:
        """Positions of ``names`` in that order; ``KeyError`` names a missing joint."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise KeyError(f"joint state lacks joints {missing}")
        return np.asarray(self.positions, dtype=np.float64)[[index[n] for n in names]]


@dataclass
class ObservationData:
    """Everything one policy step needs (mirror of bi3d_msgs/Observation)."""

    episode_id: str
    step: int
    task: str
    variation: int
    instruction: str
    cameras: list[CameraFrame]
    joint_state: JointStateData
    ee_poses: tuple[Pose, Pose]  # left, right tool-centre points
    gripper_open: tuple[bool, bool]  # left, right
    objects: list[SceneObjectState] = field(default_factory=list)
    stamp: float = 0.0  # seconds of sim time


@dataclass
class BimanualKeyposeData:
    """The next keypose of both arms (mirror of bi3d_msgs/BimanualKeypose)."""

    poses: tuple[Pose, Pose]  # left, right tool-centre-point targets
    gripper_open: tuple[bool, bool]
    ignore_collision: tuple[bool, bool]
    episode_id: str = ""
    step: int = 0
    policy_name: str = ""
    stamp: float = 0.0


@dataclass
class JointTrajectoryData:
    """A joint trajectory for both arms and fingers (mirror of trajectory_msgs/JointTrajectory).

    positions, velocities, accelerations: (T, J) with J = len(joint_names).
    times: (T,) seconds from start, strictly increasing, times[0] == 0.
    """

    joint_names: list[str]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None
