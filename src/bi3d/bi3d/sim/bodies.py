"""Objects built from primitives: a spec -> generated URDF -> PyBullet body.

Every task object (rigid or articulated: drawers, buttons, hinged lids) is described as
links of box/sphere/cylinder primitives, written as URDF into a temp dir and loaded. Because
the spec is kept, the planner's collision primitives come straight from it.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from bi3d.types import Attachment, Pose, Primitive, PrimitiveShape, SceneObjectState

_SHAPES = {"box": PrimitiveShape.BOX, "sphere": PrimitiveShape.SPHERE,
           "cylinder": PrimitiveShape.CYLINDER}


@dataclass
class Prim:
    """One primitive in its link frame. dims: box full extents (x,y,z); sphere (r,);
    cylinder (height, radius) along the local z axis."""

    shape: str
    dims: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    collide: bool = True  # False: visual only (target markers)

    def __post_init__(self) -> None:
        need = {"box": 3, "sphere": 1, "cylinder": 2}
        if self.shape not in need:
            raise ValueError(f"shape {self.shape!r}: use one of {list(need)}")
        if len(self.dims) != need[self.shape]:
            raise ValueError(f"{self.shape} needs {need[self.shape]} dims, got {self.dims}")

    def geometry_xml(self) -> str:
        if self.shape == "box":
            return '<box size="{} {} {}"/>'.format(*self.dims)
        if self.shape == "sphere":
            return f'<sphere radius="{self.dims[0]}"/>'
        return f'<cylinder length="{self.dims[0]}" radius="{self.dims[1]}"/>'


@dataclass
class Link:
    """A link with its joint to ``parent`` (ignored for the base link).

    joint: "fixed", "revolute" or "prismatic"; origin of the joint in the parent frame.
    """

    name: str
    prims: list[Prim]
    mass: float = 0.1
    parent: str = ""
    joint: str = "fixed"
    origin_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    origin_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limits: tuple[float, float] = (0.0, 0.0)


@dataclass
class BodySpec:
    """A whole object: links[0] is the base."""

    name: str
    links: list[Link]
    position: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    fixed_base: bool = False
    friction: float = 1.0
    # Weld fallback: the hand welds this body (fixed constraint) once it holds it by the
    # grasp rule (both fingers squeeze it, gripper closed; BimanualScene.squeezing). Only for
    # bodies friction cannot hold; everything else is held by the 20 N fingers alone.
    attach_on_grasp: bool = False
    graspable: bool = True
    passive_joint_force: float = 0.5  # N or N*m of joint friction on articulated links

    def to_urdf(self) -> str:
        out = [f'<?xml version="1.0"?>\n<robot name="{self.name}">']
        n_mat = 0
        for link in self.links:
            out.append(f'<link name="{link.name}"><inertial><origin xyz="0 0 0"/>'
                       f'<mass value="{link.mass}"/>{_inertia(link)}</inertial>')
            for pr in link.prims:
                org = '<origin xyz="{} {} {}" rpy="{} {} {}"/>'.format(*pr.xyz, *pr.rpy)
                n_mat += 1  # PyBullet caches materials by name: one name per colour use
                out.append(f'<visual>{org}<geometry>{pr.geometry_xml()}</geometry>'
                           f'<material name="m{n_mat}">'
                           '<color rgba="{} {} {} {}"/></material></visual>'.format(*pr.rgba))
                if pr.collide:
                    out.append(f'<collision>{org}<geometry>{pr.geometry_xml()}</geometry>'
                               '</collision>')
            out.append("</link>")
        for link in self.links[1:]:
            lim = ""
            if link.joint != "fixed":
                lim = (f'<limit lower="{link.limits[0]}" upper="{link.limits[1]}" '
                       'effort="100" velocity="2"/>')
            out.append(
                f'<joint name="{link.name}_joint" type="{link.joint}">'
                f'<parent link="{link.parent}"/><child link="{link.name}"/>'
                '<origin xyz="{} {} {}" rpy="{} {} {}"/>'.format(*link.origin_xyz,
                                                                 *link.origin_rpy)
                + '<axis xyz="{} {} {}"/>'.format(*link.axis) + f"{lim}</joint>")
        out.append("</robot>")
        return "\n".join(out)


def _inertia(link: Link) -> str:
    # A rough box inertia from the primitives' spread keeps PyBullet's solver stable.
    ext = 0.05
    for pr in link.prims:
        ext = max(ext, float(np.max(np.abs(pr.xyz))) + max(pr.dims))
    i = link.mass * ext * ext / 6.0
    return f'<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>'


@dataclass
class LoadedBody:
    """A spec loaded into a client: body id and link name -> link index (-1 base)."""

    spec: BodySpec
    body_id: int
    link_index: dict[str, int] = field(default_factory=dict)

    @property
    def joint_indices(self) -> dict[str, int]:
        """Movable links' joint indices by link name."""
        return {n: i for n, i in self.link_index.items()
                if i >= 0 and self.spec.links[i + 1].joint != "fixed"}


class BodyFactory:
    """Writes specs as URDF into a private temp dir and loads them into one client."""

    def __init__(self, client: int) -> None:
        self._client = client
        self._dir = tempfile.TemporaryDirectory(prefix="bi3d_urdf_")
        self._count = 0

    def load(self, spec: BodySpec) -> LoadedBody:
        self._count += 1
        path = os.path.join(self._dir.name, f"{self._count:04d}_{spec.name}.urdf")
        with open(path, "w") as f:
            f.write(spec.to_urdf())
        bid = pb.loadURDF(path, spec.position, spec.orientation_xyzw,
                          useFixedBase=spec.fixed_base, physicsClientId=self._client)
        link_index = {spec.links[0].name: -1}
        for j in range(pb.getNumJoints(bid, physicsClientId=self._client)):
            info = pb.getJointInfo(bid, j, physicsClientId=self._client)
            link_index[info[12].decode()] = j
            if info[2] != pb.JOINT_FIXED:
                # Default motors lock joints; a small velocity motor acts as joint friction.
                pb.setJointMotorControl2(bid, j, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                         force=spec.passive_joint_force,
                                         physicsClientId=self._client)
        for li in link_index.values():
            pb.changeDynamics(bid, li, lateralFriction=spec.friction,
                              physicsClientId=self._client)
        return LoadedBody(spec, bid, link_index)

    def close(self) -> None:
        self._dir.cleanup()


def link_pose(client: int, body: LoadedBody, link: str) -> Pose:
    """World pose of a link frame (base: the body frame, inertial origin is at it)."""
    li = body.link_index[link]
    if li < 0:
        pos, orn = pb.getBasePositionAndOrientation(body.body_id, physicsClientId=client)
    else:
        st = pb.getLinkState(body.body_id, li, computeForwardKinematics=True,
                             physicsClientId=client)
        pos, orn = st[4], st[5]
    return Pose(np.array(pos), np.array(orn))


def scene_object_states(client: int, body: LoadedBody,
                        attached: Attachment = Attachment.NONE) -> list[SceneObjectState]:
    """One ``SceneObjectState`` per link ("body/link"), primitives in the link frame."""
    out = []
    for link in body.spec.links:
        prims = [Primitive(_SHAPES[p.shape], tuple(float(d) for d in p.dims),
                           Pose(np.array(p.xyz), np.array(pb.getQuaternionFromEuler(p.rpy))))
                 for p in link.prims if p.collide]
        if not prims:
            continue
        name = body.spec.name if link is body.spec.links[0] else f"{body.spec.name}/{link.name}"
        out.append(SceneObjectState(name, link_pose(client, body, link.name), prims, attached))
    return out


def box_body(name: str, size: tuple[float, float, float], position, rgba, mass=0.2,
             orientation_xyzw=(0.0, 0.0, 0.0, 1.0), **kw) -> BodySpec:
    """A single-box rigid body."""
    return BodySpec(name, [Link("base", [Prim("box", size, rgba=rgba)], mass=mass)],
                    tuple(position), tuple(orientation_xyzw), **kw)
