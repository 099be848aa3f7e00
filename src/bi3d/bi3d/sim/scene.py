"""The bimanual PyBullet scene: table, two position-controlled Pandas, task objects.

Each scene owns its own physics client (DIRECT unless ``gui``), so several scenes (and the
planner's collision client) coexist in one process. A reset rebuilds the world from
scratch instead of ``restoreState``, which keeps motor targets and constraints
(FIELD-NOTES), so (task, variation, seed) reproduces an episode bit for bit.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pybullet_data

from bi3d import robot
from bi3d.geometry import matrix_to_pose, pose_to_matrix
from bi3d.sim.bodies import BodyFactory, BodySpec, LoadedBody, scene_object_states
from bi3d.sim.config import SceneConfig
from bi3d.sim.meshes import panda_urdf
from bi3d.types import Attachment, JointStateData, Pose, SceneObjectState

ARM_FORCES = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
_FINGER_LINKS = robot.URDF_FINGER_JOINT_INDICES
_GRASP_SETTLE_FRAMES = 16  # frames after a close command before a weld may form
_GRASP_DISTANCE = 0.006  # m between a finger and an object that counts as touching
# Finger closing directions in the hand frame: finger joint 1 sits at +y and closes
# towards -y, finger joint 2 mirrors it (panda.urdf joint axes 0 1 0 and 0 -1 0).
_FINGER_SIDES = (1.0, -1.0)
# A finger "squeezes" a body when the body-to-finger contact normal points at least this
# much (cosine) along the finger's outward side: the body lies between the fingers rather
# than beside them (two fingers resting on the outside of a ball both touch it, but
# squeeze nothing). cos 60 deg leaves room for round bodies and slightly tilted grasps.
_SQUEEZE_COS = 0.5


def load_floor(client: int) -> int:
    """Load the floor (pybullet_data's plane) into ``client``; returns its body id."""
    pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    return pb.loadURDF("plane.urdf", physicsClientId=client)


def load_table(client: int) -> int:
    """Load the table at ``robot.TABLE_POSITION`` into ``client``; returns its body id.

    With ``load_floor`` the one place that says where the static scenery is: the scene
    loads both, and the cameras' background renderer (``bi3d.sim.cameras``) loads the
    same two bodies into a client of its own, so its pictures of them are the scene's.
    """
    pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    return pb.loadURDF(
        "table/table.urdf", robot.TABLE_POSITION, pb.getQuaternionFromEuler((0, 0, np.pi / 2)),
        useFixedBase=True, physicsClientId=client)


class BimanualScene:
    """Two Franka Pandas at ``robot.ARM_BASE_POSITIONS`` facing +x over a table.

    The arms are drawn with low-poly visual meshes (``SceneConfig.arm_visual_face_fraction``,
    ``bi3d.sim.meshes``); their collision meshes, joints and inertias are pybullet_data's.
    """

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = config or SceneConfig()
        self.client = pb.connect(pb.GUI if self.config.gui else pb.DIRECT)
        self.bodies: dict[str, LoadedBody] = {}
        self.arm_ids: tuple[int, int] = (-1, -1)
        self.plane_id = -1
        self.table_id = -1
        self._factory: BodyFactory | None = None
        self.build()

    # ----------------------------------------------------------------- world building
    def build(self) -> None:
        """Rebuild the empty world: floor, table, both arms at home, grippers open."""
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        if self._factory is not None:
            self._factory.close()
        self._factory = BodyFactory(c)
        self.bodies = {}
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.config.time_step, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.plane_id = load_floor(c)
        self.table_id = load_table(c)
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        urdf = panda_urdf(self.config.arm_visual_face_fraction)
        ids = []
        for arm in robot.ARMS:
            rid = pb.loadURDF(urdf, robot.ARM_BASE_POSITIONS[arm],
                              robot.ARM_BASE_ORIENTATION_XYZW, useFixedBase=True,
                              flags=flags, physicsClientId=c)
            # Link 6 touches the hand in every pose, and the fingers touch each other.
            for a, b in ((5, robot.URDF_HAND_LINK), (6, robot.URDF_HAND_LINK), _FINGER_LINKS):
                pb.setCollisionFilterPair(rid, rid, a, b, 0, physicsClientId=c)
            for li in _FINGER_LINKS:
                pb.changeDynamics(rid, li, lateralFriction=1.5, physicsClientId=c)
            ids.append(rid)
        self.arm_ids = (ids[0], ids[1])
        self._gripper_open = [True, True]
        self._grasp_countdown = [-1, -1]
        self._weld_watch = [False, False]  # per arm: closed and settled, looking for welds
        self._attached: list[dict[str, int]] = [{}, {}]  # per arm: body name -> constraint
        self.frame = 0
        self.reset_arms(np.tile(robot.JOINT_HOME, 2))

    @property
    def static_body_ids(self) -> tuple[int, int]:
        """Bodies that never move or change in any task: the floor and the table."""
        return (self.plane_id, self.table_id)

    def add_body(self, spec: BodySpec) -> LoadedBody:
        """Load a task object; its name must be unique in the scene."""
        if spec.name in self.bodies:
            raise ValueError(f"a body named {spec.name!r} already exists")
        body = self._factory.load(spec)  # type: ignore[union-attr]
        self.bodies[spec.name] = body
        return body

    def close(self) -> None:
        """Disconnect the physics client; the scene is unusable afterwards."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1
        if self._factory is not None:
            self._factory.close()
            self._factory = None

    def __enter__(self) -> BimanualScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------- arm control
    def reset_arms(self, q14: np.ndarray, gripper_open: tuple[bool, bool] = (True, True)) -> None:
        """Teleport both arms to ``q14`` (14,) and hold them there (no physics)."""
        q14 = np.asarray(q14, dtype=np.float64).reshape(14)
        for a, rid in enumerate(self.arm_ids):
            q = q14[7 * a:7 * a + 7]
            for j, qj in zip(robot.URDF_ARM_JOINT_INDICES, q, strict=True):
                pb.resetJointState(rid, j, qj, 0.0, physicsClientId=self.client)
            w = robot.FINGER_OPEN_WIDTH if gripper_open[a] else robot.FINGER_CLOSED_WIDTH
            for j in _FINGER_LINKS:
                pb.resetJointState(rid, j, w, 0.0, physicsClientId=self.client)
            self._gripper_open[a] = bool(gripper_open[a])
        self.set_arm_targets(q14)
        for a in range(2):
            self.set_gripper(a, gripper_open[a])

    def set_arm_targets(self, q14: np.ndarray, qd14: np.ndarray | None = None) -> None:
        """Position targets (14,) rad for both arms; optional velocity feed-forward (14,)."""
        q14 = np.asarray(q14, dtype=np.float64).reshape(14)
        qd14 = np.zeros(14) if qd14 is None else np.asarray(qd14, dtype=np.float64).reshape(14)
        for a, rid in enumerate(self.arm_ids):
            s = slice(7 * a, 7 * a + 7)
            pb.setJointMotorControlArray(
                rid, robot.URDF_ARM_JOINT_INDICES, pb.POSITION_CONTROL,
                targetPositions=q14[s], targetVelocities=qd14[s], forces=ARM_FORCES,
                positionGains=[0.3] * 7, velocityGains=[1.0] * 7, physicsClientId=self.client)

    def set_gripper(self, arm: int, open_: bool) -> None:
        """Command one gripper (0 left, 1 right) open or closed; opening releases grasps."""
        rid = self.arm_ids[arm]
        w = robot.FINGER_OPEN_WIDTH if open_ else robot.FINGER_CLOSED_WIDTH
        pb.setJointMotorControlArray(
            rid, _FINGER_LINKS, pb.POSITION_CONTROL, targetPositions=[w, w],
            forces=[self.config.finger_force] * 2, positionGains=[0.2, 0.2],
            physicsClientId=self.client)
        if open_:
            self.release(arm)
            self._grasp_countdown[arm] = -1
            self._weld_watch[arm] = False
        elif self._gripper_open[arm]:
            self._grasp_countdown[arm] = _GRASP_SETTLE_FRAMES
        self._gripper_open[arm] = bool(open_)

    @property
    def gripper_open(self) -> tuple[bool, bool]:
        """Commanded gripper states (left, right); True = open."""
        return (self._gripper_open[0], self._gripper_open[1])

    # ---------------------------------------------------------------------- stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (1/240 s each)."""
        for _ in range(n):
            pb.stepSimulation(physicsClientId=self.client)

    def step_frame(self) -> None:
        """One control frame: ``substeps_per_frame`` physics steps plus grasp bookkeeping."""
        self.step(self.config.substeps_per_frame)
        self.frame += 1
        for a in range(2):
            if self._grasp_countdown[a] > 0:
                self._grasp_countdown[a] -= 1
                if self._grasp_countdown[a] == 0:
                    self._weld_watch[a] = True
            if self._weld_watch[a]:
                # Every frame while closed: a big or off-centre body may reach the second
                # finger only after the first one has pushed it a little.
                self._try_attach(a)

    # ----------------------------------------------------------------------- reading
    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (14,) rad, left then right."""
        return np.concatenate([self._joint_values(rid, robot.URDF_ARM_JOINT_INDICES, 0)
                               for rid in self.arm_ids])

    def joint_velocities(self) -> np.ndarray:
        """Arm joint velocities (14,) rad/s."""
        return np.concatenate([self._joint_values(rid, robot.URDF_ARM_JOINT_INDICES, 1)
                               for rid in self.arm_ids])

    def finger_positions(self) -> np.ndarray:
        """Finger joint positions (4,) m, left arm's two then right arm's two."""
        return np.concatenate([self._joint_values(rid, _FINGER_LINKS, 0)
                               for rid in self.arm_ids])

    def joint_state(self) -> JointStateData:
        """All 18 joints in ``robot.all_joint_names()`` order."""
        vel_f = np.concatenate([self._joint_values(r, _FINGER_LINKS, 1) for r in self.arm_ids])
        return JointStateData(robot.all_joint_names(),
                              np.concatenate([self.joint_positions(), self.finger_positions()]),
                              np.concatenate([self.joint_velocities(), vel_f]))

    def _joint_values(self, rid: int, joints: tuple[int, ...], k: int) -> np.ndarray:
        states = pb.getJointStates(rid, joints, physicsClientId=self.client)
        return np.array([s[k] for s in states])

    def tcp_pose(self, arm: int) -> Pose:
        """World pose of one arm's tool centre point (``robot.URDF_TCP_LINK``), xyzw."""
        st = pb.getLinkState(self.arm_ids[arm], robot.URDF_TCP_LINK,
                             computeForwardKinematics=True, physicsClientId=self.client)
        return Pose(np.array(st[4]), np.array(st[5]))

    def tcp_poses(self) -> tuple[Pose, Pose]:
        return (self.tcp_pose(0), self.tcp_pose(1))

    def body_pose(self, name: str) -> Pose:
        pos, orn = pb.getBasePositionAndOrientation(self.bodies[name].body_id,
                                                    physicsClientId=self.client)
        return Pose(np.array(pos), np.array(orn))

    def joint_position(self, body: str, link: str) -> float:
        """Position of an articulated object's joint (the joint whose child is ``link``)."""
        b = self.bodies[body]
        return float(pb.getJointState(b.body_id, b.link_index[link],
                                      physicsClientId=self.client)[0])

    def scene_objects(self) -> list[SceneObjectState]:
        """Collision primitives of every task object (one entry per link)."""
        out = []
        for name, body in self.bodies.items():
            att = Attachment.NONE
            if name in self._attached[0]:
                att = Attachment.LEFT
            elif name in self._attached[1]:
                att = Attachment.RIGHT
            out.extend(scene_object_states(self.client, body, att))
        return out

    # ------------------------------------------------------------------------ grasps
    def touching(self, arm: int, body: str) -> tuple[bool, bool]:
        """Whether each finger of ``arm`` is within a few mm of ``body``."""
        bid = self.bodies[body].body_id
        return tuple(  # type: ignore[return-value]
            len(pb.getClosestPoints(self.arm_ids[arm], bid, _GRASP_DISTANCE, linkIndexA=li,
                                    physicsClientId=self.client)) > 0
            for li in _FINGER_LINKS)

    def squeezing(self, arm: int, body: str) -> bool:
        """Whether both fingers of ``arm`` touch ``body`` from either side of it.

        Each finger must be within ``_GRASP_DISTANCE`` of the body with the contact normal
        (body to finger) pointing along that finger's outward side: the body is between
        the fingers. Says nothing about the gripper command (``holding`` adds that).
        """
        c, rid, bid = self.client, self.arm_ids[arm], self.bodies[body].body_id
        hand = pb.getLinkState(rid, robot.URDF_HAND_LINK, computeForwardKinematics=True,
                               physicsClientId=c)
        y_hand = np.array(pb.getMatrixFromQuaternion(hand[5])).reshape(3, 3)[:, 1]
        for li, side in zip(_FINGER_LINKS, _FINGER_SIDES, strict=True):
            pts = pb.getClosestPoints(rid, bid, _GRASP_DISTANCE, linkIndexA=li,
                                      physicsClientId=c)
            if not any(float(np.dot(p[7], y_hand)) * side >= _SQUEEZE_COS for p in pts):
                return False
        return True

    def holding(self, arm: int, body: str) -> bool:
        """True when ``arm`` holds ``body``: its gripper is commanded closed (closing or
        closed) and either both fingers squeeze the body (``squeezing``) or the body is
        welded to the hand. Welds form under the same rule (``_try_attach``) or by an
        explicit ``attach``, which closes the gripper; an open gripper never holds."""
        if self._gripper_open[arm]:
            return False
        return body in self._attached[arm] or self.squeezing(arm, body)

    def attached(self, arm: int) -> list[str]:
        """Names of bodies fixed to ``arm``'s hand by an attach constraint."""
        return list(self._attached[arm])

    def _try_attach(self, arm: int) -> None:
        """Weld the bodies ``arm`` holds by the grasp rule, if welding applies to them.

        "auto" welds only bodies whose spec asks for the fallback (``attach_on_grasp``:
        bodies friction cannot hold); "attach" welds any graspable body; "friction" never
        welds. Either way both fingers must squeeze the body: one finger never welds.
        """
        mode = self.config.grasp_mode
        if mode == "friction" or self._gripper_open[arm]:
            return
        for name, body in self.bodies.items():
            spec = body.spec
            if not spec.graspable or name in self._attached[arm]:
                continue
            if mode == "auto" and not spec.attach_on_grasp:
                continue
            if self.squeezing(arm, name):
                self.attach(arm, name)

    def attach(self, arm: int, body: str) -> None:
        """Fix ``body`` (the link a finger touches, else its base) to ``arm``'s hand.

        A weld stands for a closed hand, so this also commands the gripper closed (tests
        use it to set a held state directly); opening the gripper removes the weld.
        """
        if self._gripper_open[arm]:
            self.set_gripper(arm, False)
        c, rid, b = self.client, self.arm_ids[arm], self.bodies[body]
        link = self._touched_link(arm, b)
        hand = pb.getLinkState(rid, robot.URDF_HAND_LINK, computeForwardKinematics=True,
                               physicsClientId=c)
        if link < 0:
            cpos, corn = pb.getBasePositionAndOrientation(b.body_id, physicsClientId=c)
        else:
            st = pb.getLinkState(b.body_id, link, computeForwardKinematics=True,
                                 physicsClientId=c)
            cpos, corn = st[0], st[1]
        rel = np.linalg.inv(pose_to_matrix(np.array(hand[0]), np.array(hand[1]))) @ \
            pose_to_matrix(np.array(cpos), np.array(corn))
        pos, orn = matrix_to_pose(rel)
        cid = pb.createConstraint(rid, robot.URDF_HAND_LINK, b.body_id, link, pb.JOINT_FIXED,
                                  (0, 0, 0), pos, (0, 0, 0), orn, physicsClientId=c)
        pb.changeConstraint(cid, maxForce=400.0, physicsClientId=c)
        self._attached[arm][body] = cid

    def _touched_link(self, arm: int, body: LoadedBody) -> int:
        pts = pb.getClosestPoints(self.arm_ids[arm], body.body_id, _GRASP_DISTANCE,
                                  linkIndexA=_FINGER_LINKS[0], physicsClientId=self.client)
        pts = pts or pb.getClosestPoints(self.arm_ids[arm], body.body_id, _GRASP_DISTANCE,
                                         linkIndexA=_FINGER_LINKS[1],
                                         physicsClientId=self.client)
        return int(pts[0][4]) if pts else -1

    def release(self, arm: int) -> None:
        """Remove every attach constraint of ``arm``."""
        for cid in self._attached[arm].values():
            pb.removeConstraint(cid, physicsClientId=self.client)
        self._attached[arm] = {}
