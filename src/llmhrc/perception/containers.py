"""Open-top containers placed from their depth points: a plate's top, a storage box's walls.

A container's detection box gives a first guess of where it stands (its visible front one
radius nearer than its centre). That guess is centimetres off for a flat plate (its visible top
starts well behind the front edge) and for a storage box (seen at an angle, its box cut off at
the frame's border, or with something inside it). Here the guess is refined from the depth
points over the box at the container's height above its support:

- a flat one (plate): the middle of the points of its top;
- a rectangular one (storage box): a rectangle of the box's size fitted to the points of its
  walls (outer front, rim, inner sides), which also gives its yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from llmhrc.core.catalog import CONTAINERS
from llmhrc.perception.geometry import grid_points

MIN_POINTS = 40  # fewer wall or top points than this: keep the first guess
SEARCH_RADIUS = 1.6  # points this many container radii from the first guess may be the container's
WALL_BAND = (0.02, 0.012)  # metres above the support and above the rim: the walls, not the floor or contents
FIT_SCALE = 0.01  # metres: the robust loss's scale for a wall point's distance to the rectangle
MAX_SHIFT = 0.2  # metres: a fit further than this from the first guess is not trusted
FLAT = 0.5  # a round container lower than this share of its radius is flat (a plate)


@dataclass(frozen=True)
class ContainerFit:
    """A container's refined footprint centre, yaw and the share of its points the fit explains."""

    x: float
    y: float
    yaw: float
    inliers: float


def _perimeter_distance(q: np.ndarray, rx: float, ry: float) -> np.ndarray:
    """Distance of local points ``q`` (n, 2) to the outline of the rectangle [-rx, rx] × [-ry, ry]."""
    a = np.abs(q) - np.array([rx, ry])
    outside = np.linalg.norm(np.maximum(a, 0.0), axis=1)
    inside = np.minimum(-a[:, 0], -a[:, 1])
    return np.where((a[:, 0] > 0) | (a[:, 1] > 0), outside, inside)


def _rectangle(pts: np.ndarray, rx: float, ry: float, guess: np.ndarray) -> ContainerFit:
    def residuals(v: np.ndarray) -> np.ndarray:
        cs, sn = np.cos(v[2]), np.sin(v[2])
        d = pts - v[:2]
        q = np.column_stack([cs * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + cs * d[:, 1]])
        return _perimeter_distance(q, rx, ry)

    centre = np.median(pts, axis=0)
    best = None
    for start in (guess[:2], centre):
        for yaw in np.linspace(-np.pi / 2, np.pi / 2, 6, endpoint=False):
            r = least_squares(residuals, np.array([*start, yaw]), loss="soft_l1", f_scale=FIT_SCALE, max_nfev=60)
            if best is None or r.cost < best.cost:
                best = r
    assert best is not None
    yaw = float((best.x[2] + np.pi / 2) % np.pi - np.pi / 2)  # a rectangle is the same turned half round
    inliers = float(np.mean(np.abs(best.fun) < 2 * FIT_SCALE))
    return ContainerFit(float(best.x[0]), float(best.x[1]), yaw, inliers)


def fit_container(
    cls: str,
    depth: np.ndarray,
    K: np.ndarray,
    T_cw: np.ndarray,
    box: tuple[float, float, float, float],
    mask: np.ndarray | None,
    guess: np.ndarray,
    *,
    support: float,
) -> ContainerFit | None:
    """Refine a container's first-guess position ``guess`` from the depth points over ``box``.

    ``support``: the height of what it stands on (the table). Returns None when too few points
    are at the container's height, or when the fit lands implausibly far from the guess.
    """
    c = CONTAINERS[cls]
    flat = c.height <= FLAT * c.radius_x
    if np.isclose(c.radius_x, c.radius_y) and not flat:
        return None  # a bowl: its front wall faces the camera, and the guess is good (< 1 cm)
    pw, valid, us, vs = grid_points(depth, K, T_cw, box, stride=2)
    if mask is not None:
        valid &= mask[vs, us]
    p = pw[valid]
    # a plate: its top; a box: its walls (not its floor, nor what stands in it above the rim)
    low = 0.004 if flat else WALL_BAND[0]
    z = p[:, 2] - support
    near = np.linalg.norm(p[:, :2] - guess[:2], axis=1) < SEARCH_RADIUS * max(c.radius_x, c.radius_y)
    pts = p[(z > low) & (z < c.height + WALL_BAND[1]) & near, :2]
    if len(pts) < MIN_POINTS:
        return None
    if flat:  # the middle of its top, seen from its near rim to its far one
        lo, hi = np.percentile(pts, [2, 98], axis=0)
        fit = ContainerFit(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), 0.0, 1.0)
    else:
        fit = _rectangle(pts, c.radius_x, c.radius_y, guess)
    if np.hypot(fit.x - guess[0], fit.y - guess[1]) > MAX_SHIFT:
        return None
    return fit
