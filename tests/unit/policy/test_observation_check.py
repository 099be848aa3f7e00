"""What the policy server refuses, read from message-shaped objects (fields by name, as an
rclpy or rosbags message): frames outside world / the camera's optical frame, depth outside
near/far, empty episode ids; and what it must not refuse, a malformed field it never reads
(issue 15: a bad scene object refused the whole observation, -1 m depth was accepted)."""

from __future__ import annotations

from types import SimpleNamespace as M

import numpy as np
import pytest

from bi3d.codes import InputCheck, PolicyErrorCode, Rejection
from bi3d.frames import WORLD_FRAME, optical_frame
from bi3d.policy.observation_check import read_observation
from bi3d.policy.synthetic import make_samples
from bi3d.sim.config import DEPTH_FAR, DEPTH_NEAR
from bi3d.types import ObservationData, Pose

CAMERAS = ("front", "left_wrist")
SIZE = 32


def _pose(p: Pose) -> M:
    x, y, z = (float(v) for v in p.position)
    qx, qy, qz, qw = (float(v) for v in p.orientation_xyzw)
    return M(position=M(x=x, y=y, z=z), orientation=M(x=qx, y=qy, z=qz, w=qw))


def _header(frame: str) -> M:
    return M(stamp=M(sec=1, nanosec=0), frame_id=frame)


def _image(array: np.ndarray, encoding: str, frame: str) -> M:
    h, w = array.shape[:2]
    data = np.ascontiguousarray(array).tobytes()
    return M(header=_header(frame), height=h, width=w, encoding=encoding, is_bigendian=0,
             step=len(data) // h, data=data)


def observation_msg(obs: ObservationData) -> M:
    """The Observation message the sim bridge would send for ``obs``."""
    views = []
    for c in obs.cameras:
        frame = optical_frame(c.name)
        h, w = c.depth.shape
        views.append(M(name=c.name, rgb=_image(c.rgb, "rgb8", frame),
                       depth=_image(c.depth.astype("<f4"), "32FC1", frame),
                       info=M(header=_header(frame), height=h, width=w,
                              k=np.asarray(c.intrinsics).flatten().tolist()),
                       pose=_pose(c.pose)))
    js = obs.joint_state
    box = M(type=1, dimensions=[0.1, 0.1, 0.1])
    return M(header=_header(WORLD_FRAME), episode_id="ep", step=2, task="t", variation=0,
             instruction=obs.instruction, cameras=views,
             joint_state=M(name=list(js.names), position=list(js.positions), velocity=[]),
             left_ee_pose=_pose(obs.ee_poses[0]), right_ee_pose=_pose(obs.ee_poses[1]),
             left_open=True, right_open=True,
             objects=[M(name="cube", pose=_pose(Pose.identity()), primitives=[box],
                        primitive_poses=[_pose(Pose.identity())], attached_to=0)])


@pytest.fixture(scope="module")
def sample() -> ObservationData:
    return make_samples(1, seed=0, image_size=SIZE)[0][0]  # all five cameras


def _read(msg: M):
    return read_observation(msg, CAMERAS, SIZE)


def _refused(msg: M, check: InputCheck) -> Rejection:
    out = _read(msg)
    assert isinstance(out, Rejection), "accepted"
    assert (out.code, out.check) == (PolicyErrorCode.BAD_OBSERVATION, check), out
    assert (out.episode_id, out.step) == (msg.episode_id, msg.step)
    assert out.message.startswith(f"{check.name}: ")
    return out


def test_the_sim_bridges_observation_is_read_with_only_the_policys_cameras(sample):
    out = _read(observation_msg(sample))
    assert isinstance(out, ObservationData), out
    assert [c.name for c in out.cameras] == list(CAMERAS)
    assert out.objects == [] and out.joint_state.names == []  # not read: not decoded


def test_frames_outside_world_and_the_optical_frame_are_refused(sample):
    msg = observation_msg(sample)
    msg.header.frame_id = "map"
    assert "'map'" in _refused(msg, InputCheck.WRONG_FRAME).text
    for part in ("rgb", "depth", "info"):
        msg = observation_msg(sample)
        getattr(msg.cameras[0], part).header.frame_id = "bogus"
        out = _refused(msg, InputCheck.WRONG_FRAME)
        assert "'bogus'" in out.text and "'front_optical'" in out.text
    msg = observation_msg(sample)
    msg.cameras[3].depth.header.frame_id = "front_optical"  # left_wrist's depth
    assert "left_wrist" in _refused(msg, InputCheck.WRONG_FRAME).text


@pytest.mark.parametrize(("value", "ok"), [
    (-1.0, False), (DEPTH_NEAR / 2, False), (DEPTH_FAR * 1.01, False), (np.nan, False),
    (np.inf, False), (0.0, True), (DEPTH_NEAR, True), (DEPTH_FAR, True), (1.3, True)])
def test_depth_must_lie_between_the_near_and_far_planes(sample, value, ok):
    msg = observation_msg(sample)
    depth = np.full((SIZE, SIZE), value, dtype="<f4")
    msg.cameras[0].depth = _image(depth, "32FC1", "front_optical")
    out = _read(msg)
    if ok:
        assert isinstance(out, ObservationData), out
    else:
        assert "front" in _refused(msg, InputCheck.DEPTH_OUT_OF_RANGE).text


def test_fields_the_policy_never_reads_never_refuse_it(sample):
    msg = observation_msg(sample)
    msg.objects[0].primitives[0].dimensions = [-1.0]  # the planner's business
    msg.objects[0].pose.orientation.w = 0.0  # zero quaternion
    msg.joint_state.position[3] = float("nan")
    msg.cameras[1].depth = _image(np.full((4, 4), -1.0, "<f4"), "32FC1", "bogus")  # unused
    assert isinstance(_read(msg), ObservationData)


def test_missing_ids_cameras_and_malformed_read_fields_are_refused(sample):
    msg = observation_msg(sample)
    msg.episode_id = ""
    _refused(msg, InputCheck.EMPTY_EPISODE_ID)
    msg = observation_msg(sample)
    msg.cameras = [c for c in msg.cameras if c.name != "left_wrist"]
    assert "['left_wrist'] missing" in _refused(msg, InputCheck.UNUSABLE).text
    msg = observation_msg(sample)
    msg.left_ee_pose.position.x = float("nan")
    assert "left_ee_pose" in _refused(msg, InputCheck.MALFORMED).text
    msg = observation_msg(sample)
    msg.cameras[0].rgb.encoding = "bgr8"
    assert "bgr8" in _refused(msg, InputCheck.MALFORMED).text


def test_an_observation_with_no_depth_return_in_any_read_camera_is_refused(sample):
    msg = observation_msg(sample)
    blind = np.zeros((SIZE, SIZE), dtype="<f4")  # 0: "no return" everywhere
    for cam in msg.cameras:
        if cam.name in CAMERAS[1:]:
            cam.depth = _image(blind, "32FC1", optical_frame(cam.name))
    assert isinstance(_read(msg), ObservationData)  # one camera still sees the scene
    msg.cameras[[c.name for c in msg.cameras].index(CAMERAS[0])].depth = _image(
        blind, "32FC1", optical_frame(CAMERAS[0]))
    assert "no depth return in cameras" in _refused(msg, InputCheck.UNUSABLE).text
