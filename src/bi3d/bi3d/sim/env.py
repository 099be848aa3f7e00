"""``BimanualSim``: the one object the ROS sim bridge drives (scene + cameras + task).

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=128)))
    instruction = sim.reset("lift_tray", variation=0, seed=3)
    obs = sim.observation(episode_id="ep0", step=0)
    sim.execute(trajectory)          # JointTrajectoryData; raises TrajectoryError
    done = sim.success()
"""

from __future__ import annotations

from collections.abc import Callable

from bi3d.sim.cameras import Cameras
from bi3d.sim.config import SceneConfig
from bi3d.sim.execution import execute_trajectory, validate_trajectory
from bi3d.sim.expert import Demo, Expert
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import TASKS, Task, make_task
from bi3d.types import (
    BimanualKeyposeData,
    JointTrajectoryData,
    ObservationData,
    SceneObjectState,
)


class BimanualSim:
    """A scene with cameras and the current task episode."""

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.scene = BimanualScene(config)
        self.cameras = Cameras(self.scene)
        self.task: Task | None = None
        self.instruction = ""
        self._expert: Expert | None = None

    @staticmethod
    def task_names() -> list[str]:
        return sorted(TASKS)

    @staticmethod
    def num_variations(task: str) -> int:
        """Variations of ``task``; ``ValueError`` lists valid task names."""
        return make_task(task).num_variations

    def reset(self, task: str, variation: int, seed: int) -> str:
        """Start an episode; returns its instruction. Bad task/variation -> ``ValueError``."""
        t = make_task(task)
        self.instruction = t.reset(self.scene, variation, seed)
        self.task = t
        return self.instruction

    def _task(self) -> Task:
        if self.task is None:
            raise RuntimeError("no episode: call reset(task, variation, seed) first")
        return self.task

    def observation(self, episode_id: str = "", step: int = 0) -> ObservationData:
        """Render all configured cameras and read the robot and object state."""
        t = self._task()
        s = self.scene
        return ObservationData(
            episode_id=episode_id, step=step, task=t.name, variation=t.variation,
            instruction=self.instruction, cameras=self.cameras.render(),
            joint_state=s.joint_state(), ee_poses=s.tcp_poses(), gripper_open=s.gripper_open,
            objects=s.scene_objects(), stamp=s.frame * s.config.frame_dt)

    def validate(self, trajectory: JointTrajectoryData) -> None:
        """Raise ``TrajectoryError`` (with ``.code``) without touching the scene; the first
        point is checked against the arms' current joints."""
        validate_trajectory(trajectory, self.scene.joint_positions())

    def execute(self, trajectory: JointTrajectoryData) -> int:
        """Execute arms + grippers until at rest; returns control frames simulated."""
        self._task()
        return execute_trajectory(self.scene, trajectory)

    def success(self) -> bool:
        return self._task().success(self.scene)

    def scene_objects(self) -> list[SceneObjectState]:
        return self.scene.scene_objects()

    def expert_keyposes(self) -> list[BimanualKeyposeData]:
        """The scripted expert's keyposes from the current state (call right after reset)."""
        return self._task().keyposes(self.scene)

    def expert_demo(self, task: str, variation: int, seed: int,
                    before_keypose: Callable[[int, BimanualKeyposeData], None] | None = None
                    ) -> Demo:
        """Reset and run the scripted expert (dense demo); leaves the scene at its end.

        ``before_keypose(k, keypose)`` runs at rest before each keypose; ``observation()``
        works inside it (demo recording renders there).
        """
        if self._expert is None:
            self._expert = Expert(self.scene)
        expert = self._expert

        def enter_episode(k: int, kp: BimanualKeyposeData) -> None:
            self.task, self.instruction = expert.task, expert.task.instruction
            before_keypose(k, kp)

        demo = expert.run(task, variation, seed,
                          enter_episode if before_keypose is not None else None)
        self.task, self.instruction = expert.task, demo.instruction
        return demo

    def close(self) -> None:
        if self._expert is not None:
            self._expert.close()  # also closes the scene
        else:
            self.scene.close()
