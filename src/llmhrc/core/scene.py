"""The scene: named objects with world positions, as perception or the simulator sees them."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core.errors import UnknownObjectError

SUFFIXES = ("_above", "_inside", "_beside")
# targets that name a place, not an object: the arm folded, a free spot on the table, held out to the person
PLACES = ("init", "table", "person")
SEED_MAX = 2**32 - 1  # a scene seed is 0 … 2³²−1 (numpy's seed range); each draws one kitchen


@dataclass(frozen=True)
class SceneObject:
    """One labelled object.

    Attributes:
        name: unique label, e.g. ``cup2`` or ``microwave_handle``.
        cls: class name, e.g. ``cup``.
        position: world position of the object's centre (parts: the grasp point;
            appliances: the middle of the front face's bottom edge).
        size: extent along world x, y, z in metres.
        yaw: facing of appliances and their parts (radians, the direction from the
            front face into the appliance); 0 for free objects.
    """

    name: str
    cls: str
    position: tuple[float, float, float]
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def p(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)


@dataclass(frozen=True)
class TargetName:
    """A motion target as written in a plan: an object name with an optional suffix."""

    base: str
    suffix: str = ""

    @staticmethod
    def parse(text: str) -> TargetName:
        for s in SUFFIXES:
            if text.endswith(s) and len(text) > len(s):
                return TargetName(text[: -len(s)], s)
        return TargetName(text)

    def __str__(self) -> str:
        return self.base + self.suffix


@dataclass(frozen=True)
class Scene:
    """Objects the robot knows about, by unique name."""

    objects: tuple[SceneObject, ...] = field(default_factory=tuple)

    def names(self) -> list[str]:
        return [o.name for o in self.objects]

    def get(self, name: str) -> SceneObject:
        """The object called ``name``; raises UnknownObjectError with the known names."""
        for o in self.objects:
            if o.name == name:
                return o
        raise UnknownObjectError(name, self.names())

    def __contains__(self, name: object) -> bool:
        return any(o.name == name for o in self.objects)

    def of_class(self, cls: str) -> list[SceneObject]:
        return [o for o in self.objects if o.cls == cls]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for o in self.objects:
            out[o.cls] = out.get(o.cls, 0) + 1
        return out

    @staticmethod
    def of_labels(names: Iterable[str]) -> Scene:
        """A scene of labels only, each of the class its label names, at no place and of no size: all that
        a prompt or an answer's schema reads (a corpus row's ``objects``), never what a motion is planned on."""
        return Scene(tuple(SceneObject(n, class_of_label(n), (0.0, 0.0, 0.0)) for n in names))


_LABEL = re.compile(r"^(?P<cls>[a-z_]+?)(?P<idx>\d+)?$")


def class_of_label(label: str) -> str:
    """``cup2`` → ``cup``; ``microwave_handle`` → ``microwave_handle``."""
    m = _LABEL.match(label)
    return m.group("cls") if m else label
