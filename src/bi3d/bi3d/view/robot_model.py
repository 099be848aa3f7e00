"""Every Panda link's world pose from a joint state, and the links' meshes, for drawing.

``bi3d.planning.kinematics`` follows only the chain base -> TCP (what IK and the traces
need); a picture of the arm needs every link, the fingers included, so this walks the whole
URDF tree of pybullet_data's ``franka_panda/panda.urdf`` (the model the sim loads). The
meshes drawn are the URDF's *collision* meshes (≈4k triangles for the whole arm, 0.4 MB of
``.obj``): the visual CAD meshes are ≈100k triangles per arm (docs/results/sim.md) and
would make every recording tens of MB heavier for a picture whose job is to show where the
arm is, and the collision meshes are also what the planner checks against.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pybullet_data

from bi3d import robot
from bi3d.geometry import pose_to_matrix

PANDA_URDF = "franka_panda/panda.urdf"


def _origin(element: ET.Element | None) -> np.ndarray:
    """A URDF ``<origin xyz rpy>`` (absent: identity) -> (4, 4)."""
    t = np.eye(4)
    if element is None:
        return t
    xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
    r, p, y = (float(v) for v in element.get("rpy", "0 0 0").split())
    # URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z: Rz Ry Rx.
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    t[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    t[:3, 3] = xyz
    return t


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(4, 4) rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    return t


@dataclass(frozen=True)
class UrdfJoint:
    """One joint: ``child`` sits at ``parent @ origin @ motion(value)``."""

    name: str
    kind: str  # revolute, continuous, prismatic or fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    axis: np.ndarray  # (3,) unit, in the joint frame
    mimic: str | None  # the joint whose value this one copies when it has none of its own

    def motion(self, value: float) -> np.ndarray:
        """The joint's own transform at ``value`` (rad or m)."""
        if self.kind in ("revolute", "continuous"):
            return _axis_rotation(self.axis, value)
        t = np.eye(4)
        if self.kind == "prismatic":
            t[:3, 3] = self.axis * value
        return t


@dataclass(frozen=True)
class LinkMesh:
    """A link's triangle mesh in the link frame (the URDF collision origin applied)."""

    link: str
    vertices: np.ndarray  # (V, 3) float32, m
    triangles: np.ndarray  # (F, 3) uint32


def read_obj(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a Wavefront ``.obj`` (polygons fanned into
    triangles; texture coordinates, normals and materials ignored)."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                vertices.append([float(v) for v in parts[1:4]])
            elif parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]  # 1-based or relative
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.asarray(vertices, dtype=np.float32).reshape(-1, 3), np.asarray(
        faces, dtype=np.uint32).reshape(-1, 3)


class PandaModel:
    """The Panda URDF as a tree: all link poses of one arm for a joint state, and meshes.

    Joint names in a bi3d ``JointState`` are the URDF's prefixed with the arm
    (``left_panda_joint1``, ``right_panda_finger_joint2``), as ``bi3d.robot`` defines them.
    """

    def __init__(self, urdf_path: str | None = None) -> None:
        self.urdf_path = urdf_path or os.path.join(pybullet_data.getDataPath(), PANDA_URDF)
        root = ET.parse(self.urdf_path).getroot()
        joints = []
        for j in root.iter("joint"):
            axis_el = j.find("axis")
            axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None
                                                 else "1 0 0").split()])
            norm = np.linalg.norm(axis)
            mimic = j.find("mimic")
            joints.append(UrdfJoint(
                name=j.get("name"), kind=j.get("type"), parent=j.find("parent").get("link"),
                child=j.find("child").get("link"), origin=_origin(j.find("origin")),
                axis=axis / norm if norm > 0 else axis,
                mimic=mimic.get("joint") if mimic is not None else None))
        children = {j.child for j in joints}
        roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
        if len(roots) != 1:
            raise ValueError(f"{self.urdf_path}: expected one root link, found {roots}")
        self.root_link = roots[0]
        # Parents before children, so one pass computes every link.
        order, frontier = [], [self.root_link]
        while frontier:
            link = frontier.pop(0)
            for j in joints:
                if j.parent == link:
                    order.append(j)
                    frontier.append(j.child)
        self.joints: tuple[UrdfJoint, ...] = tuple(order)
        self._collision: dict[str, tuple[str, np.ndarray]] = {}
        self._meshes: list[LinkMesh] | None = None
        base = os.path.dirname(self.urdf_path)
        for link in root.iter("link"):
            coll = link.find("collision")
            mesh = coll.find("geometry/mesh") if coll is not None else None
            if mesh is not None:
                filename = mesh.get("filename").removeprefix("package://")
                self._collision[link.get("name")] = (os.path.join(base, filename),
                                                     _origin(coll.find("origin")))

    @property
    def links(self) -> tuple[str, ...]:
        """Every link, the root first, parents before children."""
        return (self.root_link, *(j.child for j in self.joints))

    def meshes(self) -> list[LinkMesh]:
        """The links' collision meshes, in their link frames (read once per model)."""
        if self._meshes is None:
            out = []
            for link in self.links:
                if link not in self._collision:
                    continue
                path, origin = self._collision[link]
                vertices, triangles = read_obj(path)
                placed = vertices.astype(np.float64) @ origin[:3, :3].T + origin[:3, 3]
                out.append(LinkMesh(link, placed.astype(np.float32), triangles))
            self._meshes = out
        return self._meshes

    def link_transforms(self, arm: str, positions: Mapping[str, float]) -> dict[str, np.ndarray]:
        """World pose (4, 4) of every link of ``arm`` for joint ``positions`` (joint state
        names -> rad or m). The base sits at ``robot.ARM_BASE_POSITIONS[arm]``. A joint the
        state lacks takes its mimic's value when it has one; the 7 arm joints must be there
        (``KeyError`` names the missing ones): an arm drawn at made-up angles would mislead."""
        if arm not in robot.ARMS:
            raise ValueError(f"arm must be one of {robot.ARMS}, got {arm!r}")
        missing = [n for n in robot.ArmJointNames(arm).arm_joints if n not in positions]
        if missing:
            raise KeyError(f"joint state lacks joints {missing}")
        base = pose_to_matrix(np.array(robot.ARM_BASE_POSITIONS[arm]),
                              np.array(robot.ARM_BASE_ORIENTATION_XYZW))
        out = {self.root_link: base}
        for j in self.joints:
            value = positions.get(f"{arm}_{j.name}")
            if value is None and j.mimic is not None:
                value = positions.get(f"{arm}_{j.mimic}")
            out[j.child] = out[j.parent] @ j.origin @ j.motion(float(value or 0.0))
        return out


@functools.cache
def panda_model() -> PandaModel:
    """The pybullet_data Panda, parsed once per process."""
    return PandaModel()
