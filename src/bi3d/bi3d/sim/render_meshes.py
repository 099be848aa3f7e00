"""Picture the low-poly Panda meshes against the originals: the same views, side by side.

    python -m bi3d.sim.render_meshes --out docs/results/render/meshes.png
Rows: pybullet_data's visual meshes, the low-poly ones (``SceneConfig``'s default
``arm_visual_face_fraction``), and where both show an arm the absolute depth difference
(mm). Same episode, same arm pose, same cameras; the task's reset unless ``--reach``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from bi3d import robot
from bi3d.sim import meshes
from bi3d.sim.cameras import Cameras
from bi3d.sim.config import DEFAULT_ARM_VISUAL_FACE_FRACTION, CameraConfig, SceneConfig
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import TASKS, make_task

VIEWS = ("left_shoulder", "front", "right_shoulder")
# Both arms turned in towards the middle and bent (joint offsets from home, rad).
REACH_OFFSET = np.array([0.5, 0.5, 0.0, 0.6, 0.0, -0.4, 0.0])


def _views(fraction: float, task: str, variation: int, seed: int, size: int, reach: bool
           ) -> list[tuple]:
    scene = BimanualScene(SceneConfig(arm_visual_face_fraction=fraction,
                                      cameras=CameraConfig(image_size=size)))
    try:
        make_task(task).reset(scene, variation, seed)
        if reach:
            inwards = np.array([-1.0, 1, 1, 1, 1, 1, 1])
            scene.reset_arms(np.concatenate([robot.JOINT_HOME + REACH_OFFSET * inwards,
                                             robot.JOINT_HOME + REACH_OFFSET]))
        cams = Cameras(scene)
        return [(*cams.render_one(n, segmentation=True), set(scene.arm_ids)) for n in VIEWS]
    finally:
        scene.close()


def _faces_per_arm(urdf: str) -> int:
    folder = Path(urdf).parent
    return sum(meshes.read_obj(folder / "meshes" / "visual" / n).num_faces
               for n in meshes.visual_mesh_files())


def render_meshes(out: str, task: str = "lift_tray", variation: int = 0, seed: int = 0,
                  size: int = 256, reach: bool = False) -> None:
    """Save the comparison PNG ``out``."""
    fraction = DEFAULT_ARM_VISUAL_FACE_FRACTION
    ref = _views(1.0, task, variation, seed, size, reach)
    low = _views(fraction, task, variation, seed, size, reach)
    faces = (_faces_per_arm(meshes.panda_urdf(1.0)), _faces_per_arm(meshes.panda_urdf(fraction)))
    fig, axes = plt.subplots(3, len(VIEWS), figsize=(4 * len(VIEWS), 12.6),
                             layout="constrained")
    image = None
    for j, ((f0, m0, ids0), (f1, m1, ids1)) in enumerate(zip(ref, low, strict=True)):
        both = np.isin(m0, list(ids0)) & np.isin(m1, list(ids1))
        diff_mm = np.where(both, np.abs(f0.depth - f1.depth) * 1000, np.nan)
        axes[0, j].imshow(f0.rgb)
        axes[0, j].set_title(f"{f0.name}: original")
        axes[1, j].imshow(f1.rgb)
        axes[1, j].set_title(f"{f1.name}: low-poly")
        axes[2, j].imshow(f0.rgb.mean(axis=2), cmap="gray", vmin=0, vmax=400)  # context
        image = axes[2, j].imshow(diff_mm, cmap="magma", vmin=0, vmax=10)
        axes[2, j].set_title(f"|depth diff|, arm: mean {np.nanmean(diff_mm):.2f} mm")
        for ax in axes[:, j]:
            ax.set_axis_off()
    fig.colorbar(image, ax=axes[2, -1], shrink=0.8, label="mm")
    fig.suptitle(f"{task} v{variation} seed {seed}{' (arms reaching in)' if reach else ''}, "
                 f"{size}²: Panda visual faces per arm {faces[0]} -> {faces[1]} "
                 f"(arm_visual_face_fraction={fraction:g})")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/results/render/meshes.png")
    ap.add_argument("--task", default="lift_tray", choices=sorted(TASKS))
    ap.add_argument("--variation", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--image-size", type=int, default=256, choices=(128, 256, 512))
    ap.add_argument("--reach", action="store_true", help="arms turned in and bent")
    args = ap.parse_args(argv)
    render_meshes(args.out, args.task, args.variation, args.seed, args.image_size, args.reach)
    print(args.out)


if __name__ == "__main__":
    main()
