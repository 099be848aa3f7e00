"""Task interface, keypose helpers and the registry used by ``make_task``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from bi3d.robot import TABLE_TOP_HEIGHT
from bi3d.sim.scene import BimanualScene
from bi3d.types import BimanualKeyposeData, Pose, SceneObjectState

TABLE_Z = TABLE_TOP_HEIGHT
COLOURS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.1, 0.1, 1.0),
    "green": (0.1, 0.7, 0.2, 1.0),
    "blue": (0.1, 0.25, 0.85, 1.0),
    "yellow": (0.9, 0.8, 0.1, 1.0),
    "purple": (0.55, 0.15, 0.7, 1.0),
    "orange": (0.95, 0.5, 0.1, 1.0),
}


def top_down(position, yaw: float = 0.0) -> Pose:
    """TCP pointing down (z = -world z). yaw 0: fingers close along world y."""
    rot = Rotation.from_euler("z", yaw) * Rotation.from_euler("x", np.pi)
    return Pose(np.asarray(position, dtype=float), rot.as_quat())


def side_grasp(position, approach, finger_axis) -> Pose:
    """TCP approaching along ``approach`` (its z) with fingers closing along ``finger_axis``."""
    z = np.asarray(approach, dtype=float)
    z /= np.linalg.norm(z)
    y = np.asarray(finger_axis, dtype=float)
    y = y - (y @ z) * z
    y /= np.linalg.norm(y)
    m = np.stack([np.cross(y, z), y, z], axis=1)
    return Pose(np.asarray(position, dtype=float), Rotation.from_matrix(m).as_quat())


def offset(pose: Pose, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Pose:
    """The same orientation, shifted in the world frame."""
    return Pose(pose.position + np.array([dx, dy, dz]), pose.orientation_xyzw.copy())


class KeyposeBuilder:
    """Accumulates both arms' keyposes; an arm left out keeps its last pose and gripper."""

    def __init__(self, scene: BimanualScene) -> None:
        self.poses = list(scene.tcp_poses())
        self.open = list(scene.gripper_open)
        self.keyposes: list[BimanualKeyposeData] = []

    def add(self, left: Pose | None = None, right: Pose | None = None,
            left_open: bool | None = None, right_open: bool | None = None,
            ignore_collision: tuple[bool, bool] = (False, False)) -> None:
        for a, (p, o) in enumerate(((left, left_open), (right, right_open))):
            if p is not None:
                self.poses[a] = p
            if o is not None:
                self.open[a] = o
        self.keyposes.append(BimanualKeyposeData(
            poses=(self.poses[0], self.poses[1]), gripper_open=(self.open[0], self.open[1]),
            ignore_collision=ignore_collision, step=len(self.keyposes), policy_name="expert"))


class Task(ABC):
    """One bimanual task: variations, instructions, objects, success and expert keyposes.

    ``reset`` rebuilds the scene and is the only source of randomness: all sampling uses
    ``self.rng = np.random.default_rng(seed)``, so (variation, seed) fixes the episode.
    """

    name: ClassVar[str]
    num_variations: ClassVar[int]
    settle_frames: ClassVar[int] = 20

    def __init__(self) -> None:
        self.scene: BimanualScene | None = None
        self.variation = 0
        self.seed = 0
        self.rng = np.random.default_rng(0)
        self.instruction = ""

    def reset(self, scene: BimanualScene, variation: int, seed: int) -> str:
        """Rebuild ``scene`` with this task's objects; returns the language instruction."""
        if not 0 <= variation < self.num_variations:
            raise ValueError(f"task {self.name!r} has variations 0..{self.num_variations - 1}, "
                             f"got {variation}")
        self.scene, self.variation, self.seed = scene, int(variation), int(seed)
        self.rng = np.random.default_rng([self.seed, self.variation])
        scene.build()
        self.build(scene)
        for _ in range(self.settle_frames):
            scene.step_frame()
        scene.frame = 0
        templates = self.instruction_templates(variation)
        self.instruction = templates[int(self.rng.integers(len(templates)))]
        return self.instruction

    def scene_objects(self) -> list[SceneObjectState]:
        """Collision primitives of the task's objects in the current physics state."""
        if self.scene is None:
            raise RuntimeError("call reset() first")
        return self.scene.scene_objects()

    @abstractmethod
    def build(self, scene: BimanualScene) -> None:
        """Add the objects of ``self.variation`` sampled with ``self.rng``."""

    @abstractmethod
    def instruction_templates(self, variation: int) -> list[str]:
        """Paraphrases of the instruction of ``variation``."""

    @abstractmethod
    def success(self, scene: BimanualScene) -> bool:
        """Whether the task is solved, read from the physics state."""

    @abstractmethod
    def expert_keyposes(self, scene: BimanualScene) -> list[BimanualKeyposeData]:
        """Both arms' keyposes that solve the episode from the state after ``reset``."""

    def jitter(self, scale: float) -> float:
        """A uniform offset in [-scale, scale] from the episode's generator."""
        return float(self.rng.uniform(-scale, scale))
