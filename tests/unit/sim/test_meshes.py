"""Low-poly Panda visual meshes (bi3d.sim.meshes) and the fixed cameras' cached floor and
table (bi3d.sim.cameras.StaticBackground): fewer faces, a reused cache, the same robot for
physics, and pictures that match the original meshes and the full render."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from bi3d import robot
from bi3d.sim import meshes
from bi3d.sim.bodies import box_body
from bi3d.sim.cameras import FIXED_CAMERAS, Cameras, StaticBackground
from bi3d.sim.config import (
    DEFAULT_ARM_VISUAL_FACE_FRACTION,
    CameraConfig,
    SceneConfig,
)
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import make_task
from bi3d.types import CAMERA_NAMES

FRACTION = DEFAULT_ARM_VISUAL_FACE_FRACTION


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """A private cache folder for the generator tests, filled once for this module."""
    root = tmp_path_factory.mktemp("mesh_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BI3D_MESH_CACHE", str(root))
        meshes.panda_urdf(FRACTION)
    return root


def _urdf_in(cache: Path, monkeypatch) -> Path:
    monkeypatch.setenv("BI3D_MESH_CACHE", str(cache))
    return Path(meshes.panda_urdf(FRACTION))


def test_generated_meshes_have_fewer_faces(cache, monkeypatch):
    urdf = _urdf_in(cache, monkeypatch)
    visual = meshes.PANDA_DIR / "meshes" / "visual"
    names = meshes.visual_mesh_files()
    assert len(names) == 8
    total_before = total_after = 0
    for name in names:
        before = meshes.read_obj(visual / name)
        after = meshes.read_obj(urdf.parent / "meshes" / "visual" / name)
        total_before, total_after = total_before + before.num_faces, total_after + after.num_faces
        floor = meshes.MIN_FILE_FRACTION.get(name, 0.0)
        if floor == 1.0:  # copied as it is
            assert (visual / name).read_bytes() == \
                (urdf.parent / "meshes" / "visual" / name).read_bytes(), name
            continue
        # Every decimated file keeps its parts and their materials, with far fewer faces.
        assert after.num_faces < 1.5 * max(FRACTION, floor) * before.num_faces, name
        assert [(s.obj_name, s.material) for s in after.segments] == \
            [(s.obj_name, s.material) for s in before.segments], name
        # Same extent: decimation moved no extreme surface far (measured: at most 3.2 mm,
        # the hand's front edge; the links within 2.6 mm).
        np.testing.assert_allclose(after.positions.min(0), before.positions.min(0), atol=4e-3)
        np.testing.assert_allclose(after.positions.max(0), before.positions.max(0), atol=4e-3)
    print(f"visual faces per arm: {total_before} -> {total_after}")
    assert total_after < 0.2 * total_before


def test_cache_is_reused_and_keyed_by_fraction(cache, monkeypatch):
    urdf = _urdf_in(cache, monkeypatch)
    stamps = {p: p.stat().st_mtime_ns for p in urdf.parent.rglob("*")}
    meshes._low_poly_urdf.cache_clear()  # as a new process would

    def must_not_run(*args):
        raise AssertionError("generated again although the cache holds the folder")

    monkeypatch.setattr(meshes, "_generate", must_not_run)
    assert Path(meshes.panda_urdf(FRACTION)) == urdf
    assert {p: p.stat().st_mtime_ns for p in urdf.parent.rglob("*")} == stamps
    assert [p.name for p in cache.iterdir()] == [urdf.parent.name]  # no temporary left
    # Another fraction is another folder (and would be generated).
    assert meshes.cache_key(0.2) != meshes.cache_key(FRACTION)
    with pytest.raises(AssertionError, match="generated again"):
        meshes.panda_urdf(0.2)
    assert meshes.panda_urdf(1.0) == str(meshes.PANDA_URDF)


def test_invalid_fraction_is_refused():
    with pytest.raises(ValueError, match="arm_visual_face_fraction"):
        SceneConfig(arm_visual_face_fraction=0.0)
    with pytest.raises(ValueError, match="face_fraction"):
        meshes.panda_urdf(1.5)


def test_crease_normals_keep_a_cube_sharp():
    """On a cube every corner takes its own face's normal (90 degrees > the crease angle)."""
    pts = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    normals, index = meshes.crease_normals(pts, tris, meshes.CREASE_ANGLE_DEG)
    face = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    np.testing.assert_allclose(normals[index], np.repeat(face[:, None], 3, axis=1), atol=1e-6)
    assert len(normals) == 6


def _robot_description(urdf: str) -> dict:
    c = pb.connect(pb.DIRECT)
    try:
        rid = pb.loadURDF(urdf, useFixedBase=True, physicsClientId=c)
        links = range(-1, pb.getNumJoints(rid, physicsClientId=c))
        return {
            "joints": [pb.getJointInfo(rid, j, physicsClientId=c)
                       for j in range(pb.getNumJoints(rid, physicsClientId=c))],
            "dynamics": [pb.getDynamicsInfo(rid, li, physicsClientId=c) for li in links],
            "collision": [pb.getCollisionShapeData(rid, li, physicsClientId=c) for li in links],
            "visual_files": [v[4].decode() for v in pb.getVisualShapeData(rid, physicsClientId=c)],
        }
    finally:
        pb.disconnect(c)


def test_low_poly_urdf_is_the_same_robot_for_physics(cache, monkeypatch):
    """Same links, joints (names, types, limits, axes, frames), masses, inertias and
    collision shapes; only the visual meshes live elsewhere."""
    low = _robot_description(str(_urdf_in(cache, monkeypatch)))
    ref = _robot_description(str(meshes.PANDA_URDF))
    assert len(ref["joints"]) == 12
    assert low["joints"] == ref["joints"]
    assert low["dynamics"] == ref["dynamics"]
    assert low["collision"] == ref["collision"]
    moved = [f for f in low["visual_files"] if f.startswith(str(cache))]
    assert len(moved) == len([f for f in ref["visual_files"] if "/meshes/visual/" in f]) > 0


# A second arm configuration: both arms turned in towards the middle and bent, so the
# fixed cameras see the hands and forearms from other sides than at home.
_BEND = np.array([0.5, 0.5, 0.0, 0.6, 0.0, -0.4, 0.0])
_INWARDS = np.array([-1.0, 1, 1, 1, 1, 1, 1])  # joint 1 turns the left arm to -y, right to +y
_REACH = np.concatenate([robot.JOINT_HOME + _BEND * _INWARDS, robot.JOINT_HOME + _BEND])


def _arm_views(fraction: float, size: int) -> tuple[list, set[int]]:
    """Every camera with its body-id mask, at the episode's reset and at ``_REACH``."""
    scene = BimanualScene(SceneConfig(arm_visual_face_fraction=fraction,
                                      cameras=CameraConfig(image_size=size)))
    try:
        make_task("handover_item").reset(scene, 0, 1)
        cams = Cameras(scene)
        views = [cams.render_one(n, segmentation=True) for n in CAMERA_NAMES]
        scene.reset_arms(_REACH)
        views += [cams.render_one(n, segmentation=True) for n in CAMERA_NAMES]
        return views, set(scene.arm_ids)
    finally:
        scene.close()


def _grey_share(rgb: np.ndarray, mask: np.ndarray) -> float:
    """Share of ``mask`` pixels of the Panda's grey (blue-tinted in colors.png: about
    (128, 128, 138), whatever the shading) rather than its white (r = g = b)."""
    r, b = rgb[..., 0].astype(float), rgb[..., 2].astype(float)
    return float(((b > 1.03 * r + 1) & (r < 200))[mask].mean())


def test_low_poly_arms_render_close_to_the_original():
    """Over pixels that show an arm in both pictures, depth differs by well under a few mm
    and colour by a few levels; the silhouettes overlap almost exactly, and the grey parts
    stay grey (colours lost to the decimation would leave a white arm)."""
    ref, ref_ids = _arm_views(1.0, 128)
    low, low_ids = _arm_views(FRACTION, 128)
    pixels = 0
    for (f0, m0), (f1, m1) in zip(ref, low, strict=True):
        arm0, arm1 = np.isin(m0, list(ref_ids)), np.isin(m1, list(low_ids))
        both = arm0 & arm1
        if arm0.sum() < 50:  # this view barely sees an arm
            continue
        pixels += both.sum()
        iou = both.sum() / (arm0 | arm1).sum()
        depth_mm = np.abs(f0.depth - f1.depth)[both].mean() * 1000
        rgb = np.abs(f0.rgb.astype(int) - f1.rgb.astype(int)).mean(-1)[both].mean()
        grey0, grey1 = _grey_share(f0.rgb, arm0), _grey_share(f1.rgb, arm1)
        print(f"{f0.name}: {arm0.sum()} arm px, IoU {iou:.3f}, mean |depth| {depth_mm:.2f} mm, "
              f"mean |rgb| {rgb:.1f}, grey share {grey0:.3f} -> {grey1:.3f}")
        assert iou > 0.97, f0.name
        assert depth_mm < 3.0, f0.name
        assert rgb < 12.0, f0.name
        assert grey1 >= 0.6 * grey0, f0.name
    assert pixels > 10000


def test_static_background_gives_the_full_render_pixel_for_pixel():
    """All six cameras with and without the cached floor and table: identical RGB, depth
    and segmentation, over a scene with objects on the table and near its edge."""
    names = (*CAMERA_NAMES, "overhead")
    out = {}
    for cached in (False, True):
        scene = BimanualScene(SceneConfig(cameras=CameraConfig(
            image_size=128, names=names, static_background=cached)))
        try:
            make_task("put_item_in_drawer").reset(scene, 0, 2)
            scene.add_body(box_body("edge", (0.05, 0.05, 0.05), (0.95, 0.4, 0.65), (0, 1, 0, 1)))
            scene.step(10)
            cams = Cameras(scene)
            frames = cams.render()
            masks = [cams.render_one(n, segmentation=True)[1] for n in names]
            out[cached] = (frames, masks)
            if cached:
                assert cams._background() is not None
        finally:
            scene.close()
    # The cached run used pictures of the four fixed views at this size.
    pictures = StaticBackground.shared()._pictures
    assert len({k[0] for k in pictures if k[2] == 128}) >= len(FIXED_CAMERAS)
    for (f0, f1), (m0, m1) in zip(zip(*[o[0] for o in out.values()], strict=True),
                                  zip(*[o[1] for o in out.values()], strict=True), strict=True):
        np.testing.assert_array_equal(f0.rgb, f1.rgb, err_msg=f0.name)
        np.testing.assert_array_equal(f0.depth, f1.depth, err_msg=f0.name)
        np.testing.assert_array_equal(m0, m1, err_msg=f0.name)


def test_static_background_steps_aside_when_the_table_changes():
    """A recoloured table no longer matches the cached picture: full renders again."""
    scene = BimanualScene(SceneConfig(cameras=CameraConfig(image_size=64)))
    try:
        cams = Cameras(scene)
        assert cams._background() is not None
        pb.changeVisualShape(scene.table_id, -1, rgbaColor=(1, 0, 0, 1),
                             physicsClientId=scene.client)
        assert cams._background() is None
        red = cams.render_one("front")[0].rgb
        centre = red[40:56, 24:40].reshape(-1, 3).mean(0)  # table top below the view centre
        assert centre[0] > 2 * centre[1], centre
    finally:
        scene.close()


@pytest.mark.slow
def test_static_background_matches_the_full_render_over_every_task():
    """Every keypose of one expert demo per task, six cameras at 128²: the composite's RGB
    and depth equal the one-pass render's, pixel for pixel (~45 s on 2 cores)."""
    from bi3d.sim.env import BimanualSim
    from bi3d.sim.tasks import TASKS

    names = (*CAMERA_NAMES, "overhead")

    def views(cached: bool, task: str) -> list:
        sim = BimanualSim(SceneConfig(cameras=CameraConfig(
            image_size=128, names=names, static_background=cached)))
        frames: list = []
        try:
            sim.expert_demo(task, 3 % sim.num_variations(task), 3,
                            lambda k, kp: frames.extend(sim.cameras.render()))
        finally:
            sim.close()
        return frames

    compared = 0
    for task in sorted(TASKS):
        for f0, f1 in zip(views(False, task), views(True, task), strict=True):
            np.testing.assert_array_equal(f0.rgb, f1.rgb, err_msg=f"{task} {f0.name}")
            np.testing.assert_array_equal(f0.depth, f1.depth, err_msg=f"{task} {f0.name}")
            compared += 1
    print(f"{compared} views identical")
    assert compared > 300
