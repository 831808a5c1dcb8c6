"""Perception on a robot: a head scan, detection and placement per frame, Algorithm 1 labels.

A ``Perceiver`` gives the executor a fresh scene before each sub-task: ``ScanPerceiver`` sweeps
the head camera and detects (YOLO, or the simulator's segmentation as a reference);
``TruthPerceiver`` reads the simulator's true state (perfect perception, for comparisons).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from llmhrc.core import Scene
from llmhrc.core.catalog import CONTAINERS, Kind, kind_of
from llmhrc.perception.detection import Detector
from llmhrc.perception.pipeline import (
    LabelTracker,
    Percept,
    align_parts,
    better_fixture,
    overlapping,
    perceive_frame,
    refresh_parts,
    to_scene,
)
from llmhrc.robot.base import CameraFrame

MOVED_LABEL_RADIUS = 0.10  # metres: a re-detection this close to a known object is that object

# where a head scan looks, relative to the robot: along the table front, a little above its top
SCAN_OFFSETS = (1.1, 0.55, 0.0, -0.55, -1.1)
SCAN_DISTANCE = 1.0
SCAN_HEIGHT = 0.82


@dataclass
class ScanResult:
    labelled: dict[str, Percept]
    frames: list[CameraFrame]
    detections_per_frame: list[list[Percept]]

    @property
    def scene(self) -> Scene:
        return to_scene(self.labelled)


class Perceiver(Protocol):
    """Where the executor's scene comes from. One that remembers what it saw may also have
    ``placed(label, position)``, which the executor calls when the hand puts an object down."""

    name: str

    def scene(self, robot: object) -> Scene: ...


@dataclass
class ScanPerceiver:
    """A head scan with ``detector`` each time; labels stay those of the first scan of the command.

    Later scans keep an object's label when it is re-detected near where it was, give a moved one
    (the only unmatched object of its class) its old label, and keep an object not seen this time
    (hidden behind a door, in the hand) where it was last seen. Appliances never move during a
    command: each keeps the best estimate of its pose so far (``better_fixture``: the pose that
    explains both scans' views, else the better pinned-down one), while handles and knobs are
    read afresh (a handle moves with its door): from the kept pose with the door angle read
    from this scan's views (``refresh_parts``), facing the way the kept estimate does. An
    appliance of a class already known that shows up in a later scan is a misdetection and is
    left out; a view cut off at the frame's border does not move an object seen whole before.
    """

    detector: Detector
    offsets: tuple[float, ...] = SCAN_OFFSETS
    last: ScanResult | None = None
    known: dict[str, Percept] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.detector.name

    def reset(self) -> None:
        """Forget the labels: the next scan labels left to right afresh (a new command)."""
        self.known = {}
        self.last = None

    def placed(self, label: str, position: tuple[float, float, float]) -> None:
        """The robot put ``label`` down at ``position``: until a scan sees it again, it is there
        (not where it was last seen, on the table it was taken from)."""
        if label in self.known:
            p = np.asarray(position, float)
            self.known[label] = replace(self.known[label], position=p, surface=p, truncated=False)

    def scene(self, robot: object) -> Scene:
        result = scan_scene(robot, self.detector, offsets=self.offsets)
        self.last = result
        self.known = merge_scan(self.known, result.labelled)
        return to_scene(self.known)


class TruthPerceiver:
    """The simulator's true object list (perfect perception)."""

    name = "truth"

    def scene(self, robot: object) -> Scene:
        from llmhrc.robot.sim.truth import true_scene

        return true_scene(robot.world)  # type: ignore[attr-defined]


def merge_scan(known: dict[str, Percept], fresh: dict[str, Percept]) -> dict[str, Percept]:
    """What a ``ScanPerceiver`` knows after a scan: ``fresh`` under the labels of ``known``
    (``carry_labels``), the parts of the appliances it kept placed anew (``refresh_parts``),
    handles and knobs facing the way their appliance does."""
    out = refresh_parts(carry_labels(known, fresh), fresh, known) if known else dict(fresh)
    return align_parts(out)


def _kept(old: Percept, new: Percept, *, near: bool = False) -> Percept:
    """What a label carries on: the fresh percept, except for an appliance (a fixture: it does not
    move), which keeps the better of its two pose estimates (``better_fixture``), and for a
    re-detection ``near`` the old place whose view cuts it off at the image's border while the old
    one did not (a cut-off box's centre is not the object's: a storage box with something in it
    may be seen only at the border of one frame)."""
    if kind_of(new.cls) is Kind.APPLIANCE:
        return better_fixture(old, new)
    if near and new.truncated and not old.truncated:
        return old
    return new


def _label_radius(cls: str) -> float:
    """How near a re-detection must be to keep an object's label: a container's own radius (its
    estimate from a view at the border of a frame is off by about that much)."""
    if kind_of(cls) is Kind.CONTAINER:
        return max(MOVED_LABEL_RADIUS, CONTAINERS[cls].radius_x, CONTAINERS[cls].radius_y)
    return MOVED_LABEL_RADIUS


def _new_fixture(p: Percept, known: dict[str, Percept]) -> bool:
    """Whether an appliance of a class not known yet, first seen in a later scan, is one: not
    where a known appliance stands."""
    return not any(overlapping(p, q) for q in known.values() if kind_of(q.cls) is Kind.APPLIANCE)


def carry_labels(known: dict[str, Percept], fresh: dict[str, Percept]) -> dict[str, Percept]:
    """``fresh`` under the labels of ``known`` (see ``ScanPerceiver``)."""
    out: dict[str, Percept] = {}
    for cls in {p.cls for p in (*known.values(), *fresh.values())}:
        old = [(n, p) for n, p in known.items() if p.cls == cls]
        new = [p for p in fresh.values() if p.cls == cls]
        pairs = sorted(
            (float(np.linalg.norm((p.position - q.position)[:2])), i, j)
            for i, p in enumerate(new)
            for j, (_, q) in enumerate(old)
        )
        used_new: set[int] = set()
        used_old: set[int] = set()
        for dist, i, j in pairs:
            if dist <= _label_radius(cls) and i not in used_new and j not in used_old:
                used_new.add(i)
                used_old.add(j)
                out[old[j][0]] = _kept(old[j][1], new[i], near=True)
        rest_new = [i for i in range(len(new)) if i not in used_new]
        rest_old = [j for j in range(len(old)) if j not in used_old]
        # the one that moved (a container is not: the basic library cannot pick one up, so one
        # seen far from where it was is another, or a misdetection)
        if len(rest_new) == 1 and len(rest_old) == 1 and kind_of(cls) is not Kind.CONTAINER:
            out[old[rest_old[0]][0]] = _kept(old[rest_old[0]][1], new[rest_new[0]])
            rest_new, rest_old = [], []
        for j in rest_old:  # not seen this time: where it was last seen
            out[old[j][0]] = old[j][1]
        if kind_of(cls) is Kind.APPLIANCE:  # the first scan swept the whole table: a second
            # microwave mid-command is a misdetection (an open door seen from its side)
            rest_new = [] if old else [i for i in rest_new if _new_fixture(new[i], known)]
        taken = set(out) | set(known)
        for i in rest_new:
            if not old and len(rest_new) == 1:
                label = cls  # a single object keeps its class name
            else:
                label = next(f"{cls}{k}" for k in range(2 if cls in taken else 1, 1000) if f"{cls}{k}" not in taken)
            out[label] = new[i]
            taken.add(label)
    return out


def scan_scene(
    robot: object, detector: Detector, tracker: LabelTracker | None = None, offsets: tuple[float, ...] = SCAN_OFFSETS
) -> ScanResult:
    """Sweep the head along the table, perceive each frame, then label left to right (Algorithm 1)."""
    tracker = tracker or LabelTracker()
    needs_seg = detector.name == "segmentation"
    frames, per = [], []
    x, y, yaw = robot.base_pose()  # type: ignore[attr-defined]
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    for off in offsets:
        p = np.array([x, y]) + fwd * SCAN_DISTANCE + left * off
        robot.look_at((float(p[0]), float(p[1]), SCAN_HEIGHT))  # type: ignore[attr-defined]
        frame = robot.camera_frame(segmentation=needs_seg)  # type: ignore[attr-defined]
        ps = perceive_frame(detector, frame)
        tracker.update(ps, robot.base_pose())  # type: ignore[attr-defined]
        frames.append(frame)
        per.append(ps)
    labelled = tracker.relabel(robot.base_pose())  # type: ignore[attr-defined]
    return ScanResult(labelled, frames, per)


def annotate(result: ScanResult) -> np.ndarray:
    """The scan's frames side by side (2 rows) with boxes and Algorithm 1 labels drawn."""
    from PIL import Image, ImageDraw

    label_of = {id(p): n for n, p in result.labelled.items()}
    tiles = []
    for frame, ps in zip(result.frames, result.detections_per_frame):
        im = Image.fromarray(frame.rgb)
        d = ImageDraw.Draw(im)
        for p in ps:
            name = label_of.get(id(p), p.cls)
            d.rectangle(p.box, outline=(255, 40, 40), width=2)
            d.text((p.box[0] + 2, max(0, p.box[1] - 11)), f"{name} {p.score:.2f}", fill=(255, 255, 0))
        tiles.append(np.asarray(im))
    while len(tiles) % 2:
        tiles.append(np.zeros_like(tiles[0]))
    half = len(tiles) // 2
    return np.concatenate([np.concatenate(tiles[:half], 1), np.concatenate(tiles[half:], 1)], 0)
