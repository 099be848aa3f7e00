"""Malformed inputs at message level, one table per consumer, through the very code each
node runs on a received message (no processes): the planner's decoders and
``PlanRequests``, the policy's ``read_observation``, the sim bridge's ``request_problem``,
``trajectory_from_msg(strict=False)`` and ``validate_trajectory``. Each bad input gets its
status code and the check behind it, and the same gate then serves a good input.

These cover the fields the topic-level tables (tests/integration/test_input_checks.py) leave
out, so that together every field every node reads is tried (docs/results/reliability.md,
"Input checks"). Fast: rclpy message classes only, no DDS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from bi3d import robot
from bi3d.codes import (
    EpisodeErrorCode,
    InputCheck,
    PlanStatusCode,
    PolicyErrorCode,
    Rejection,
    TrajectoryErrorCode,
)
from bi3d.planning.requests import PlanJob, PlanRequests
from bi3d.policy.observation_check import read_observation
from bi3d.policy.synthetic import make_samples
from bi3d.sim.execution import TrajectoryError, request_problem, validate_trajectory
from bi3d.types import (
    BimanualKeyposeData,
    JointStateData,
    ObservationData,
    Pose,
    Primitive,
    PrimitiveShape,
    SceneObjectState,
)
from bi3d_msgs.msg import BimanualKeypose, Observation
from bi3d_ros import conversions as conv

HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])
NAMES = robot.all_joint_names()


def _set(path: str, value) -> Callable:
    """A change setting the field at dotted ``path`` (list indices as numbers)."""
    def change(msg) -> None:
        *parents, last = path.split(".")
        target = msg
        for p in parents:
            target = target[int(p)] if p.isdigit() else getattr(target, p)
        if last.isdigit():
            target[int(last)] = value
        else:
            setattr(target, last, value)
    return change


@dataclass(frozen=True)
class Case:
    name: str
    code: int  # the status message's code (PlanStatus, PolicyStatus, EpisodeStatus)
    check: InputCheck | TrajectoryErrorCode
    change: Callable


# --- planner: keypose and observation through PlanRequests ------------------------------
def _keypose(episode: str, step: int) -> BimanualKeypose:
    return conv.keypose_to_msg(BimanualKeyposeData(
        (Pose.identity(), Pose.identity()), (True, True), (False, False),
        episode_id=episode, step=step, policy_name="test"))


def _box(dims=(0.1, 0.1, 0.1)) -> SceneObjectState:
    return SceneObjectState("box", Pose(np.array([0.6, 0.0, 0.7]), np.array([0, 0, 0, 1.0])),
                            [Primitive(PrimitiveShape.BOX, dims, Pose.identity())])


def _plan_observation(episode: str, step: int) -> Observation:
    joints = JointStateData(NAMES, np.concatenate([HOME14, np.full(4, robot.FINGER_OPEN_WIDTH)]))
    obs = ObservationData(episode, step, "t", 0, "i", [], joints,
                          (Pose.identity(), Pose.identity()), (True, True), [_box()])
    return conv.observation_to_msg(obs)


def _observe(req: PlanRequests, msg: Observation) -> list:
    """planner_node._on_observation."""
    return req.observation(msg.episode_id, msg.step, msg.header.frame_id,
                           lambda: conv.planner_inputs_from_msg(msg), 0.0)


def _offer(req: PlanRequests, msg: BimanualKeypose) -> list:
    """planner_node._on_keypose."""
    return req.keypose(msg.episode_id, msg.step, msg.header.frame_id,
                       lambda: conv.keypose_from_msg(msg), 0.0)


def _on_keypose(change: Callable[[BimanualKeypose], None]):
    def act(req: PlanRequests, ep: str) -> list:
        _observe(req, _plan_observation(ep, 0))
        msg = _keypose(ep, 0)
        change(msg)
        return _offer(req, msg)
    return act


def _on_observation(change: Callable[[Observation], None]):
    def act(req: PlanRequests, ep: str) -> list:
        msg = _plan_observation(ep, 0)
        change(msg)
        return _observe(req, msg)
    return act


def _names_positions_differ(msg: Observation) -> None:
    msg.joint_state.position = list(msg.joint_state.position)[:-1]


def _joint_named_twice(msg: Observation) -> None:
    names = list(msg.joint_state.name)
    names[1] = names[0]
    msg.joint_state.name = names


def _no_finger(msg: Observation) -> None:
    keep = [i for i, n in enumerate(msg.joint_state.name) if n != "right_panda_finger_joint1"]
    msg.joint_state.name = [msg.joint_state.name[i] for i in keep]
    msg.joint_state.position = [msg.joint_state.position[i] for i in keep]


def _primitive(change: Callable) -> Callable[[Observation], None]:
    def apply(msg: Observation) -> None:
        change(msg.objects[0])
    return apply


def _object_quaternion_zero(obj) -> None:
    for axis in "xyzw":
        setattr(obj.pose.orientation, axis, 0.0)


def _primitive_pose_nan(obj) -> None:
    obj.primitive_poses[0].position.y = float("nan")


def _primitives_without_poses(obj) -> None:
    obj.primitive_poses = []


def _ended_episode(req: PlanRequests, ep: str) -> list:
    _observe(req, _plan_observation(ep, 3))
    req.episode_status(ep, ended=True, how="ERROR PLANNER_LOST")
    return _offer(req, _keypose(ep, 3))


def _copy_of_waiting(req: PlanRequests, ep: str) -> list:
    _observe(req, _plan_observation(ep, 0))
    assert _offer(req, _keypose(ep, 1)) == []  # waits for observation 1
    return _offer(req, _keypose(ep, 1))


INVALID, IGNORED = PlanStatusCode.INVALID_INPUT, PlanStatusCode.IGNORED
MALFORMED = InputCheck.MALFORMED
PLANNER_CASES = [
    Case("keypose left position inf", INVALID, MALFORMED,
         _on_keypose(_set("left_pose.position.y", float("inf")))),
    Case("keypose right position NaN", INVALID, MALFORMED,
         _on_keypose(_set("right_pose.position.z", float("nan")))),
    Case("keypose left orientation NaN", INVALID, MALFORMED,
         _on_keypose(_set("left_pose.orientation.w", float("nan")))),
    Case("keypose left zero quaternion", INVALID, MALFORMED,
         _on_keypose(lambda m: [_set(f"left_pose.orientation.{a}", 0.0)(m) for a in "xyzw"])),
    Case("keypose right orientation inf", INVALID, MALFORMED,
         _on_keypose(_set("right_pose.orientation.x", float("-inf")))),
    Case("keypose framed World (case)", INVALID, InputCheck.WRONG_FRAME,
         _on_keypose(_set("header.frame_id", "World"))),
    Case("keypose framed left_panda_link0", INVALID, InputCheck.WRONG_FRAME,
         _on_keypose(_set("header.frame_id", "left_panda_link0"))),
    Case("keypose of an ended episode", IGNORED, InputCheck.EPISODE_ENDED, _ended_episode),
    Case("keypose copy of the waiting one", IGNORED, InputCheck.DUPLICATE, _copy_of_waiting),
    Case("observation joint position inf", INVALID, MALFORMED,
         _on_observation(_set("joint_state.position.0", float("inf")))),
    Case("observation joint names and positions differ", INVALID, MALFORMED,
         _on_observation(_names_positions_differ)),
    Case("observation a joint named twice", INVALID, MALFORMED,
         _on_observation(_joint_named_twice)),
    Case("observation without a finger joint", INVALID, MALFORMED,
         _on_observation(_no_finger)),
    Case("observation framed empty", INVALID, InputCheck.WRONG_FRAME,
         _on_observation(_set("header.frame_id", ""))),
    Case("object pose NaN", INVALID, MALFORMED,
         _on_observation(_primitive(_set("pose.position.x", float("nan"))))),
    Case("object zero quaternion", INVALID, MALFORMED,
         _on_observation(_primitive(_object_quaternion_zero))),
    Case("object primitive type 99", INVALID, MALFORMED,
         _on_observation(_primitive(_set("primitives.0.type", 99)))),
    Case("object box with no dimensions", INVALID, MALFORMED,
         _on_observation(_primitive(_set("primitives.0.dimensions", [])))),
    Case("object box dimension NaN", INVALID, MALFORMED,
         _on_observation(_primitive(_set("primitives.0.dimensions", [0.1, float("nan"),
                                                                    0.1])))),
    Case("object primitive pose NaN", INVALID, MALFORMED,
         _on_observation(_primitive(_primitive_pose_nan))),
    Case("object primitives without poses", INVALID, MALFORMED,
         _on_observation(_primitive(_primitives_without_poses))),
    Case("object attached_to 7", INVALID, MALFORMED,
         _on_observation(_primitive(_set("attached_to", 7)))),
]


@pytest.mark.parametrize("case", PLANNER_CASES, ids=lambda c: c.name)
def test_planner_input(case: Case) -> None:
    req = PlanRequests()
    ep = f"ep-{case.name}"
    outcomes = case.change(req, ep)
    refusals = [o for o in outcomes if isinstance(o, Rejection)]
    assert [(o.code, o.check) for o in refusals] == [(case.code, case.check)], outcomes
    assert not [o for o in outcomes if isinstance(o, PlanJob)]  # nothing planned for it
    # The gate goes on: a good step of a fresh episode is planned.
    _observe(req, _plan_observation(f"{ep}-after", 0))
    assert isinstance(_offer(req, _keypose(f"{ep}-after", 0))[0], PlanJob)


# --- policy: read_observation -----------------------------------------------------------
POLICY_CAMERAS = ("front", "left_shoulder", "right_shoulder")
SIZE = 64


def _policy_observation(episode: str = "pol") -> Observation:
    obs, _ = make_samples(1, seed=0, image_size=SIZE)[0]  # all five cameras
    obs.episode_id, obs.step = episode, 0
    return conv.observation_to_msg(obs)


def _read(msg: Observation):
    """bi3d_policy_node: read_observation with the node's default depth range."""
    return read_observation(msg, POLICY_CAMERAS, SIZE)


def _rgb_short(msg: Observation) -> None:
    msg.cameras[0].rgb.data = bytes(msg.cameras[0].rgb.data)[:-3]


def _rgb_bad_step(msg: Observation) -> None:
    msg.cameras[1].rgb.step = msg.cameras[1].rgb.step + 1


def _drop_camera(msg: Observation) -> None:
    msg.cameras = [c for c in msg.cameras if c.name != "right_shoulder"]


def _shrink(msg: Observation) -> None:
    """The front camera at 32x32, frames and intrinsics consistent: smaller than the model."""
    view = msg.cameras[0]
    frame = view.rgb.header.frame_id
    view.rgb = conv.rgb_to_msg(np.zeros((32, 32, 3), np.uint8), 0.0, frame)
    view.depth = conv.depth_to_msg(np.ones((32, 32), np.float32), 0.0, frame)
    view.info.width = view.info.height = 32


def _depth_other_size(msg: Observation) -> None:
    view = msg.cameras[2]
    view.depth = conv.depth_to_msg(np.ones((SIZE // 2, SIZE // 2), np.float32), 0.0,
                                   view.depth.header.frame_id)


def _info_other_size(msg: Observation) -> None:
    msg.cameras[0].info.width = SIZE * 2


def _depth_value(value: float, camera: int = 0, pixels: int = 1) -> Callable[[Observation], None]:
    def change(msg: Observation) -> None:
        view = msg.cameras[camera]
        depth = conv.depth_from_msg(view.depth).copy()
        depth.reshape(-1)[:pixels] = value
        view.depth = conv.depth_to_msg(depth, 0.0, view.depth.header.frame_id)
    return change


def _blind(msg: Observation) -> None:
    """Every camera's depth 0 everywhere: "no return", so no scene point at all."""
    for view in msg.cameras:
        depth = np.zeros_like(conv.depth_from_msg(view.depth))
        view.depth = conv.depth_to_msg(depth, 0.0, view.depth.header.frame_id)


def _two_fronts(msg: Observation) -> None:
    """The second view renamed front, framed as front (so only the name is wrong)."""
    view = msg.cameras[1]
    view.name = "front"
    for part in (view.rgb, view.depth, view.info):
        part.header.frame_id = "front_optical"


def _empty_image(msg: Observation) -> None:
    msg.cameras[0].rgb = Image(header=msg.cameras[0].rgb.header, encoding="rgb8")


BAD = PolicyErrorCode.BAD_OBSERVATION
POLICY_CASES = [
    Case("rgb data 3 bytes short", BAD, MALFORMED, _rgb_short),
    Case("rgb step not width x 3", BAD, MALFORMED, _rgb_bad_step),
    Case("rgb empty (0x0)", BAD, MALFORMED, _empty_image),
    Case("depth encoding 16UC1", BAD, MALFORMED, _set("cameras.1.depth.encoding", "16UC1")),
    Case("depth big-endian flag on little-endian data", BAD, InputCheck.DEPTH_OUT_OF_RANGE,
         _set("cameras.0.depth.is_bigendian", True)),
    Case("depth of a different size than rgb", BAD, MALFORMED, _depth_other_size),
    Case("camera_info of a different size", BAD, MALFORMED, _info_other_size),
    Case("camera_info focal length 0", BAD, MALFORMED,
         _set("cameras.0.info.k", [0.0, 0, 32, 0, 0.0, 32, 0, 0, 1])),
    Case("camera_info NaN", BAD, MALFORMED,
         _set("cameras.2.info.k", [float("nan")] * 9)),
    Case("camera pose NaN", BAD, MALFORMED,
         _set("cameras.1.pose.position.x", float("nan"))),
    Case("camera pose zero quaternion", BAD, MALFORMED,
         lambda m: [_set(f"cameras.0.pose.orientation.{a}", 0.0)(m) for a in "xyzw"]),
    Case("right end-effector zero quaternion", BAD, MALFORMED,
         lambda m: [_set(f"right_ee_pose.orientation.{a}", 0.0)(m) for a in "xyzw"]),
    Case("right end-effector position inf", BAD, MALFORMED,
         _set("right_ee_pose.position.x", float("inf"))),
    Case("a camera the policy reads is missing", BAD, InputCheck.UNUSABLE, _drop_camera),
    Case("images smaller than the model input", BAD, InputCheck.UNUSABLE, _shrink),
    Case("two cameras named front", BAD, MALFORMED, _two_fronts),
    Case("one depth pixel inf", BAD, InputCheck.DEPTH_OUT_OF_RANGE,
         _depth_value(float("inf"), 1)),
    Case("one depth pixel -0.5 m", BAD, InputCheck.DEPTH_OUT_OF_RANGE, _depth_value(-0.5, 2)),
    Case("no depth return in any camera", BAD, InputCheck.UNUSABLE, _blind),
    Case("camera_info framed another camera's", BAD, InputCheck.WRONG_FRAME,
         _set("cameras.0.info.header.frame_id", "left_shoulder_optical")),
    Case("depth framed empty", BAD, InputCheck.WRONG_FRAME,
         _set("cameras.2.depth.header.frame_id", "")),
]


@pytest.mark.parametrize("case", POLICY_CASES, ids=lambda c: c.name)
def test_policy_observation(case: Case) -> None:
    msg = _policy_observation()
    case.change(msg)
    out = _read(msg)
    assert isinstance(out, Rejection), f"{case.name}: accepted"
    assert (out.code, out.check) == (case.code, case.check), out.message
    assert not isinstance(_read(_policy_observation("next")), Rejection)  # a good one is read


def test_depth_zero_means_no_return_and_is_read() -> None:
    """Exactly 0 is the "no return" convention (masked by the model): not out of range."""
    msg = _policy_observation()
    _depth_value(0.0, 0, pixels=100)(msg)
    assert not isinstance(_read(msg), Rejection)


# --- sim bridge: a received JointTrajectory ---------------------------------------------
def _trajectory(q: np.ndarray, times: np.ndarray, names: list[str] | None = None,
                velocities: np.ndarray | None = None,
                accelerations: np.ndarray | None = None) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names or robot.arm_joint_names()))
    for i, (row, t) in enumerate(zip(q, times, strict=True)):
        point = JointTrajectoryPoint(positions=[float(v) for v in row],
                                     time_from_start=conv.duration_to_msg(float(t)))
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[i]]
        if accelerations is not None:
            point.accelerations = [float(v) for v in accelerations[i]]
        msg.points.append(point)
    return msg


def _smooth(joint: int = 0, distance: float = 0.1, duration: float = 1.0,
            points: int = 31) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, points)
    q = np.tile(HOME14, (points, 1))
    q[:, joint] += distance * (1 - np.cos(np.pi * t / duration)) / 2
    return q, t


def _sim_verdict(msg: JointTrajectory, running: bool = True, stamp_ns: int = 0,
                 observed_at_ns: int = 10**9) -> tuple[EpisodeErrorCode, TrajectoryErrorCode]:
    """sim_bridge_node._on_trajectory up to the motion: (status code, check), or NONE/OK."""
    problem = request_problem(running, stamp_ns, observed_at_ns)
    try:
        if problem is not None:
            raise problem
        try:
            traj = conv.trajectory_from_msg(msg, strict=False)
        except conv.MessageError as err:
            raise TrajectoryError(TrajectoryErrorCode.MALFORMED, str(err)) from None
        validate_trajectory(traj, HOME14)
    except TrajectoryError as err:
        return err.code.episode_code, err.code
    return EpisodeErrorCode.NONE, TrajectoryErrorCode.OK


def _with(q_change: Callable[[np.ndarray, np.ndarray], None] | None = None, **kwargs):
    def make() -> JointTrajectory:
        q, t = _smooth()
        if q_change is not None:
            q_change(q, t)
        return _trajectory(q, t, **kwargs)
    return make


def _no_points() -> JointTrajectory:
    return JointTrajectory(joint_names=robot.arm_joint_names())


def _no_names() -> JointTrajectory:
    """No joint names, and points with no positions (consistent, so it decodes)."""
    msg = _with()()
    msg.joint_names = []
    for point in msg.points:
        point.positions = []
    return msg


def _velocities(scale: float, nan: bool = False):
    def make() -> JointTrajectory:
        q, t = _smooth()
        v = np.gradient(q, t, axis=0) * scale
        if nan:
            v[3, 2] = np.nan
        return _trajectory(q, t, velocities=v)
    return make


def _accelerations(value: float):
    def make() -> JointTrajectory:
        q, t = _smooth()
        a = np.zeros_like(q)
        a[5, 1] = value
        return _trajectory(q, t, accelerations=a)
    return make


def _ragged_velocities() -> JointTrajectory:
    q, t = _smooth()
    msg = _trajectory(q, t, velocities=np.zeros_like(q))
    msg.points[2].velocities = [0.0] * 3
    return msg


def _fingers(width: float):
    def make() -> JointTrajectory:
        q, t = _smooth()
        fingers = np.full((len(t), 4), width)
        return _trajectory(np.hstack([q, fingers]), t,
                           names=robot.arm_joint_names() + robot.finger_joint_names())
    return make


def _too_long() -> JointTrajectory:
    q, t = _smooth(duration=10_000.0, points=11)
    return _trajectory(q, t)


def _stamped(stamp_ns: int, running: bool = True):
    """A good trajectory delivered with this stamp (or with no episode running)."""
    def make() -> tuple[JointTrajectory, dict]:
        return _with()(), {"stamp_ns": stamp_ns, "running": running}
    return make


def _set_point(t_index: int, joint: int, value: float):
    def change(q: np.ndarray, t: np.ndarray) -> None:
        q[t_index, joint] = value
    return change


def _time(index: int, value: float):
    def change(q: np.ndarray, t: np.ndarray) -> None:
        t[index] = value
    return change


T, E = TrajectoryErrorCode, EpisodeErrorCode
SIM_CASES = [
    Case("no points", E.INVALID_TRAJECTORY, T.BAD_SHAPE, _no_points),
    Case("no joint names", E.INVALID_TRAJECTORY, T.BAD_JOINT_NAMES, _no_names),
    Case("first time negative", E.INVALID_TRAJECTORY, T.BAD_TIMES, _with(_time(0, -0.5))),
    Case("two points at one time", E.INVALID_TRAJECTORY, T.BAD_TIMES,
         _with(lambda q, t: t.__setitem__(6, t[5]))),
    Case("lasts 10000 s", E.INVALID_TRAJECTORY, T.BAD_TIMES, _too_long),
    Case("position +inf", E.INVALID_TRAJECTORY, T.NOT_FINITE,
         _with(_set_point(7, 9, float("inf")))),
    Case("given acceleration NaN", E.INVALID_TRAJECTORY, T.NOT_FINITE,
         _accelerations(float("nan"))),
    Case("given velocity 3x the limit", E.INVALID_TRAJECTORY, T.VELOCITY_LIMIT,
         _velocities(20.0)),
    Case("given velocity NaN", E.INVALID_TRAJECTORY, T.NOT_FINITE, _velocities(1.0, nan=True)),
    Case("velocities on some points only, 3 values", E.INVALID_TRAJECTORY, T.MALFORMED,
         _ragged_velocities),
    Case("given acceleration 100 rad/s^2", E.INVALID_TRAJECTORY, T.ACCELERATION_LIMIT,
         _accelerations(100.0)),
    Case("finger 1 m open", E.INVALID_TRAJECTORY, T.BEYOND_LIMITS, _fingers(1.0)),
    Case("finger negative", E.INVALID_TRAJECTORY, T.BEYOND_LIMITS, _fingers(-0.02)),
    Case("joint 1 past its lower limit", E.INVALID_TRAJECTORY, T.BEYOND_LIMITS,
         _with(_set_point(15, 0, -3.5))),
    Case("first point 0.1 rad off (tolerance 0.05)", E.INVALID_TRAJECTORY, T.START_MISMATCH,
         _with(lambda q, t: q.__setitem__((slice(None), 8), q[:, 8] + 0.1))),
    Case("no episode running", E.IGNORED_TRAJECTORY, T.NO_EPISODE, _stamped(0, running=False)),
    Case("stamped 0.5 s before the observation", E.IGNORED_TRAJECTORY, T.STALE,
         _stamped(5 * 10**8)),
]


@pytest.mark.parametrize("case", SIM_CASES, ids=lambda c: c.name)
def test_sim_trajectory(case: Case) -> None:
    made = case.change()
    msg, delivery = made if isinstance(made, tuple) else (made, {})
    assert _sim_verdict(msg, **delivery) == (case.code, case.check)
    # What the evaluator decides on: an ignored trajectory fails nothing, a refused one does.
    assert case.code.is_failure == (case.code != E.IGNORED_TRAJECTORY)
    # Nothing is kept from a refusal: a good trajectory from the same start is accepted.
    assert _sim_verdict(_with()()) == (EpisodeErrorCode.NONE, TrajectoryErrorCode.OK)


def test_the_message_level_tables_cover_at_least_forty_malformed_inputs() -> None:
    names = [c.name for c in PLANNER_CASES + POLICY_CASES + SIM_CASES]
    assert len(set(names)) == len(names)  # distinct
    assert len(names) >= 40, len(names)
