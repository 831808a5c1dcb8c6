"""What each object class is: its size and how a motion function treats it.

One place for these facts: the simulated kitchen is built from them, and the
motion functions read them to know how to grasp a handle or where the inside
of a microwave is. Appliance frames: x points from the front face into the
appliance (the approach direction), y to the viewer's left, z up; the origin
is the middle of the front face's bottom edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Kind(StrEnum):
    GRASPABLE = "graspable"  # picked from the side: apple, cup, bottle
    CONTAINER = "container"  # open-top: plate, bowl, storage_box
    APPLIANCE = "appliance"  # microwave, oven, cabinet
    HANDLE = "handle"
    KNOB = "knob"
    FIXTURE = "fixture"  # the table


DOOR_THICKNESS = 0.02
HANDLE_STANDOFF = 0.045  # handle axis in front of the door's outer face
HANDLE_RADIUS = 0.011  # the handle bar's
# so every handle's axis stands this far in front of its door's hinge line
HANDLE_DEPTH = DOOR_THICKNESS + HANDLE_STANDOFF


@dataclass(frozen=True)
class Graspable:
    radius: float
    height: float
    mass: float


@dataclass(frozen=True)
class Container:
    radius_x: float  # half extent along x (or radius for round ones)
    radius_y: float
    height: float  # rim height above the support
    floor: float  # top of the inner floor above the support
    mass: float


@dataclass(frozen=True)
class Appliance:
    """A box appliance with a door; all lengths in metres, in the appliance frame."""

    width: float  # along y
    depth: float  # along x
    height: float
    wall: float
    door_width: float  # vertical hinge: along y; bottom hinge: the door spans this width
    door_height: float
    hinge: str  # "left" (vertical axis at the viewer's left edge) or "bottom"
    handle_offset: float  # vertical: distance hinge → handle; bottom: height of handle above hinge
    handle_half_length: float
    has_knob: bool
    knob_height: float  # knob centre height as a fraction of the appliance height
    open_limit: float  # radians
    push_latch: bool = False
    door_thickness: float = DOOR_THICKNESS
    handle_standoff: float = HANDLE_STANDOFF

    @property
    def cavity(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Inner (x, y, z) ranges of the cavity behind the door."""
        w = self.wall
        y_hi = self.width / 2.0 - w
        y_lo = self.width / 2.0 - self.door_width + w
        return (w, self.depth - w), (y_lo, y_hi), (w, self.height - w)

    @property
    def panel_center_y(self) -> float:
        """y of the control panel's centre (right of the door), where the knob sits."""
        return (-self.width / 2.0 + self.width / 2.0 - self.door_width) / 2.0


GRASPABLES: dict[str, Graspable] = {
    "apple": Graspable(radius=0.037, height=0.066, mass=0.15),
    "cup": Graspable(radius=0.034, height=0.10, mass=0.12),
    "bottle": Graspable(radius=0.032, height=0.22, mass=0.25),
}

CONTAINERS: dict[str, Container] = {
    "plate": Container(radius_x=0.09, radius_y=0.09, height=0.016, floor=0.016, mass=0.4),
    "bowl": Container(radius_x=0.08, radius_y=0.08, height=0.06, floor=0.008, mass=0.35),
    "storage_box": Container(radius_x=0.13, radius_y=0.16, height=0.10, floor=0.008, mass=1.2),
}

APPLIANCES: dict[str, Appliance] = {
    "microwave": Appliance(
        width=0.50,
        depth=0.36,
        height=0.30,
        wall=0.015,
        door_width=0.34,
        door_height=0.29,
        hinge="left",
        handle_offset=0.30,
        handle_half_length=0.07,
        has_knob=True,
        knob_height=0.6,
        open_limit=1.75,
    ),
    "oven": Appliance(
        width=0.46,
        depth=0.34,
        height=0.27,
        wall=0.015,
        door_width=0.32,
        door_height=0.21,
        hinge="bottom",
        handle_offset=0.175,
        handle_half_length=0.10,
        has_knob=True,
        knob_height=0.55,
        open_limit=1.57,
    ),
    "cabinet": Appliance(
        width=0.36,
        depth=0.30,
        height=0.42,
        wall=0.015,
        door_width=0.36,
        door_height=0.41,
        hinge="left",
        handle_offset=0.32,
        handle_half_length=0.07,
        has_knob=False,
        knob_height=0.0,
        open_limit=1.75,
        push_latch=True,
    ),
}

# knob: a disc on the panel and a bar the gripper clamps; "on" past KNOB_ON radians
KNOB_DISC_RADIUS = 0.028
KNOB_DISC_DEPTH = 0.012
KNOB_BAR = (0.015, 0.008, 0.028)  # half sizes: out of the panel, across, along
KNOB_ON = 1.05  # 60 degrees
# a door counts as open past DOOR_OPEN (wide enough to put an apple in), closed below DOOR_CLOSED
DOOR_OPEN = 1.2  # ~69 degrees
DOOR_CLOSED = 0.06  # ~3.4 degrees
KNOB_LIMIT = 1.9

TABLE_HEIGHT = 0.72
BESIDE_MAX = 0.25  # metres between the centres of two objects side by side (``beside``)
CLEAN_CLASSES = ("cup", "bottle")  # what "clean the table" puts into the storage box

# how people name each class (the first is the catalog's own word); one table for the
# planner's grounding, the ambiguity check, the corpus and the no-LLM baseline
NOUNS: dict[str, tuple[str, ...]] = {
    "apple": ("apple", "fruit", "red apple"),
    "cup": ("cup", "mug", "glass"),
    "bottle": ("bottle",),
    "plate": ("plate", "dish"),
    "bowl": ("bowl",),
    "storage_box": ("storage box", "box", "storage bin", "storage"),
    "microwave": ("microwave", "microwave oven"),
    "oven": ("oven", "toaster oven"),
    "cabinet": ("cabinet", "cupboard"),
}


def kind_of(cls: str) -> Kind:
    """The kind of an object class; raises KeyError for an unknown class."""
    if cls in GRASPABLES:
        return Kind.GRASPABLE
    if cls in CONTAINERS:
        return Kind.CONTAINER
    if cls in APPLIANCES:
        return Kind.APPLIANCE
    if cls.endswith("_handle") and cls[: -len("_handle")] in APPLIANCES:
        return Kind.HANDLE
    if cls.endswith("_knob") and cls[: -len("_knob")] in APPLIANCES:
        return Kind.KNOB
    if cls == "table":
        return Kind.FIXTURE
    raise KeyError(cls)


def kind_of_label(label: str) -> Kind | None:
    """The kind of a scene label (``cup2`` → graspable, ``oven_knob`` → knob); None if unknown."""
    from llmhrc.core.scene import class_of_label

    try:
        return kind_of(class_of_label(label))
    except KeyError:
        return None


def object_classes() -> list[str]:
    """The classes a command may name as objects: graspables, containers, appliances."""
    return [*GRASPABLES, *CONTAINERS, *APPLIANCES]


def all_classes() -> list[str]:
    """Every class name a scene may contain."""
    out = [*GRASPABLES, *CONTAINERS, *APPLIANCES]
    out += [f"{a}_handle" for a in APPLIANCES]
    out += [f"{a}_knob" for a, g in APPLIANCES.items() if g.has_knob]
    return out
