"""The simulator's true state as a ``Scene`` (for run-sequence, tests and ground truth)."""

from __future__ import annotations

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, GRASPABLES
from llmhrc.robot.sim.world import World


def _yaw(mat: np.ndarray) -> float:
    return float(np.arctan2(mat[1, 0], mat[0, 0]))


def object_center(world: World, name: str) -> np.ndarray:
    """World centre of a free object (its body origin is the bottom centre)."""
    cls = world.spec.objects[name].cls
    h = GRASPABLES[cls].height if cls in GRASPABLES else CONTAINERS[cls].height
    return world.body_pos(name) + world.body_mat(name) @ np.array([0.0, 0.0, h / 2.0])


def true_scene(world: World) -> Scene:
    objs: list[SceneObject] = []
    for name, p in world.spec.objects.items():
        c = object_center(world, name)
        if p.cls in GRASPABLES:
            g = GRASPABLES[p.cls]
            size = (2 * g.radius, 2 * g.radius, g.height)
        else:
            k = CONTAINERS[p.cls]
            size = (2 * k.radius_x, 2 * k.radius_y, k.height)
        yaw = _yaw(world.body_mat(name)) if p.cls in CONTAINERS else 0.0  # a box's turn on the table
        objs.append(SceneObject(name, p.cls, (float(c[0]), float(c[1]), float(c[2])), size, yaw))
    for a in world.spec.appliances:
        g = APPLIANCES[a]
        pos = world.body_pos(a)
        yaw = _yaw(world.body_mat(a))
        objs.append(SceneObject(a, a, tuple(float(v) for v in pos), (g.depth, g.width, g.height), yaw))  # type: ignore[arg-type]
        h = world.site_pos(f"{a}_handle")
        objs.append(SceneObject(f"{a}_handle", f"{a}_handle", tuple(float(v) for v in h), (0.03, 0.03, 0.14), yaw))  # type: ignore[arg-type]
        if g.has_knob:
            k = world.site_pos(f"{a}_knob")
            objs.append(SceneObject(f"{a}_knob", f"{a}_knob", tuple(float(v) for v in k), (0.03, 0.06, 0.06), yaw))  # type: ignore[arg-type]
    return Scene(tuple(objs))
