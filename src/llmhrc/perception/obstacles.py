"""Algorithm 2: objects inside the equilateral triangle between the robot base and the target."""

from __future__ import annotations

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.catalog import Kind, kind_of


def in_triangle(point: np.ndarray, base_xy: np.ndarray, target_xy: np.ndarray, short_of: float = 0.0) -> bool:
    """Is ``point`` (xy) inside the equilateral triangle with a vertex at the base and its
    opposite side's midpoint at the target (and at least ``short_of`` nearer the base than it)?"""
    axis = target_xy - base_xy
    h = float(np.linalg.norm(axis))
    if h < 1e-9:
        return False
    a = axis / h
    rel = point - base_xy
    t = float(rel @ a)
    side = abs(float(rel @ np.array([-a[1], a[0]])))
    # the half-width grows from 0 at the vertex to h/sqrt(3) at the target side
    return 0.0 <= t <= h - short_of and side <= t / np.sqrt(3.0)


def obstacles_between(
    scene: Scene,
    target: str,
    base: tuple[float, float, float],
    *,
    ignore: tuple[str, ...] = (),
    kinds: tuple[Kind, ...] = (Kind.GRASPABLE, Kind.CONTAINER),
    short_of: float = 0.0,
) -> list[SceneObject]:
    """Paper Algorithm 2: the scene's movable objects inside the detection triangle, nearest first.

    The target itself, fixtures (appliances and their parts) and ``ignore`` (e.g. the held
    object) are never obstacles; ``kinds`` are the kinds of object that count; ``short_of``
    leaves out what stands beside the target rather than in front of it (less than that much
    nearer the base).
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
        if kind not in kinds:
            continue
        if in_triangle(o.p[:2], b, t, short_of):
            out.append(o)
    return sorted(out, key=lambda o: float(np.linalg.norm(o.p[:2] - b)))


def free_place(
    scene: Scene,
    obj: SceneObject,
    table: tuple[tuple[float, float], tuple[float, float]],
    keep_clear: list[tuple[np.ndarray, np.ndarray]],
    *,
    clearance: float = 0.09,
    step: float = 0.03,
    approach: np.ndarray | None = None,
    within: float = np.inf,
) -> tuple[float, float] | None:
    """A free spot on the table for ``obj``, nearest to it, off every path in ``keep_clear``.

    Args:
        table: ((x_min, x_max), (y_min, y_max)) of where things may be set down.
        keep_clear: (base_xy, target_xy) triangles (Algorithm 2's) the spot must lie outside.
        clearance: free table around the spot, beyond the objects' own footprints.
        approach: the hand's horizontal approach direction: no object may stand in the lane the
            hand comes along to the spot (``APPROACH_LANE`` deep, the hand's width wide).
        within: the spot lies at most this far from ``obj``.
    """
    (x0, x1), (y0, y1) = table
    others = [o for o in scene.objects if o.name != obj.name and _kind(o.cls) not in (Kind.HANDLE, Kind.KNOB)]
    best: tuple[float, float] | None = None
    best_d = np.inf
    for x in np.arange(x0, x1 + 1e-9, step):
        for y in np.arange(y0, y1 + 1e-9, step):
            p = np.array([x, y])
            d = float(np.linalg.norm(p - obj.p[:2]))
            if d >= best_d or d > within:
                continue
            if any(in_triangle(p, b, t) for b, t in keep_clear):
                continue
            if any(_too_close(p, o, obj, clearance) for o in others):
                continue
            if approach is not None and any(_in_lane(p, o, obj, approach) for o in others):
                continue
            best, best_d = (float(x), float(y)), d
    return best


CLEARANCES = (0.09, 0.05, 0.03, 0.02)  # free table around a set-down spot, roomiest first


def roomiest_place(
    scene: Scene,
    obj: SceneObject,
    table: tuple[tuple[float, float], tuple[float, float]],
    keep_clear: list[tuple[np.ndarray, np.ndarray]],
    *,
    approach: np.ndarray | None = None,
    within: float = np.inf,
) -> tuple[float, float] | None:
    """``free_place`` with the most free table around it that a crowded table still leaves
    (``CLEARANCES``); None when not even the tightest fits."""
    for c in CLEARANCES:
        spot = free_place(scene, obj, table, keep_clear, clearance=c, approach=approach, within=within)
        if spot is not None:
            return spot
    return None


APPROACH_LANE = 0.45  # metres before a spot that the hand and what it carries sweep through
HAND_HALF_WIDTH = 0.05  # the open fingers' half-width across the approach


def _in_lane(p: np.ndarray, o: SceneObject, moving: SceneObject, approach: np.ndarray) -> bool:
    """Whether ``o`` stands in the lane along which the hand brings ``moving`` to ``p``."""
    a = np.asarray(approach[:2], dtype=float)
    a = a / np.linalg.norm(a)
    rel = o.p[:2] - p
    back = -float(rel @ a)  # how far before the spot, along the approach
    side = abs(float(rel @ np.array([-a[1], a[0]])))
    reach = max(o.size[:2]) / 2.0 + max(HAND_HALF_WIDTH, max(moving.size[:2]) / 2.0)
    return 0.0 < back < APPROACH_LANE and side < reach


def _too_close(p: np.ndarray, o: SceneObject, moving: SceneObject, clearance: float) -> bool:
    half = np.asarray(o.size[:2], dtype=float) / 2.0 + max(moving.size[:2]) / 2.0 + clearance
    rel = np.abs(p - o.p[:2])
    return bool((rel <= half).all())


def _kind(cls: str) -> Kind | None:
    try:
        return kind_of(cls)
    except KeyError:
        return None
