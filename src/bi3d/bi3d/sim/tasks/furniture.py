"""What the articulated furniture (fridge, oven) shares: an open-fronted box, a side-hinged
door with a handle bar on standoffs, and the left hand's keyposes that swing it open."""

from __future__ import annotations

from bi3d.sim.bodies import Prim
from bi3d.sim.tasks.base import KeyposeBuilder, offset
from bi3d.types import Pose

Rgba = tuple[float, float, float, float]


def open_box(depth: float, width: float, height: float, wall: float, rgba: Rgba) -> list[Prim]:
    """Floor, top, both sides and back of a box open at its front (-x), in a frame at the
    centre of its footprint on the table, x towards the back (m)."""
    d, w, h, t = depth, width, height, wall
    return [Prim("box", (d, w, t), (0, 0, t / 2), rgba=rgba),  # floor
            Prim("box", (d, w, t), (0, 0, h - t / 2), rgba=rgba),  # top
            Prim("box", (d, t, h), (0, w / 2 - t / 2, h / 2), rgba=rgba),
            Prim("box", (d, t, h), (0, -w / 2 + t / 2, h / 2), rgba=rgba),
            Prim("box", (t, w, h), (d / 2 - t / 2, 0, h / 2), rgba=rgba)]  # back


def hinged_door(width: float, height: float, wall: float, standoff: float, handle_in: float,
                handle_down: float, rgba: Rgba, handle_rgba: Rgba, bar: float = 0.1
                ) -> list[Prim]:
    """A door in its hinge frame (the box's outer front-left corner), spanning -y from it,
    with a horizontal handle bar ``handle_down`` below its top and ``handle_in`` from its
    free edge, held ``standoff`` out on two posts clear of the fingers (m)."""
    w, h, t, s = width, height, wall, standoff
    hb, zb = -(w - handle_in), h - handle_down
    door = [Prim("box", (t, w, h), (t / 2, -w / 2, h / 2), rgba=rgba),
            Prim("box", (0.014, bar, 0.014), (-s, hb, zb), rgba=handle_rgba)]
    for sy in (1, -1):  # standoffs at the bar's ends
        door.append(Prim("box", (s, 0.014, 0.014), (-s / 2, hb + sy * (bar / 2 - 0.007), zb),
                         rgba=handle_rgba))
    return door


def swing_door_open(kb: KeyposeBuilder, handle: Pose, arc: list[Pose]) -> None:
    """Left-hand keyposes: above the handle, on it, close, follow ``arc`` (short chords of
    the hinge's circle, so the held door follows), open. Each gripper change is a keypose of
    its own, at rest: a planner's trajectory interpolates the finger width."""
    kb.add(offset(handle, dz=0.1))
    kb.add(handle)
    kb.add(None, None, left_open=False)
    for pose in arc:
        kb.add(pose)
    kb.add(None, None, left_open=True)
