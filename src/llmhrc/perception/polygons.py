"""Convex polygons on the floor plan: hulls, areas and intersections (appliance footprints)."""

from __future__ import annotations

import numpy as np


def cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 9)))

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while len(out) >= 2 and cross2(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def polygon_area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def clip_polygon(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """The intersection of two convex polygons, ``clip`` counter-clockwise (Sutherland-Hodgman)."""
    out = list(map(np.asarray, subject))
    for k in range(len(clip)):
        a, b = clip[k], clip[(k + 1) % len(clip)]
        inside = [cross2(b - a, p - a) >= 0 for p in out]
        nxt = []
        for i, p in enumerate(out):
            q = out[i - 1]
            if inside[i] != inside[i - 1]:  # the edge q → p crosses the clip line
                d = p - q
                t = cross2(b - a, a - q) / cross2(b - a, d)
                nxt.append(q + t * d)
            if inside[i]:
                nxt.append(p)
        out = nxt
        if not out:
            break
    return np.array(out).reshape(-1, 2)
