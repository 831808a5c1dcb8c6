"""Perception on a robot: a head scan, detection and placement per frame, Algorithm 1 labels.

A ``Perceiver`` gives the executor a fresh scene before each sub-task: ``ScanPerceiver`` sweeps
the head camera and detects (YOLO, or the simulator's segmentation as a reference);
``TruthPerceiver`` reads the simulator's true state (perfect perception, for comparisons).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol, runtime_checkable

import numpy as np

from llmhrc.core import LlmhrcError, Scene, SceneObject
from llmhrc.core.camera import CameraFrame
from llmhrc.core.catalog import APPLIANCES, GRASPABLES, Kind, kind_of, kind_of_label
from llmhrc.core.goals import Predicate
from llmhrc.core.scene import class_of_label
from llmhrc.perception.detection import Detector
from llmhrc.perception.pipeline import Percept, perceive_frame, to_scene
from llmhrc.perception.tracking import LabelTracker, merge_scan
from llmhrc.robot.base import Robot
from llmhrc.robot.targets import cavity_floor

# where a head scan looks, relative to the robot: along the table front, a little above its top
SCAN_OFFSETS = (1.1, 0.55, 0.0, -0.55, -1.1)
SCAN_DISTANCE = 1.0
SCAN_HEIGHT = 0.82
VIEW_HALF_ANGLE = np.radians(24.0)  # of the head camera's 28.5° half-width: what a view surely takes in


@dataclass
class ScanResult:
    """A scan's labelled objects, its frames and their detections; ``tracker`` (labelled from ``base``)
    takes more views of the same scan (``add_view``)."""

    labelled: dict[str, Percept]
    frames: list[CameraFrame]
    detections_per_frame: list[list[Percept]]
    tracker: LabelTracker = field(default_factory=LabelTracker)
    base: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def add_view(self, frame: CameraFrame, percepts: list[Percept]) -> None:
        """Fuse one more view into the scan by the tracker's rules, and label everything again from the
        scan's base pose (Algorithm 1)."""
        self.tracker.update(percepts, self.base)
        self.frames.append(frame)
        self.detections_per_frame.append(percepts)
        self.labelled = self.tracker.relabel(self.base)

    @property
    def scene(self) -> Scene:
        return to_scene(self.labelled)


class Perceiver(Protocol):
    """Where the executor's scene comes from (one that remembers what it saw is also a
    :class:`RemembersPlacements`)."""

    name: str

    def scene(self, robot: Robot, focus: Sequence[str] = ()) -> Scene: ...


@runtime_checkable
class RemembersPlacements(Protocol):
    """A perceiver told where the hand put an object down, for an object then out of the camera's sight."""

    def placed(self, label: str, position: tuple[float, float, float]) -> None: ...


@runtime_checkable
class RemembersHidden(Protocol):
    """A perceiver told of an object no scan can see now (inside a closed appliance): it keeps the
    object there until a scan sees it."""

    def remember(self, obj: SceneObject) -> None: ...


@dataclass
class ScanPerceiver:
    """A head scan with ``detector`` each time; labels stay those of the first scan of the command.

    Later scans keep an object's label when it is re-detected near where it was, give a moved one
    (the only unmatched object of its class) its old label, and keep an object not seen this time
    (hidden behind a door, in the hand) where it was last seen; a detection far from the camera
    (``tracking.FAR_RANGE``) only confirms an object near where it was. Appliances never move during a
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
    _before: dict[str, Percept] = field(default_factory=dict, repr=False)  # what was known before the last scan

    @property
    def name(self) -> str:
        return self.detector.name

    def reset(self) -> None:
        """Forget the labels: the next scan labels left to right afresh (a new command)."""
        self.known = {}
        self._before = {}
        self.last = None

    def placed(self, label: str, position: tuple[float, float, float]) -> None:
        """The robot put ``label`` down at ``position``: until a scan sees it again, it is there
        (not where it was last seen, on the table it was taken from)."""
        if label in self.known:
            p = np.asarray(position, float)
            self.known[label] = replace(self.known[label], position=p, surface=p, truncated=False)

    def remember(self, obj: SceneObject) -> None:
        """``obj`` is where it is said to be, out of the camera's sight; a scan that sees it takes over."""
        if obj.name not in self.known:
            p = obj.p
            self.known[obj.name] = Percept(obj.cls, 0.0, (0.0, 0.0, 0.0, 0.0), p, p, obj.size)

    def scene(self, robot: Robot, focus: Sequence[str] = ()) -> Scene:
        """A head scan; with ``focus`` (labels of this command's objects), only the scan's views that
        take in where they were last seen (what the rest showed is kept as it was). Every scan
        after the command's first uses the detector's rescan pass (``Detector.for_rescan``), which
        sees the focus as well as the first scan did: what it does not see stays where it was."""
        spots = [s for n in focus if n in self.known for s in _spots(self.known[n], self.known)]
        offsets = views_of(robot, spots, self.offsets) if spots else self.offsets
        # the command's first scan sees everything as well as it can; the later ones what they work on
        detector = self.detector.for_rescan(spots) if self.known else self.detector
        result = scan_scene(robot, detector, offsets=offsets)
        self._before = dict(self.known)
        self.refresh_from(result)
        return to_scene(self.known)

    def refresh_from(self, result: ScanResult) -> None:
        """Take ``result`` (the last scan, with views added since) as this scan's."""
        self.last = result
        self.known = merge_scan(self._before, result.labelled)

    @property
    def current(self) -> Scene:
        """What the perceiver holds now (after the last scan, and any second look)."""
        return to_scene(self.known)


class TruthPerceiver:
    """The true object list (perfect perception): ``source`` (a task world's), else the simulator's own."""

    name = "truth"

    def __init__(self, source: Callable[[], Scene] | None = None) -> None:
        self.source = source

    def scene(self, robot: Robot, focus: Sequence[str] = ()) -> Scene:
        if self.source is not None:
            return self.source()
        from llmhrc.robot.sim.robot import SimHSR
        from llmhrc.robot.sim.truth import true_scene

        if not isinstance(robot, SimHSR):
            raise LlmhrcError("truth perception reads the simulator; on this robot perceive with a detector (yolo)")
        return true_scene(robot.world)


def recall_hidden(perceiver: Perceiver, scene: Scene, facts: Iterable[Predicate]) -> Scene:
    """``scene`` with each object that ``facts`` put inside a closed appliance and no scan saw: it
    stands on the appliance's cavity floor, and a perceiver that ``RemembersHidden`` keeps it there
    until a scan sees it. An object whose label perception gave to another object is left out."""
    facts = tuple(facts)
    opened = {p.args[0] for p in facts if p.name == "door_open"}
    added: dict[str, SceneObject] = {}
    for p in facts:
        if p.name != "inside":
            continue
        obj, where = p.args
        cls = class_of_label(obj)
        if obj in scene or obj in added or cls not in GRASPABLES or where in opened or where not in scene:
            continue
        if kind_of_label(where) is not Kind.APPLIANCE:
            continue
        g = GRASPABLES[cls]
        x, y, z = (float(v) for v in cavity_floor(scene.get(where)))
        hidden = SceneObject(obj, cls, (x, y, z + g.height / 2.0), (2 * g.radius, 2 * g.radius, g.height))
        if isinstance(perceiver, RemembersHidden):
            perceiver.remember(hidden)
        added[obj] = hidden
    return Scene((*scene.objects, *added.values())) if added else scene


def _spots(p: Percept, known: dict[str, Percept]) -> list[np.ndarray]:
    """Where a scan must look to see ``p`` again: an appliance's parts and the reach of its door (its
    front's ends, and a door's width out in front of them), else where it was."""
    if kind_of(p.cls) is not Kind.APPLIANCE:
        return [p.position]
    w = APPLIANCES[p.cls].width
    facing = np.array([np.cos(p.yaw), np.sin(p.yaw), 0.0])
    along = np.array([-facing[1], facing[0], 0.0])
    ends = [p.position + along * w / 2, p.position - along * w / 2]
    out = [p.position, *ends, *(e - facing * w for e in ends)]
    return out + [q.position for q in known.values() if q.cls.startswith(f"{p.cls}_")]


def views_of(robot: Robot, spots: Sequence[np.ndarray], offsets: tuple[float, ...] = SCAN_OFFSETS) -> tuple[float, ...]:
    """The scan ``offsets`` whose view takes in any of ``spots`` (world points), from where the robot
    stands; the nearest one where none does."""
    x, y, yaw = robot.base_pose()
    here = np.array([x, y])
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    picked, nearest = [], (np.inf, offsets[0])
    for off in offsets:
        a = fwd * SCAN_DISTANCE + left * off
        for p in spots:
            b = np.asarray(p, float)[:2] - here
            angle = float(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12), -1.0, 1.0)))
            nearest = min(nearest, (angle, off))
            if angle <= VIEW_HALF_ANGLE:
                picked.append(off)
                break
    return tuple(picked) or (nearest[1],)


def scan_scene(
    robot: Robot, detector: Detector, tracker: LabelTracker | None = None, offsets: tuple[float, ...] = SCAN_OFFSETS
) -> ScanResult:
    """Sweep the head along the table, perceive each frame, then label left to right (Algorithm 1)."""
    tracker = tracker or LabelTracker()
    needs_seg = detector.name == "segmentation"
    frames, per = [], []
    base = robot.base_pose()
    x, y, yaw = base
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    for off in offsets:
        p = np.array([x, y]) + fwd * SCAN_DISTANCE + left * off
        robot.look_at((float(p[0]), float(p[1]), SCAN_HEIGHT))
        frame = robot.camera_frame(segmentation=True) if needs_seg else robot.camera_frame()  # type: ignore[call-arg]
        ps = perceive_frame(detector, frame)
        tracker.update(ps, robot.base_pose())
        frames.append(frame)
        per.append(ps)
    labelled = tracker.relabel(base)
    return ScanResult(labelled, frames, per, tracker, base)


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
