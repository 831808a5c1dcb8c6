"""Algorithm 1: same-named objects sorted left to right from the robot's viewpoint and numbered."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

import numpy as np

T = TypeVar("T")


def lateral(position: Sequence[float], base: tuple[float, float, float]) -> float:
    """Left-of-robot coordinate of a world point: positive to the robot's left."""
    x, y, yaw = base
    dx, dy = position[0] - x, position[1] - y
    return float(-np.sin(yaw) * dx + np.cos(yaw) * dy)


def label_left_to_right(
    items: Sequence[T], cls_of, position_of, base: tuple[float, float, float]
) -> list[tuple[str, T]]:
    """Paper Algorithm 1: for each class, sort its objects left to right as the robot sees them.

    A class seen once keeps its plain name (``apple``); repeated ones are numbered from the
    left (``cup1`` is the leftmost). Returns (label, item) pairs, classes in first-seen order.
    """
    by_cls: dict[str, list[T]] = {}
    for it in items:
        by_cls.setdefault(cls_of(it), []).append(it)
    out: list[tuple[str, T]] = []
    for cls, group in by_cls.items():
        ordered = sorted(group, key=lambda it: -lateral(position_of(it), base))
        if len(ordered) == 1:
            out.append((cls, ordered[0]))
        else:
            out.extend((f"{cls}{i}", it) for i, it in enumerate(ordered, start=1))
    return out
