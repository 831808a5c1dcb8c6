"""Turn a target name (``apple``, ``plate_above``, ``microwave_handle``) into a grasp-site pose.

This is where the motion functions' knowledge of object kinds lives: objects are
taken from the side with the hand horizontal; handles and knobs from the front of
their appliance; ``_above`` places the held object's bottom 10 mm over the target's
top; ``_inside`` drops it over an open container's rim or sets it down on an
appliance's cavity floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from llmhrc.core import InvalidArgumentError, Pose, Scene, SceneObject, TargetName
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, GRASPABLES, TABLE_HEIGHT, Kind, kind_of
from llmhrc.core.geometry import rot_z

PLACE_CLEARANCE = 0.010  # the paper's "_above": 10 mm over the target
HAND_CLEARANCE = 0.04  # lowest grasp height above the support, so the palm clears it
RIM_CLEARANCE = 0.04  # the fingers pass this far over the rim of a container the object stands in
MIN_GRIP = 0.015  # the fingers close at least this far below the object's top
SPOT_MARGIN = 0.03  # metres kept clear of a container's walls for the error of its perceived pose
BOTTOM_DOOR_CLEARANCE = 0.04  # set down this much higher in a cavity behind an open bottom-hinged door
# what is carried into a side-hinged appliance comes down this far in front of its face (m); from
# 0.20 m out, 4 cm short of the face, an apple carried over the microwave's top scraped down it
OPENING_CLEARANCE = 0.05


@dataclass(frozen=True)
class Held:
    """What the gripper holds: the object and how far the grasp point is above its bottom."""

    name: str
    cls: str
    grasp_height: float


@dataclass(frozen=True)
class Target:
    """A resolved motion target.

    Attributes:
        pose: the grasp-site pose to reach.
        approach: unit vector the hand travels along for the last ``approach_distance``.
        approach_distance: length of the straight final approach.
        obj: the scene object targeted (None for a bare pose).
    """

    pose: Pose
    approach: np.ndarray
    approach_distance: float
    obj: SceneObject | None = None


def hand_rotation(approach: np.ndarray, fingers_vertical: bool = False) -> np.ndarray:
    """Grasp-site rotation for an approach along ``approach`` (level, or pitched down); the fingers
    close horizontally by default."""
    a = np.asarray(approach, dtype=float)
    a = a / np.linalg.norm(a)
    up = np.array([0.0, 0.0, 1.0])
    if fingers_vertical:
        x = np.cross(up, a)
        x /= np.linalg.norm(x)
    else:
        x = up - a * (a @ up)
        x /= np.linalg.norm(x)
    y = np.cross(a, x)
    return np.column_stack([x, y, a])


def facing(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])


def object_bottom(o: SceneObject) -> float:
    return float(o.position[2] - o.size[2] / 2.0)


def local_xy(obj: SceneObject, xy: np.ndarray) -> np.ndarray:
    """World point ``xy`` in ``obj``'s own horizontal frame (its centre, turned by its yaw)."""
    return rot_z(-obj.yaw)[:2, :2] @ (np.asarray(xy, float)[:2] - obj.p[:2])


def in_container(container: SceneObject, xy: np.ndarray) -> bool:
    """Whether world point ``xy`` lies within ``container``'s walls."""
    k = CONTAINERS[container.cls]
    q = local_xy(container, xy)
    return abs(q[0]) <= k.radius_x and abs(q[1]) <= k.radius_y


def container_around(obj: SceneObject, scene: Scene) -> SceneObject | None:
    """The open container (bowl, box; not a flat plate) ``obj`` stands in, if any."""
    for c in scene.objects:
        walled = c.cls in CONTAINERS and CONTAINERS[c.cls].height > CONTAINERS[c.cls].floor
        below_rim = walled and object_bottom(obj) < object_bottom(c) + CONTAINERS[c.cls].height
        if below_rim and c.name != obj.name and in_container(c, obj.p):
            return c
    return None


def free_spot(container: SceneObject, scene: Scene, held: Held | None) -> tuple[float, float, float]:
    """The point over an open container farthest from what already lies in it, and the contents' top.

    The spots kept ``SPOT_MARGIN`` further from the walls than an object needs: a perceived
    container is a few centimetres off, and a spot at the very edge would then be outside it.
    """
    k = CONTAINERS[container.cls]
    r = 0.04
    hx, hy = (max(0.0, h - r - 0.01 - SPOT_MARGIN) for h in (k.radius_x, k.radius_y))
    c = container.p
    contents = [
        o
        for o in scene.objects
        if o.name != container.name
        and (held is None or o.name != held.name)
        and kind_of(o.cls) is Kind.GRASPABLE
        and in_container(container, o.p)
    ]
    if not contents:
        return float(c[0]), float(c[1]), 0.0
    top = max(o.position[2] + o.size[2] / 2 for o in contents)
    inside = [local_xy(container, o.p) for o in contents]
    best, best_d = np.zeros(2), -1.0
    for fx in np.linspace(-1, 1, 5):
        for fy in np.linspace(-1, 1, 5):
            q = np.array([fx * hx, fy * hy])
            d = min(float(np.linalg.norm(q - p)) for p in inside)
            if d > best_d + 1e-9:
                best, best_d = q, d
    x, y = c[:2] + rot_z(container.yaw)[:2, :2] @ best
    return float(x), float(y), float(top)


def cavity_floor(appliance: SceneObject) -> np.ndarray:
    """The middle of ``appliance``'s cavity floor, in the world: where something put inside it stands."""
    (x0, x1), (y0, y1), (z0, _) = APPLIANCES[appliance.cls].cavity
    return appliance.p + rot_z(appliance.yaw) @ np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0, z0])


def resolve(name: str, scene: Scene, *, held: Held | None, workspace_yaw: float) -> Target:
    """Resolve ``name`` in ``scene``; raises UnknownObjectError or InvalidArgumentError."""
    t = TargetName.parse(name)
    obj = scene.get(t.base)
    try:
        kind = kind_of(obj.cls)
    except KeyError:
        raise InvalidArgumentError(f"{obj.name!r} is a {obj.cls!r}, which the motion functions cannot target") from None
    work = facing(workspace_yaw)
    lift = held.grasp_height if held else 0.0

    if kind in (Kind.HANDLE, Kind.KNOB) or (kind is Kind.APPLIANCE and not t.suffix):
        if t.suffix:
            raise InvalidArgumentError(f"{name!r}: a {kind.value} takes no {t.suffix} suffix")
        part = obj if kind is not Kind.APPLIANCE else scene.get(f"{obj.name}_handle")
        a = facing(part.yaw)
        vertical_fingers = part.cls.endswith("_handle") and APPLIANCES[part.cls[: -len("_handle")]].hinge == "bottom"
        return Target(Pose.from_matrix(part.p, hand_rotation(a, vertical_fingers)), a, 0.10, part)

    if kind is Kind.APPLIANCE:  # _inside / _above of an appliance
        g = APPLIANCES[obj.cls]
        a = facing(obj.yaw)
        if t.suffix == "_above":
            raise InvalidArgumentError(f"{name!r}: put things inside an appliance ({obj.name}_inside), not on top")
        (x0, x1), (y0, y1), (z0, _) = g.cavity
        # an open bottom-hinged door lies in front of the cavity: carry the object over its free
        # end, not as deep (the arm stays above the door), and let it down a little above the floor
        bottom = g.hinge == "bottom"
        over = BOTTOM_DOOR_CLEARANCE if bottom else 0.0
        depth = 0.30 if bottom else 0.45
        local = np.array([x0 + depth * (x1 - x0), (y0 + y1) / 2.0, z0 + 0.015 + over + lift])
        p = obj.p + rot_z(obj.yaw) @ local
        r = hand_rotation(a)
        approach = 0.20
        if bottom:  # hand rolled over: the wrist and arm pass above the door's free end
            r = r @ np.diag([-1.0, -1.0, 1.0])
        elif held is not None and held.cls in GRASPABLES:  # come down in front of the face, not on it
            approach = max(approach, local[0] + GRASPABLES[held.cls].radius + OPENING_CLEARANCE)
        return Target(Pose.from_matrix(p, r), a, approach, obj)

    # free objects and open containers
    top = object_bottom(obj) + obj.size[2]
    if t.suffix == "_above":
        p = np.array([obj.position[0], obj.position[1], top + PLACE_CLEARANCE + lift])
    elif t.suffix == "_inside":
        if kind is not Kind.CONTAINER:
            raise InvalidArgumentError(f"{name!r}: a {obj.cls} has no inside; use {obj.name}_above")
        rim = object_bottom(obj) + CONTAINERS[obj.cls].height
        x, y, contents_top = free_spot(obj, scene, held)
        p = np.array([x, y, max(rim, contents_top) + PLACE_CLEARANCE + lift])
    else:
        if kind is Kind.CONTAINER:
            raise InvalidArgumentError(
                f"{name!r}: a {obj.cls} is not picked up by the basic library; "
                f"move objects onto it with {obj.name}_above or {obj.name}_inside"
            )
        support = object_bottom(obj) if obj.size[2] > 0 else TABLE_HEIGHT
        z = max(float(obj.position[2]), support + HAND_CLEARANCE)
        around = container_around(obj, scene)
        if around is not None:  # the side grasp passes over the walls, or cannot take it
            rim = object_bottom(around) + CONTAINERS[around.cls].height
            z = max(z, rim + RIM_CLEARANCE)
            if obj.size[2] > 0 and z > object_bottom(obj) + obj.size[2] - MIN_GRIP:
                raise InvalidArgumentError(
                    f"{obj.name} sits in the {around.name} below its rim, where the basic library's side grasp "
                    f"cannot take it: take it out by hand, or teach the robot by demonstration"
                )
        p = np.array([obj.position[0], obj.position[1], z])
    return Target(Pose.from_matrix(p, hand_rotation(work)), work, 0.10, obj)
