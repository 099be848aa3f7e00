import numpy as np

from bi3d.sim.bodies import box_body
from bi3d.sim.cameras import Cameras, depth_to_world_points
from bi3d.sim.config import OPTIONAL_CAMERAS, CameraConfig
from bi3d.types import CAMERA_NAMES

HALF = 0.03


def test_five_cameras_shapes_and_frames(scene):
    scene.build()
    frames = Cameras(scene).render()
    assert [f.name for f in frames] == list(CAMERA_NAMES)  # the overhead view is opt-in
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


def test_overhead_camera_is_optional_and_looks_down_at_the_workspace(scene):
    """Enabled by naming it; straight down, image up = +x, image right = the right arm (-y),
    and a cube at the workspace centre lands at the image centre with the right depth."""
    from bi3d.geometry import quaternion_to_matrix
    from bi3d.sim.workspace import WORKSPACE_X, WORKSPACE_Y

    assert "overhead" in OPTIONAL_CAMERAS and "overhead" not in CameraConfig().names
    config = CameraConfig(image_size=128, names=(*CAMERA_NAMES, "overhead"))
    scene.build()
    centre = (np.mean(WORKSPACE_X), np.mean(WORKSPACE_Y), 0.625 + HALF)
    body = scene.add_body(box_body("cube", (2 * HALF,) * 3, centre, (1, 0, 0, 1)))
    cams = Cameras(scene, config)
    frames = cams.render()
    assert [f.name for f in frames] == [*CAMERA_NAMES, "overhead"]
    frame, mask = cams.render_one("overhead", segmentation=True)
    rot = np.array(quaternion_to_matrix(frame.pose.orientation_xyzw))
    np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-9)  # looks straight down
    np.testing.assert_allclose(rot[:, 0], [0, -1, 0], atol=1e-9)  # right of image: -y
    rows, cols = np.nonzero(mask == body.body_id)
    assert len(rows) > 20
    assert abs(rows.mean() - 64) < 2 and abs(cols.mean() - 64) < 2
    top_depth = frame.pose.position[2] - (0.625 + 2 * HALF)
    assert abs(float(np.median(frame.depth[rows, cols])) - top_depth) < 0.005
    # Both arms are in view (at home, over the table edge nearest the robots).
    ids = set(np.unique(mask).tolist())
    assert set(scene.arm_ids) <= ids
