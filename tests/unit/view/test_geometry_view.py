"""What the viewer draws is where things are: the back-projected cloud lies on the
synthetic scene's known surfaces and matches the policy's torch back-projection; every
Panda link drawn sits where PyBullet puts it, the TCP where the planner's kinematics does."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pybullet_data
import pytest

from bi3d import robot
from bi3d.geometry import matrix_to_quaternion, pose_to_matrix, quaternion_angle
from bi3d.planning.kinematics import PandaKinematics
from bi3d.policy.synthetic import intrinsics, make_sample
from bi3d.sim.config import DEPTH_FAR
from bi3d.types import CameraFrame, Pose
from bi3d.view.cloud import FAR_FRACTION, backproject, fused_cloud
from bi3d.view.robot_model import PANDA_URDF, PandaModel, read_obj


def test_backproject_a_plane_seen_from_above():
    """A camera 2 m above the floor looking straight down sees z = 0 everywhere, and the
    image corners land where the pinhole model says."""
    size, height = 16, 2.0
    K = intrinsics(size, fov_deg=90.0)
    # Optical frame: x right = world x, y down = world -y, z forward = world -z.
    R = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, [0.3, -0.2, height]
    xyz = backproject(np.full((size, size), height), K, pose)
    np.testing.assert_allclose(xyz[..., 2], 0.0, atol=1e-12)
    f, c = K[0, 0], K[0, 2]
    # Pixel (row 0, col size-1): u = size-1 (right), v = 0 (top of the image = world +y).
    np.testing.assert_allclose(xyz[0, size - 1, :2],
                               [0.3 + (size - 1 - c) / f * height, -0.2 + c / f * height])


def test_backproject_matches_the_policys_torch_math():
    torch = pytest.importorskip("torch", reason="torch is the policy extra")
    from bi3d.policy.pointcloud import backproject_depth

    obs, _ = make_sample(5, image_size=24)
    for cam in obs.cameras:
        pose = pose_to_matrix(cam.pose.position, cam.pose.orientation_xyzw)
        want = backproject_depth(torch.from_numpy(cam.depth.astype(np.float64))[None, None],
                                 torch.from_numpy(cam.intrinsics)[None, None],
                                 torch.from_numpy(pose)[None, None])[0, 0].numpy()
        np.testing.assert_allclose(backproject(cam.depth, cam.intrinsics, pose),
                                   np.moveaxis(want, 0, -1), atol=1e-9)


def test_fused_cloud_lies_on_the_synthetic_scene():
    """Synthetic views are ray-cast with exact depth: every point with the table's colour
    is on the table top, the floor's on the floor, a box's inside that box; nothing from
    rays that hit nothing (depth 0) or only the far plane."""
    obs, _ = make_sample(7, image_size=48)
    cloud = fused_cloud(obs.cameras, bounds=None)
    rgb = cloud.colors.astype(int)
    table = np.all(rgb == (150, 110, 70), axis=1)
    floor = np.all(rgb == (90, 90, 90), axis=1)
    red = (rgb[:, 0] > 3 * rgb[:, 1]) & (rgb[:, 1] == rgb[:, 2])
    blue = rgb[:, 2] > 3 * rgb[:, 0]
    assert table.sum() > 500 and red.sum() > 20 and blue.sum() > 20
    assert (table | floor | red | blue).all()
    np.testing.assert_allclose(cloud.points[table, 2], robot.TABLE_TOP_HEIGHT, atol=1e-4)
    np.testing.assert_allclose(cloud.points[floor, 2], 0.0, atol=1e-4)
    for mask, name in ((red, "red_box"), (blue, "blue_box")):
        box = next(o for o in obs.objects if o.name == name)
        local = (cloud.points[mask] - box.pose.position) @ pose_to_matrix(
            box.pose.position, box.pose.orientation_xyzw)[:3, :3]
        half = np.asarray(box.primitives[0].dimensions) / 2
        assert np.all(np.abs(local) <= half + 1e-4), name
    # Floor rays past the far plane were clipped to it (as PyBullet does): not points.
    n_valid = sum(int(((c.depth > 0) & (c.depth < DEPTH_FAR * FAR_FRACTION)).sum())
                  for c in obs.cameras)
    n_far = sum(int((c.depth >= DEPTH_FAR * FAR_FRACTION).sum()) for c in obs.cameras)
    assert n_far > 0 and len(cloud.points) == n_valid


def test_fused_cloud_crops_strides_and_drops_the_far_plane():
    depth = np.full((8, 8), 1.0, dtype=np.float32)
    depth[0, :] = 5.0  # the sim's far plane: nothing hit
    depth[1, :] = 0.0  # no return
    depth[2, :] = np.nan
    cam = CameraFrame("c", np.zeros((8, 8, 3), np.uint8), depth, intrinsics(8),
                      Pose(np.zeros(3), np.array([0, 0, 0, 1.0])))
    assert len(fused_cloud([cam]).points) == 5 * 8
    # Optical z forward = world z here: every point at z = 1; half of them have x > 0.
    right = fused_cloud([cam], bounds=(0.0, -9, -9, 9, 9, 9))
    assert len(right.points) == 5 * 4 and np.all(right.points[:, 0] >= 0)
    # Stride 2 keeps rows and columns 1, 3, 5, 7; of those rows 3, 5 and 7 are valid.
    assert len(fused_cloud([cam], stride=2).points) == 3 * 4
    with pytest.raises(ValueError, match="stride"):
        fused_cloud([cam], stride=0)


@pytest.fixture(scope="module")
def bullet_panda():
    cid = pb.connect(pb.DIRECT)
    pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    yield cid
    pb.disconnect(cid)


@pytest.mark.parametrize("arm", robot.ARMS)
def test_every_link_where_pybullet_puts_it(bullet_panda, arm):
    cid = bullet_panda
    body = pb.loadURDF(PANDA_URDF, robot.ARM_BASE_POSITIONS[arm], useFixedBase=True,
                       physicsClientId=cid)
    model = PandaModel()
    names = robot.ArmJointNames(arm)
    rng = np.random.default_rng(3)
    links = {pb.getJointInfo(body, j, physicsClientId=cid)[12].decode(): j
             for j in range(pb.getNumJoints(body, physicsClientId=cid))}
    for _ in range(5):
        q = rng.uniform(robot.JOINT_LOWER, robot.JOINT_UPPER)
        fingers = rng.uniform(0.0, robot.FINGER_OPEN_WIDTH, 2)
        for j, v in zip(robot.URDF_ARM_JOINT_INDICES, q, strict=True):
            pb.resetJointState(body, j, v, physicsClientId=cid)
        for j, v in zip(robot.URDF_FINGER_JOINT_INDICES, fingers, strict=True):
            pb.resetJointState(body, j, v, physicsClientId=cid)
        state = dict(zip(names.arm_joints + names.finger_joints, [*q, *fingers], strict=True))
        drawn = model.link_transforms(arm, state)
        assert set(links) <= set(drawn)
        for link, j in links.items():
            s = pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=cid)
            assert np.linalg.norm(drawn[link][:3, 3] - s[4]) < 1e-6, link
            assert quaternion_angle(matrix_to_quaternion(drawn[link][:3, :3]), s[5]) < 1e-6, link
        tcp = PandaKinematics(arm).tcp_transform(q)
        np.testing.assert_allclose(drawn["panda_grasptarget"], tcp, atol=1e-9)
    pb.removeBody(body, physicsClientId=cid)


def test_fingers_mimic_and_missing_joints():
    model = PandaModel()
    names = robot.ArmJointNames("left")
    state = dict(zip(names.arm_joints, robot.JOINT_HOME, strict=True))
    state[names.finger_joints[0]] = 0.03  # the second finger joint mimics the first
    links = model.link_transforms("left", state)
    gap = np.linalg.norm(links["panda_leftfinger"][:3, 3] - links["panda_rightfinger"][:3, 3])
    assert gap == pytest.approx(0.06, abs=1e-9)
    del state[names.arm_joints[3]]
    with pytest.raises(KeyError, match="left_panda_joint4"):
        model.link_transforms("left", state)


def test_meshes_are_the_urdfs_collision_meshes():
    model = PandaModel()
    meshes = {m.link: m for m in model.meshes()}
    assert set(meshes) == {f"panda_link{i}" for i in range(8)} | {
        "panda_hand", "panda_leftfinger", "panda_rightfinger"}
    for m in meshes.values():
        assert len(m.triangles) > 10 and m.triangles.max() < len(m.vertices)
    # The right finger's collision origin turns its mesh by pi about z: mirrored in x, y.
    raw, _ = read_obj(f"{pybullet_data.getDataPath()}/franka_panda/meshes/collision/finger.obj")
    np.testing.assert_allclose(meshes["panda_rightfinger"].vertices[:, :2], -raw[:, :2],
                               atol=1e-6)
    np.testing.assert_allclose(meshes["panda_leftfinger"].vertices, raw, atol=1e-7)
