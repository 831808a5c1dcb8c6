"""Algorithm 2: objects inside the equilateral triangle between the robot base and the target."""

from __future__ import annotations

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.catalog import Kind, kind_of


def in_triangle(point: np.ndarray, base_xy: np.ndarray, target_xy: np.ndarray) -> bool:
    """Is ``point`` (xy) inside the equilateral triangle with a vertex at the base and its
    opposite side's midpoint at the target?"""
    axis = target_xy - base_xy
    h = float(np.linalg.norm(axis))
    if h < 1e-9:
        return False
    a = axis / h
    rel = point - base_xy
    t = float(rel @ a)
    side = abs(float(rel @ np.array([-a[1], a[0]])))
    # the half-width grows from 0 at the vertex to h/sqrt(3) at the target side
    return 0.0 <= t <= h and side <= t / np.sqrt(3.0)


def obstacles_between(
    scene: Scene, target: str, base: tuple[float, float, float], *, ignore: tuple[str, ...] = ()
) -> list[SceneObject]:
    """Paper Algorithm 2: the scene's movable objects inside the detection triangle, nearest first.

    The target itself, fixtures (appliances and their parts) and ``ignore`` (e.g. the held
    object) are never obstacles.
    """
    tgt = scene.get(target)
    b = np.array(base[:2], dtype=float)
    t = tgt.p[:2]
    out = []
    for o in scene.objects:
        if o.name == tgt.name or o.name in ignore:
            continue
        try:
            kind = kind_of(o.cls)
        except KeyError:
            continue
        if kind not in (Kind.GRASPABLE, Kind.CONTAINER):
            continue
        if in_triangle(o.p[:2], b, t):
            out.append(o)
    return sorted(out, key=lambda o: float(np.linalg.norm(o.p[:2] - b)))
