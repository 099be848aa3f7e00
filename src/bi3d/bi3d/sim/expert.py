"""Scripted expert: drive both arms through a task's keyposes and record a dense demo."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bi3d.sim.motion import CartesianIKMotion, MotionError, MotionGenerator, MotionSegment
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import Task, make_task
from bi3d.types import BimanualKeyposeData

STOP_VELOCITY = 0.02  # rad/s: both arms count as stopped below this (all 14 joints)
MOVING_VELOCITY = 0.06  # rad/s: ... and as moving above this (hysteresis)
SETTLE_MAX_FRAMES = 90
GRIPPER_FRAMES = 24  # frames the arms hold still while a gripper opens or closes


@dataclass
class Demo:
    """One expert episode, densely recorded at the scene's control rate (T frames).

    joint_positions, joint_velocities: (T, 14); finger_positions: (T, 4);
    gripper_open: (T, 2) bool commanded state; tcp_poses: (T, 2, 7) position + xyzw;
    times: (T,) s. keypose_frames[k] is the frame at which keyposes[k] is reached
    (the first frame with its gripper command when that changes the gripper).
    """

    task: str
    variation: int
    seed: int
    instruction: str
    times: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    finger_positions: np.ndarray
    gripper_open: np.ndarray
    tcp_poses: np.ndarray
    keyposes: list[BimanualKeyposeData]
    keypose_frames: list[int]
    success: bool
    error: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.times.shape[0])


@dataclass
class _Recorder:
    scene: BimanualScene
    rows: dict[str, list[np.ndarray]] = field(default_factory=lambda: {
        k: [] for k in ("q", "qd", "f", "g", "tcp")})

    def record(self) -> None:
        s = self.scene
        self.rows["q"].append(s.joint_positions())
        self.rows["qd"].append(s.joint_velocities())
        self.rows["f"].append(s.finger_positions())
        self.rows["g"].append(np.array(s.gripper_open))
        self.rows["tcp"].append(np.stack([np.concatenate([p.position, p.orientation_xyzw])
                                          for p in s.tcp_poses()]))

    def __len__(self) -> int:
        return len(self.rows["q"])


def execute_segment(scene: BimanualScene, segment: MotionSegment,
                    on_frame: Callable[[], None] | None = None) -> int:
    """Track a dense segment until both arms stop, then apply its gripper command.

    The arms count as arrived at the first frame where all joint speeds drop below
    ``STOP_VELOCITY`` after having exceeded ``MOVING_VELOCITY`` (the rule keypose
    discovery uses); the rest of the min-jerk tail (< 1 mrad) is skipped. ``on_frame`` is
    called after every control frame. Returns the number of frames until arrival.
    """
    n = 0
    moving = False

    def frame() -> bool:
        nonlocal n, moving
        scene.step_frame()
        n += 1
        if on_frame is not None:
            on_frame()
        speed = float(np.max(np.abs(scene.joint_velocities())))
        if speed > MOVING_VELOCITY:
            moving = True
        return moving and speed < STOP_VELOCITY

    arrived = False
    for q, qd in zip(segment.positions, segment.velocities, strict=True):
        scene.set_arm_targets(q, qd)
        if frame():
            arrived = True
            break
    scene.set_arm_targets(segment.positions[-1])
    for _ in range(SETTLE_MAX_FRAMES):
        if arrived:
            break
        if not moving and float(np.max(np.abs(scene.joint_velocities()))) < STOP_VELOCITY:
            break
        arrived = frame()
    arrival = n
    changed = [a for a in range(2) if segment.gripper_open[a] != scene.gripper_open[a]]
    for a in changed:
        scene.set_gripper(a, segment.gripper_open[a])
    if changed:
        for _ in range(GRIPPER_FRAMES):
            frame()
    return arrival


class Expert:
    """Runs tasks' scripted keyposes through a ``MotionGenerator`` (default: Cartesian IK
    with the planner's IK, so every keypose it reaches is one the planner accepts)."""

    def __init__(self, scene: BimanualScene | None = None,
                 motion: MotionGenerator | None = None) -> None:
        self.scene = scene or BimanualScene()
        self.motion = motion or CartesianIKMotion()
        self.task: Task | None = None

    def close(self) -> None:
        self.scene.close()

    def run(self, task_name: str, variation: int, seed: int,
            before_keypose: Callable[[int, BimanualKeyposeData], None] | None = None) -> Demo:
        """Reset ``task_name`` at (variation, seed), execute its expert, record the demo.

        ``before_keypose(k, keypose)`` runs with the arms at rest before keypose k is
        executed: where demo recording renders the observation that keypose answers.
        """
        scene = self.scene
        task = make_task(task_name)
        instruction = task.reset(scene, variation, seed)
        self.task = task  # the episode's task object (its success() reads this scene)
        keyposes = task.keyposes(scene)
        rec = _Recorder(scene)
        rec.record()  # frame 0: the state the first observation sees
        frames: list[int] = []
        error = ""
        for k, kp in enumerate(keyposes):
            if before_keypose is not None:
                before_keypose(k, kp)
            try:
                seg = self.motion.plan(scene.joint_positions(), kp, scene.config.frame_dt)
            except MotionError as exc:
                error = str(exc)
                break
            changes = kp.gripper_open != scene.gripper_open
            n0 = len(rec) - 1
            arrival = execute_segment(scene, seg, rec.record)
            # The keypose frame is the one where both arms stopped, or the next one (the
            # first carrying the new gripper command) when the gripper changes.
            frames.append(n0 + arrival + (1 if changes else 0))
        ok = (not error) and task.success(scene)
        r = rec.rows
        return Demo(task_name, variation, seed, instruction,
                    np.arange(len(rec)) * scene.config.frame_dt, np.array(r["q"]),
                    np.array(r["qd"]), np.array(r["f"]), np.array(r["g"], dtype=bool),
                    np.array(r["tcp"]), keyposes, frames, bool(ok), error)
