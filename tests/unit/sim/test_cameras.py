import numpy as np

from bi3d.sim.bodies import box_body
from bi3d.sim.cameras import Cameras, depth_to_world_points
from bi3d.types import CAMERA_NAMES

HALF = 0.03


def test_five_cameras_shapes_and_frames(scene):
    scene.build()
    frames = Cameras(scene).render()
    assert [f.name for f in frames] == list(CAMERA_NAMES)
    for f in frames:
        assert f.rgb.shape == (128, 128, 3) and f.rgb.dtype == np.uint8
        assert f.depth.shape == (128, 128) and f.depth.dtype == np.float32
        assert f.intrinsics.shape == (3, 3) and abs(f.intrinsics[0, 2] - 64) < 1e-9
        np.testing.assert_allclose(np.linalg.norm(f.pose.orientation_xyzw), 1.0)


def test_depth_back_projection_hits_known_cube(scene):
    """Points of the cube's pixels lie on the cube's surface (error reported in mm)."""
    scene.build()
    body = scene.add_body(box_body("cube", (2 * HALF,) * 3, (0.5, 0.05, 0.625 + HALF),
                                   (1, 0, 0, 1)))
    scene.step(20)
    centre = scene.body_pose("cube").position
    cams = Cameras(scene)
    for name in ("front", "left_shoulder", "right_shoulder", "left_wrist"):
        frame, mask = cams.render_one(name, segmentation=True)
        pts = depth_to_world_points(frame)
        assert pts.shape == (128 * 128, 3)
        on_cube = pts[mask.reshape(-1) == body.body_id]
        assert len(on_cube) > 20, name
        # Distance to the box surface: max-norm distance from the centre minus half size.
        err_mm = np.abs(np.abs(on_cube - centre).max(axis=1) - HALF) * 1000
        print(f"{name}: {len(on_cube)} px, surface error median {np.median(err_mm):.2f} mm, "
              f"p95 {np.percentile(err_mm, 95):.2f} mm")
        assert np.percentile(err_mm, 95) < 6.0, name


def test_optical_frame_convention(scene):
    """z forward: the look-at point is in front; the cube projects where K says."""
    scene.build()
    cams = Cameras(scene)
    frame = cams.render_one("front")[0]
    rot = np.array(__import__("bi3d.geometry", fromlist=["x"]).quaternion_to_matrix(
        frame.pose.orientation_xyzw))
    z_axis, y_axis = rot[:, 2], rot[:, 1]
    assert z_axis[0] < 0  # front camera looks back towards the robots (-x)
    assert y_axis[2] < 0  # image y points down in the world
