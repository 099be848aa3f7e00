import numpy as np
import pytest
import torch

from bi3d.policy.pointcloud import (
    _fps_cpu,
    _fps_tensor_loop,
    backproject_depth,
    farthest_point_sampling,
    subsample_points,
)
from bi3d.policy.synthetic import make_sample


def _fps_reference(points: np.ndarray, k: int) -> list[int]:
    chosen = [0]
    d = np.full(len(points), np.inf)
    for _ in range(k - 1):
        d = np.minimum(d, ((points - points[chosen[-1]]) ** 2).sum(-1))
        d[chosen] = -1
        chosen.append(int(d.argmax()))
    return chosen


def test_fps_matches_reference_and_is_distinct():
    pts = torch.from_numpy(np.random.default_rng(0).normal(size=(3, 200, 3)))
    idx = farthest_point_sampling(pts, 50)
    assert idx.shape == (3, 50)
    for b in range(3):
        assert idx[b].tolist() == _fps_reference(pts[b].numpy(), 50)
        assert len(set(idx[b].tolist())) == 50


def test_fps_picks_valid_points_first():
    pts = torch.rand(2, 100, 3)
    valid = torch.zeros(2, 100, dtype=torch.bool)
    valid[:, 10:40] = True
    idx = farthest_point_sampling(pts, 40, valid)
    assert valid.gather(1, idx[:, :30]).all()  # the 30 valid ones come first
    assert len(set(idx[0].tolist())) == 40


def test_fps_covers_clusters():
    # Four tight clusters: 4 samples must hit each cluster once.
    centers = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    pts = (centers[:, None] + 0.01 * torch.randn(4, 25, 3)).reshape(1, 100, 3)
    idx = farthest_point_sampling(pts, 4)[0]
    assert sorted((idx // 25).tolist()) == [0, 1, 2, 3]


@pytest.mark.parametrize("k", [1, 2, 50, 300])
def test_the_cpu_library_picks_what_the_tensor_loop_picks(k):
    """fpsample (the float32 CPU path) against the batched tensor loop (the CUDA path),
    with every kind of valid mask: some, none, a few (fewer than k), all."""
    torch.manual_seed(0)
    pts = torch.rand(5, 300, 3)
    valid = torch.rand(5, 300) > 0.3
    valid[1] = False
    valid[2] = False
    valid[2, 5:20] = True
    valid[3] = True
    assert torch.equal(_fps_cpu(pts, k, valid), _fps_tensor_loop(pts, k, valid))
    assert torch.equal(_fps_cpu(pts, k, None), _fps_tensor_loop(pts, k, None))


def test_the_cpu_library_picks_what_the_tensor_loop_picks_in_a_rendered_scene():
    from bi3d.geometry import pose_to_matrix

    cams = make_sample(3, image_size=64)[0].cameras
    depth = torch.stack([torch.from_numpy(c.depth) for c in cams])[None].float()
    K = torch.stack([torch.from_numpy(c.intrinsics) for c in cams])[None].float()
    T = torch.stack([
        torch.from_numpy(pose_to_matrix(c.pose.position, c.pose.orientation_xyzw))
        for c in cams])[None].float()
    pts = subsample_points(backproject_depth(depth, K, T), 8)  # (1, N, 3, 8, 8)
    pts = pts.permute(0, 1, 3, 4, 2).reshape(1, -1, 3)
    valid = (pts[..., 2] > 0.5) & (pts[..., 2] < 1.5)
    assert torch.equal(_fps_cpu(pts, 96, valid), _fps_tensor_loop(pts, 96, valid))


@pytest.mark.parametrize("k", [100, 256, 640])
def test_the_cpu_library_takes_coincident_points_as_the_tensor_loop_does(k):
    """Every point four times over (a nearest-neighbour zoom): distinct points first, then
    the repeats in index order, never an index twice."""
    torch.manual_seed(1)
    pts = torch.rand(4, 160, 3).repeat_interleave(4, dim=1)
    valid = torch.rand(4, 640) > 0.2
    idx = _fps_cpu(pts, k, valid)
    assert torch.equal(idx, _fps_tensor_loop(pts, k, valid))
    assert all(len(set(row.tolist())) == k for row in idx)


def test_fps_refuses_more_samples_than_points():
    with pytest.raises(ValueError, match="k=11"):
        farthest_point_sampling(torch.rand(1, 10, 3), 11)


def test_backprojection_lands_on_scene_geometry():
    obs, _ = make_sample(5, image_size=64)
    red = next(o for o in obs.objects if o.name == "red_box")
    for cam in obs.cameras:
        from bi3d.geometry import pose_to_matrix

        depth = torch.from_numpy(cam.depth)[None, None].double()
        K = torch.from_numpy(cam.intrinsics)[None, None]
        T = torch.from_numpy(pose_to_matrix(cam.pose.position, cam.pose.orientation_xyzw))
        xyz = backproject_depth(depth, K, T[None, None])[0, 0].permute(1, 2, 0).numpy()
        is_red = (cam.rgb[..., 0] > 100) & (cam.rgb[..., 2] < 60) & (cam.depth > 0)
        if is_red.sum() < 3:
            continue
        from bi3d.geometry import quaternion_to_matrix

        R = quaternion_to_matrix(red.pose.orientation_xyzw)
        local = (xyz[is_red] - red.pose.position) @ R  # into the box frame
        half = np.asarray(red.primitives[0].dimensions) / 2
        assert np.all(np.abs(local) <= half + 1e-4), cam.name
        table = (cam.depth > 0) & (np.abs(cam.rgb.astype(int) - [150, 110, 70]).sum(-1) < 5)
        np.testing.assert_allclose(xyz[table][:, 2], 0.625, atol=1e-4)


def test_subsample_shapes():
    xyz = torch.randn(2, 3, 3, 64, 64)
    assert subsample_points(xyz, 8, "center").shape == (2, 3, 3, 8, 8)
    assert subsample_points(xyz, 8, "average").shape == (2, 3, 3, 8, 8)
    assert torch.equal(subsample_points(xyz, 8, "center")[..., 0, 0], xyz[..., 4, 4])
