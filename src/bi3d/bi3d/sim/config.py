"""Validated configuration dataclasses of the simulator."""

from __future__ import annotations

from dataclasses import dataclass, field

from bi3d.types import CAMERA_NAMES

RENDERERS = ("tiny", "opengl")
# Views a config may add to the default five: "overhead", PerAct2's sixth camera, looks
# straight down at the workspace. Off by default: every camera costs a render per
# observation (docs/results/sim_bridge.md) and the shipped models take five.
OPTIONAL_CAMERAS: tuple[str, ...] = ("overhead",)
ALL_CAMERAS: tuple[str, ...] = CAMERA_NAMES + OPTIONAL_CAMERAS
GRASP_MODES = ("auto", "friction", "attach")
# Clip planes of every camera, m: depth images hold values in [near, far] (far where
# nothing is hit). Consumers check received depth against them (bi3d.policy.observation_check).
DEPTH_NEAR = 0.01
DEPTH_FAR = 5.0
# Share of the Panda visual mesh faces kept by default (SceneConfig.arm_visual_face_fraction).
DEFAULT_ARM_VISUAL_FACE_FRACTION = 0.1


@dataclass(frozen=True)
class CameraConfig:
    """Which cameras render, at what size and with which PyBullet renderer.

    ``names``: the default five views (``CAMERA_NAMES``), in any order, plus optional
    ones from ``OPTIONAL_CAMERAS``: ``names=CAMERA_NAMES + ("overhead",)`` gives PerAct2's
    six. ``renderer``: "tiny" (ER_TINY_RENDERER, CPU, default) or "opengl"
    (ER_BULLET_HARDWARE_OPENGL, needs a GUI or the EGL plugin). ``static_background``:
    the floor and table are drawn apart from the scene and composited with it, cached for
    the fixed cameras (``bi3d.sim.cameras.StaticBackground``; the same pixels in a
    fraction of the time); False renders everything in one pass (for comparisons).
    """

    image_size: int = 256
    names: tuple[str, ...] = CAMERA_NAMES
    renderer: str = "tiny"
    near: float = DEPTH_NEAR
    far: float = DEPTH_FAR
    static_background: bool = True

    def __post_init__(self) -> None:
        if self.image_size not in (64, 128, 256, 512):
            raise ValueError(f"image_size={self.image_size}: use 128 or 256 (64, 512 also work)")
        unknown = [n for n in self.names if n not in ALL_CAMERAS]
        if unknown:
            raise ValueError(f"unknown cameras {unknown}; valid names are {list(ALL_CAMERAS)}")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"cameras {list(self.names)} name one camera twice")
        if self.renderer not in RENDERERS:
            raise ValueError(f"renderer={self.renderer!r}: use one of {list(RENDERERS)}")
        if not 0.0 < self.near < self.far:
            raise ValueError(f"need 0 < near < far, got near={self.near} far={self.far}")


@dataclass(frozen=True)
class SceneConfig:
    """Physics settings of a ``BimanualScene``.

    ``grasp_mode``: how a closed hand holds what both its fingers squeeze (a single
    finger's touch never holds). "auto" holds by friction and adds a weld (fixed
    constraint) only for bodies whose spec asks for it (``BodySpec.attach_on_grasp``:
    friction cannot hold them); "friction" never welds; "attach" welds every graspable
    body it holds.

    ``arm_visual_face_fraction``: share of the Panda visual meshes' faces the cameras
    render (``bi3d.sim.meshes``). The default low-poly copy costs a fraction of the CAD
    meshes' render time and looks the same at 128-256 px (docs/results/sim.md); 1.0
    loads pybullet_data's original meshes. Collision meshes are always the originals.
    """

    gui: bool = False
    time_step: float = 1.0 / 240.0
    substeps_per_frame: int = 4  # 240 Hz physics, 60 Hz control/recording
    finger_force: float = 20.0  # N per finger (FIELD-NOTES: holds cubes, bottle, ball)
    grasp_mode: str = "auto"
    arm_visual_face_fraction: float = DEFAULT_ARM_VISUAL_FACE_FRACTION
    cameras: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.time_step <= 0.01:
            raise ValueError(f"time_step={self.time_step}: use 1/240 s (at most 0.01 s)")
        if self.substeps_per_frame < 1:
            raise ValueError("substeps_per_frame must be >= 1 (4 gives 60 Hz control)")
        if self.finger_force <= 0:
            raise ValueError("finger_force must be positive (20 N holds small objects)")
        if not 0.0 < self.arm_visual_face_fraction <= 1.0:
            raise ValueError(f"arm_visual_face_fraction={self.arm_visual_face_fraction}: use a "
                             "value in (0, 1]; 1.0 renders the original meshes")
        if self.grasp_mode not in GRASP_MODES:
            raise ValueError(f"grasp_mode={self.grasp_mode!r}: use one of {list(GRASP_MODES)}")

    @property
    def frame_dt(self) -> float:
        """Seconds of sim time per control frame."""
        return self.time_step * self.substeps_per_frame
