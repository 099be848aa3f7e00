"""The planner's collision world: its own PyBullet DIRECT client with both arms, the table
and the scene objects of the latest observation.

One check = set 14 joints, move held objects with their hand, one broadphase+narrowphase
pass (``performCollisionDetection``), then filter the contact list by the pair rules:

- arm-arm, arm-table and self-collision are always checked (PyBullet skips parent-child
  link pairs; link7-hand and the finger pair touch in every pose and are disabled);
- scene objects are static, so object-object and object-table pairs cost nothing;
- a held object (``Attachment``) moves with its hand, its contacts with that hand are
  disabled, and it counts as part of its arm for the ignore-collision flags;
- ``ignore_collision[arm]`` (PerAct2) drops that arm's contacts with scene objects only.

Body names in results: ``left_arm``, ``right_arm``, ``table``, and each object's name.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
import pybullet as pb
import pybullet_data

from bi3d import robot
from bi3d.geometry import matrix_to_pose, pose_to_matrix
from bi3d.planning.kinematics import PANDA_URDF
from bi3d.types import Attachment, PrimitiveShape, SceneObjectState

# Table top of pybullet_data's table.urdf turned 90 deg at TABLE_POSITION: 1.0 m along x,
# 1.5 m along y. Modelled as a solid block down to the floor, so no plan passes under it.
TABLE_HALF_EXTENTS = (0.5, 0.75, robot.TABLE_TOP_HEIGHT / 2)
# Link index pairs (within one arm) in contact in every pose (FIELD-NOTES): panda_link7-hand
# and the two fingers.
ALWAYS_TOUCHING_LINKS = ((6, 8), (9, 10))
# Links of the hand that hold an object: its contacts with them are grasp, not collision.
GRASP_LINKS = (6, 7, 8, 9, 10, 11)
ARM_BODY = {"left": "left_arm", "right": "right_arm"}


@dataclass(frozen=True)
class Contact:
    """One penetrating contact: bodies and links by name, signed distance (m, < 0)."""

    body_a: str
    link_a: str
    body_b: str
    link_b: str
    distance: float


class CollisionWorld:
    """Collision checks of 14-D configurations (left 7 joints, then right 7)."""

    def __init__(self, contact_tolerance: float = 1e-3) -> None:
        """contact_tolerance: penetration depth (m) still counted as touching, not colliding."""
        self.contact_tolerance = float(contact_tolerance)
        self.client = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        self.arm_ids: dict[str, int] = {}
        for arm in robot.ARMS:
            self.arm_ids[arm] = pb.loadURDF(
                PANDA_URDF,
                robot.ARM_BASE_POSITIONS[arm],
                robot.ARM_BASE_ORIENTATION_XYZW,
                useFixedBase=True,
                flags=pb.URDF_USE_SELF_COLLISION,
                physicsClientId=self.client,
            )
        shape = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, physicsClientId=self.client
        )
        table_pos = (robot.TABLE_POSITION[0], robot.TABLE_POSITION[1], TABLE_HALF_EXTENTS[2])
        self.table_id = pb.createMultiBody(
            0, shape, basePosition=table_pos, physicsClientId=self.client
        )
        self._link_names = {
            j: pb.getJointInfo(self.arm_ids["left"], j, physicsClientId=self.client)[12].decode()
            for j in range(pb.getNumJoints(self.arm_ids["left"], physicsClientId=self.client))
        }
        self._link_names[-1] = "panda_link0"
        for arm_id in self.arm_ids.values():
            for a, b in ALWAYS_TOUCHING_LINKS:
                pb.setCollisionFilterPair(arm_id, arm_id, a, b, 0, physicsClientId=self.client)
            # The base stands at the table's edge; its mounting contact is not a collision.
            pb.setCollisionFilterPair(arm_id, self.table_id, -1, -1, 0, physicsClientId=self.client)
        # body id -> name, and for objects: which arm holds them (None when free).
        self._names: dict[int, str] = {self.table_id: "table"}
        self._arm_of_body: dict[int, str | None] = {self.table_id: None}
        for arm, arm_id in self.arm_ids.items():
            self._names[arm_id] = ARM_BODY[arm]
            self._arm_of_body[arm_id] = arm
        self._arm_bodies = frozenset(self.arm_ids.values())
        self._objects: dict[str, int] = {}
        self._held: dict[int, tuple[str, np.ndarray]] = {}  # body -> (arm, T_tcp_object)
        self.ignore_collision: dict[str, bool] = {arm: False for arm in robot.ARMS}
        self._q = np.full(2 * robot.NUM_ARM_JOINTS, np.nan)
        self.check_arm_arm = True
        self.checks = 0  # number of configurations checked, for benchmarks

    # ------------------------------------------------------------------ scene set-up
    def close(self) -> None:
        if self.client >= 0 and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = -1

    def __del__(self) -> None:  # the client is a C++ resource; free it with the world
        with contextlib.suppress(Exception):  # pybullet may be torn down at exit
            self.close()

    @property
    def object_names(self) -> list[str]:
        return list(self._objects)

    def set_fingers(self, finger_positions: np.ndarray) -> None:
        """Finger joints (4,): left f1 f2, right f1 f2 (m); they stay put while planning."""
        f = np.asarray(finger_positions, dtype=np.float64).reshape(4)
        for i, arm in enumerate(robot.ARMS):
            for k, j in enumerate(robot.URDF_FINGER_JOINT_INDICES):
                pb.resetJointState(self.arm_ids[arm], j, f[2 * i + k], physicsClientId=self.client)

    def set_ignore_collision(self, left: bool, right: bool) -> None:
        self.ignore_collision = {"left": bool(left), "right": bool(right)}

    def set_objects(self, objects: list[SceneObjectState], q14: np.ndarray) -> None:
        """Replace the scene objects; held ones keep their pose relative to the hand at q14."""
        for body in self._objects.values():
            pb.removeBody(body, physicsClientId=self.client)
            del self._names[body], self._arm_of_body[body]
        self._objects, self._held = {}, {}
        self._set_arms(np.asarray(q14, dtype=np.float64))
        for obj in objects:
            if obj.name in self._objects or obj.name in ("table", *ARM_BODY.values()):
                raise ValueError(f"scene object name {obj.name!r} is not unique")
            body = self._create_object(obj)
            self._objects[obj.name] = body
            self._names[body] = obj.name
            arm = {Attachment.LEFT: "left", Attachment.RIGHT: "right"}.get(obj.attached_to)
            self._arm_of_body[body] = arm
            if arm is not None:
                t_obj = pose_to_matrix(obj.pose.position, obj.pose.orientation_xyzw)
                self._held[body] = (arm, np.linalg.inv(self._tcp_matrix(arm)) @ t_obj)
                for link in GRASP_LINKS:
                    pb.setCollisionFilterPair(
                        body, self.arm_ids[arm], -1, link, 0, physicsClientId=self.client
                    )
        self._q[:] = np.nan  # held objects must be re-placed on the next check

    def _create_object(self, obj: SceneObjectState) -> int:
        kw: dict[str, list] = {
            "shapeTypes": [],
            "halfExtents": [],
            "radii": [],
            "lengths": [],
            "collisionFramePositions": [],
            "collisionFrameOrientations": [],
        }
        for prim in obj.primitives:
            dims = tuple(float(d) for d in prim.dimensions)
            if prim.shape == PrimitiveShape.BOX:
                kw["shapeTypes"].append(pb.GEOM_BOX)
                kw["halfExtents"].append([d / 2 for d in dims[:3]])
                kw["radii"].append(0.0)
                kw["lengths"].append(0.0)
            elif prim.shape == PrimitiveShape.SPHERE:
                kw["shapeTypes"].append(pb.GEOM_SPHERE)
                kw["halfExtents"].append([0.0, 0.0, 0.0])
                kw["radii"].append(dims[0])
                kw["lengths"].append(0.0)
            elif prim.shape == PrimitiveShape.CYLINDER:
                kw["shapeTypes"].append(pb.GEOM_CYLINDER)
                kw["halfExtents"].append([0.0, 0.0, 0.0])
                kw["radii"].append(dims[1])
                kw["lengths"].append(dims[0])
            else:
                raise ValueError(f"object {obj.name!r}: unsupported primitive {prim.shape!r}")
            kw["collisionFramePositions"].append(list(prim.pose.position))
            kw["collisionFrameOrientations"].append(list(prim.pose.orientation_xyzw))
        if not obj.primitives:
            raise ValueError(f"object {obj.name!r} has no collision primitives")
        shape = pb.createCollisionShapeArray(physicsClientId=self.client, **kw)
        # Held objects are dynamic (mass 1, never stepped) so Bullet checks them against the
        # static table and objects; free objects are static and skip each other for free.
        mass = 0.0 if obj.attached_to == Attachment.NONE else 1.0
        return pb.createMultiBody(
            mass,
            shape,
            basePosition=list(obj.pose.position),
            baseOrientation=list(obj.pose.orientation_xyzw),
            physicsClientId=self.client,
        )

    # ------------------------------------------------------------------ checking
    def _tcp_matrix(self, arm: str) -> np.ndarray:
        state = pb.getLinkState(
            self.arm_ids[arm],
            robot.URDF_TCP_LINK,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        return pose_to_matrix(np.array(state[4]), np.array(state[5]))

    def _set_arms(self, q14: np.ndarray) -> None:
        n = robot.NUM_ARM_JOINTS
        for i, arm in enumerate(robot.ARMS):
            pb.resetJointStatesMultiDof(
                self.arm_ids[arm],
                robot.URDF_ARM_JOINT_INDICES,
                [[float(v)] for v in q14[i * n : (i + 1) * n]],
                physicsClientId=self.client,
            )
        for body, (arm, t_rel) in self._held.items():
            pos, quat = matrix_to_pose(self._tcp_matrix(arm) @ t_rel)
            pb.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.client)
        self._q = q14.copy()

    def _ignored(self, body_a: int, body_b: int) -> bool:
        """Pair rule for the ignore-collision flags (see the module docstring)."""
        if self.table_id in (body_a, body_b):
            return False
        arm_a, arm_b = body_a in self._arm_bodies, body_b in self._arm_bodies
        if arm_a and arm_b:
            # arm-arm and self-collision are never ignored by the flags; check_arm_arm=False
            # is only for the plan-each-arm-alone baseline.
            return not self.check_arm_arm and body_a != body_b
        if arm_a or arm_b:
            return self.ignore_collision[self._arm_of_body[body_a if arm_a else body_b]]
        # object-object: at least one is held, and counts as part of its arm.
        return any(
            self._arm_of_body[b] is not None and self.ignore_collision[self._arm_of_body[b]]
            for b in (body_a, body_b)
        )

    def contacts(self, q14: np.ndarray, first_only: bool = False) -> list[Contact]:
        """Penetrating contacts at q14 (14,) after the pair rules; [] when valid."""
        q14 = np.asarray(q14, dtype=np.float64).reshape(2 * robot.NUM_ARM_JOINTS)
        self.checks += 1
        if not np.array_equal(q14, self._q):
            self._set_arms(q14)
        pb.performCollisionDetection(physicsClientId=self.client)
        found = []
        for cp in pb.getContactPoints(physicsClientId=self.client):
            if cp[8] >= -self.contact_tolerance or self._ignored(cp[1], cp[2]):
                continue
            found.append(
                Contact(
                    self._names[cp[1]],
                    self._link_name(cp[1], cp[3]),
                    self._names[cp[2]],
                    self._link_name(cp[2], cp[4]),
                    float(cp[8]),
                )
            )
            if first_only:
                break
        return found

    def _link_name(self, body: int, link: int) -> str:
        return self._link_names[link] if body in self._arm_bodies else "base"

    def is_valid(self, q14: np.ndarray) -> bool:
        """True when q14 (14,) is collision-free; a Python bool, as OMPL's checker needs."""
        return not self.contacts(q14, first_only=True)

    def collisions(self, q14: np.ndarray) -> list[tuple[str, str]]:
        """Distinct colliding body pairs at q14, names sorted within a pair, e.g.
        ``[("left_arm", "right_arm"), ("right_arm", "table")]``; self-collision is
        ``("left_arm", "left_arm")``."""
        pairs = {tuple(sorted((c.body_a, c.body_b))) for c in self.contacts(q14)}
        return sorted(pairs)  # type: ignore[return-value]

    def describe(self, q14: np.ndarray) -> str:
        """Human-readable collision text for error messages: bodies and links."""
        seen, parts = set(), []
        for c in self.contacts(q14):
            key = (c.body_a, c.link_a, c.body_b, c.link_b)
            if key not in seen:
                seen.add(key)
                parts.append(
                    f"{c.body_a}/{c.link_a} - {c.body_b}/{c.link_b} ({c.distance * 1000:.1f} mm)"
                )
        return "; ".join(parts) if parts else "no collision"
