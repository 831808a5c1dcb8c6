"""A second look: when the first scan of a command leaves the scene short of what the command needs,
or a view saw one object behind another, look again from where the hidden table shows.

Why to look again:

* the command needs more of a class than the scan saw (``planner.needs``: "stack the cups" and
  one cup, "put cup2 …" and one cup, "the bottle" and none);
* a frame saw two free objects one behind the other (``one_behind_another``: their boxes overlap,
  their ranges differ), so something may stand hidden behind the near one.

Where to look from (``plan_view``): the table is sampled on a grid. A sample is seen from a camera
when it is in range and the line to it passes through no known object's box, or, inside a
container, enters the container through its top. Samples no scan frame saw are the hidden ones
(for a depth cue alone, only those blocked near the far object). Each candidate viewpoint — the
head turned from where the robot stands, the lift raised, a sideways base step, or both — is
scored by the hidden samples it would see; the best one, the cheaper on a tie, is taken. A view
adds objects only of the classes the command needs, and only where the table was hidden or where
one of the class already is (``_admitted``); it joins the scan by the label tracker's rules
(``ScanResult.add_view``). At most ``MAX_VIEWS`` views within ``BUDGET_S``; then the robot goes
back where it stood.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.camera import CameraFrame
from llmhrc.core.catalog import GRASPABLES, TABLE_HEIGHT, Kind, kind_of
from llmhrc.perception.geometry import project
from llmhrc.perception.pipeline import Percept, perceive_frame
from llmhrc.perception.tracking import FAR_RANGE, TRACK_RADIUS
from llmhrc.planner.needs import Shortfall, needed_counts, shortfalls
from llmhrc.robot.abilities import MovesViewpoint, SetsDown
from llmhrc.robot.base import Robot
from llmhrc.runtime.perceive import ScanPerceiver, ScanResult

GRID_STEP = 0.04  # metres between table samples
SAMPLE_HEIGHT = 0.04  # over the table: the lower part of anything standing there
OVERLAP = 0.15  # share of the smaller box two detections must overlap in a frame to stand one behind the other
DEPTH_GAP = 0.05  # metres of range between them
HIDDEN_NEAR = 0.08  # metres from a hidden sample a new object of a view may stand
TABLE_MARGIN_X = (0.06, 0.06)  # the grid reaches this far in front of / behind the place area
CLEARANCE = 0.02  # metres around a solid object's box where no table sample is taken
SIDE_STEP = 0.35  # metres of a sideways base step
# the lift of a raised look: the detector was trained on views with the lift up to 0.25 m; from much
# higher it reads things that are not there
LOOK_LIFT = 0.30
MAX_VIEWS = 2
BUDGET_S = 12.0  # wall seconds a second look may take
HALF_FOV = np.radians(24.0)  # a view's usable half-angle around where the head points (the camera: 29° x 22°)
VIEW_COSTS = {"turn the head": 0, "raise the lift": 1, "step sideways": 2, "step sideways, lift raised": 3}


@dataclass(frozen=True)
class Viewpoint:
    """A place to look from: ``how`` in words, the base pose, the lift, and where the head points."""

    how: str
    base: tuple[float, float, float]
    lift: float
    target: tuple[float, float, float]
    sees: int  # hidden samples it is expected to see


@dataclass
class LookAgain:
    """What a second look did: why, the views it took (and what each found), how long it took."""

    reasons: list[str]
    views: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    skipped: str = ""  # why no view was taken, when none was

    def to_json(self) -> dict:
        return {
            "reasons": self.reasons,
            "views": self.views,
            "seconds": round(self.seconds, 2),
            "skipped": self.skipped,
        }


# ------------------------------------------------------------------------------------- visibility


def _box(o: SceneObject) -> tuple[np.ndarray, np.ndarray] | None:
    """An object's axis-aligned box (lo, hi); None for the parts of appliances (too small to hide behind)."""
    k = kind_of(o.cls)
    size = np.asarray(o.size, float)
    if k in (Kind.HANDLE, Kind.KNOB) or not np.all(size > 0):
        return None
    c = o.p.copy()
    if k is Kind.APPLIANCE:  # its position is the front face's bottom middle
        c = c + np.array([np.cos(o.yaw), np.sin(o.yaw), 0.0]) * size[0] / 2 + np.array([0, 0, size[2] / 2])
    return c - size / 2, c + size / 2


def _entries(
    a: np.ndarray, pts: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For segments a→pts[i] and box (lo, hi): whether each meets the box, the fraction along it where
    it enters (0 when it starts inside), and the axis of the face it enters through (-1: none)."""
    d = pts - a
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = (lo - a) / d, (hi - a) / d
    near, far = np.minimum(u, v), np.maximum(u, v)
    flat = np.abs(d) < 1e-12  # parallel to a pair of faces: inside their slab or never
    outside = flat & ((a < lo) | (a > hi))
    near = np.where(flat, -np.inf, near)
    far = np.where(flat, np.inf, far)
    t0 = np.maximum(near.max(axis=1), 0.0)
    axis = np.where(near.max(axis=1) > 0.0, near.argmax(axis=1), -1)
    t1 = np.minimum(far.min(axis=1), 1.0)
    meets = (t0 <= t1) & ~outside.any(axis=1)
    return meets, t0, axis


def visible(camera: np.ndarray, points: np.ndarray, boxes: list[tuple[np.ndarray, np.ndarray, bool]]) -> np.ndarray:
    """For each of ``points`` (n, 3), whether it is in range of ``camera`` and in plain sight: no box
    (lo, hi, is a container) on the way, except the one it lies in when that is a container entered
    through its top."""
    points = np.asarray(points, float).reshape(-1, 3)
    ok = np.linalg.norm((points - camera)[:, :2], axis=1) <= FAR_RANGE
    for lo, hi, container in boxes:
        inside = np.all((points >= lo - 1e-9) & (points <= hi + 1e-9), axis=1)
        meets, t, axis = _entries(camera, points, lo, hi)
        through_top = container & (axis == 2)
        ok &= ~np.where(inside, ~through_top, meets & (t < 1.0))
    return ok


def _in_cone(camera: np.ndarray, aim: np.ndarray, p: np.ndarray) -> bool:
    a, b = aim - camera, p - camera
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12))
    return cos >= np.cos(HALF_FOV)


def _boxes(scene: Scene) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    out = []
    for o in scene.objects:
        b = _box(o)
        if b is not None:
            out.append((b[0], b[1], kind_of(o.cls) is Kind.CONTAINER))
    return out


def table_samples(robot: Robot, scene: Scene) -> np.ndarray:
    """(n, 3) points over the table where an object could stand unseen: the place area widened, and
    the inside of each container; none inside a solid object."""
    if not isinstance(robot, SetsDown):
        return np.zeros((0, 3))
    (x0, x1), (y0, y1) = robot.table_area()
    xs = np.arange(x0 - TABLE_MARGIN_X[0], x1 + TABLE_MARGIN_X[1] + 1e-9, GRID_STEP)
    ys = np.arange(y0, y1 + 1e-9, GRID_STEP)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, TABLE_HEIGHT + SAMPLE_HEIGHT)], axis=1)
    free = np.ones(len(pts), dtype=bool)
    for lo, hi, container in _boxes(scene):
        if not container:
            free &= ~np.all((pts[:, :2] >= lo[:2] - CLEARANCE) & (pts[:, :2] <= hi[:2] + CLEARANCE), axis=1)
    return pts[free]


def _in_frame(frame: CameraFrame, pts: np.ndarray) -> np.ndarray:
    u, v, z = project(pts, frame.K, frame.T_cw)
    h, w = frame.depth.shape[:2]
    return (z > 0.05) & (u >= 0) & (u < w) & (v >= 0) & (v < h)


def hidden_samples(samples: np.ndarray, frames: list[CameraFrame], boxes: list) -> tuple[np.ndarray, np.ndarray]:
    """The samples no one of ``frames`` saw, and for each whether it was in some frame's view (so
    something stood in the way) rather than out of every view."""
    seen = np.zeros(len(samples), dtype=bool)
    in_view = np.zeros(len(samples), dtype=bool)
    for f in frames:
        inside = _in_frame(f, samples)
        in_view |= inside
        seen |= inside & visible(f.T_cw[:3, 3], samples, boxes)
    return samples[~seen], in_view[~seen]


def candidates(robot: MovesViewpoint) -> list[tuple[str, tuple[float, float, float], float]]:
    """Viewpoints to score: (how, base, lift)."""
    (x, y, yaw), lift = robot.viewpoint()
    top = max(lift, min(robot.lift_range()[1], LOOK_LIFT))
    left = np.array([-np.sin(yaw), np.cos(yaw)])
    out = [("turn the head", (x, y, yaw), lift), ("raise the lift", (x, y, yaw), top)]
    for side in (1.0, -1.0):
        bx, by = np.array([x, y]) + side * SIDE_STEP * left
        out.append(("step sideways", (float(bx), float(by), yaw), lift))
        out.append(("step sideways, lift raised", (float(bx), float(by), yaw), top))
    return out


def plan_view(robot: MovesViewpoint, hidden: np.ndarray, boxes: list) -> Viewpoint | None:
    """The candidate viewpoint that would see the most of ``hidden`` (the cheaper on a tie); None when
    none would see any."""
    best: Viewpoint | None = None
    for how, base, lift in candidates(robot):
        cam = robot.camera_from(base, lift)
        sight = hidden[visible(cam, hidden, boxes)]
        if len(sight) == 0:
            continue
        aim = sight.mean(axis=0)
        n = int(sum(1 for p in sight if _in_cone(cam, aim, p)))
        if best is None or n > best.sees or (n == best.sees and VIEW_COSTS[how] < VIEW_COSTS[best.how]):
            best = Viewpoint(how, base, lift, (float(aim[0]), float(aim[1]), float(aim[2])), n)
    return best


# ------------------------------------------------------------------------------------- the look


def one_behind_another(scan: ScanResult) -> list[tuple[Percept, Percept]]:
    """Pairs of free objects one frame saw one behind the other (near, far): their boxes overlap and
    their ranges differ; what stands behind the near one there may be hidden."""
    out = []
    for ps in scan.detections_per_frame:
        free = [p for p in ps if kind_of(p.cls) in (Kind.GRASPABLE, Kind.CONTAINER)]
        for i, a in enumerate(free):
            for b in free[i + 1 :]:
                near, far = (a, b) if a.range_m <= b.range_m else (b, a)
                if far.range_m - near.range_m >= DEPTH_GAP and _overlap(a.box, b.box) >= OVERLAP:
                    out.append((near, far))
    return out


def _overlap(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    small = min((a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1]))
    return float(w * h / small) if small > 0 else 0.0


def _admitted(percepts: list[Percept], wanted: set[str], hidden: np.ndarray, scan: ScanResult) -> list[Percept]:
    """What a view may add to the scan: objects of the ``wanted`` classes that stand where the table
    was hidden, or where an object of their class already is (a better view of it). Anything else
    the view shows was in sight before and was not there: a misreading of a view from elsewhere. Two
    detections of a class within ``TRACK_RADIUS`` are one object (the surer stays)."""
    known = list(scan.labelled.values())
    out: list[Percept] = []
    for p in sorted(percepts, key=lambda p: -p.score):
        if p.cls not in wanted:
            continue
        if any(q.cls == p.cls and np.linalg.norm(q.position[:2] - p.position[:2]) < TRACK_RADIUS for q in out):
            continue  # one object detected twice in this view (tiles overlap)
        gaps = np.linalg.norm(hidden[:, :2] - p.position[:2], axis=1) if len(hidden) else np.array([np.inf])
        near_hidden = float(gaps.min()) < HIDDEN_NEAR
        near_known = any(
            k.cls == p.cls and np.linalg.norm(k.position[:2] - p.position[:2]) < TRACK_RADIUS for k in known
        )
        if near_hidden or near_known:
            out.append(p)
    return out


def wanted_classes(command: str, short: list[Shortfall]) -> set[str]:
    """The classes a second look's views may add objects of: those the scene is short of, else those
    the command names (every graspable one for a command that names none, "clean the table"). Only
    these: a view from elsewhere is one the detector knows less well, and an object it alone sees of
    another class is more likely a misreading than a find."""
    if short:
        return {s.cls for s in short}
    named = {c for c in needed_counts(command) if kind_of(c) in (Kind.GRASPABLE, Kind.CONTAINER)}
    return named or {c for c in GRASPABLES}


def look_again(robot: Robot, perceiver: ScanPerceiver, command: str, budget_s: float = BUDGET_S) -> LookAgain | None:
    """Look again after ``perceiver``'s last scan when ``command`` needs it (see the module docstring);
    None when nothing called for it. The perceiver's scan and labels take in what the views found."""
    scan = perceiver.last
    if scan is None or not isinstance(robot, MovesViewpoint):
        return None
    t0 = time.perf_counter()
    short = shortfalls(command, scan.scene)
    pairs = one_behind_another(scan)
    if not short and not pairs:
        return None
    look = LookAgain([s.message() for s in short])
    look.reasons += sorted({f"{far.cls} stood behind {near.cls} in a view" for near, far in pairs})
    wanted = wanted_classes(command, short)
    boxes = _boxes(scan.scene)
    hidden, blocked = hidden_samples(table_samples(robot, scan.scene), scan.frames, boxes)
    if not short:  # look behind the near ones, not at what was merely out of view
        keep = blocked & np.array(
            [any(np.linalg.norm(p[:2] - far.position[:2]) < 0.3 for _near, far in pairs) for p in hidden], dtype=bool
        ).reshape(-1)
        hidden = hidden[keep]
    start = robot.viewpoint()
    moved_off = False
    needs_seg = perceiver.detector.name == "segmentation"
    try:
        for _ in range(MAX_VIEWS):
            if time.perf_counter() - t0 > budget_s:
                look.skipped = f"the {budget_s:g} s a second look may take were spent"
                break
            view = plan_view(robot, hidden, boxes) if len(hidden) else None
            if view is None:
                break
            before = set(scan.labelled)
            moved_off = True
            moved = robot.move_viewpoint(view.base, view.lift)
            aimed = robot.look_at(view.target) if moved.ok else moved
            if not aimed.ok:
                look.views.append({"how": view.how, "failed": aimed.detail})
                break
            frame = robot.camera_frame(segmentation=True) if needs_seg else robot.camera_frame()  # type: ignore[call-arg]
            scan.add_view(frame, _admitted(perceive_frame(perceiver.detector, frame), wanted, hidden, scan))
            look.views.append(
                {
                    "how": view.how,
                    "base": [round(v, 3) for v in view.base],
                    "lift": round(view.lift, 3),
                    "looked_at": [round(v, 3) for v in view.target],
                    "hidden_in_sight": view.sees,
                    "found": sorted(set(scan.labelled) - before),
                }
            )
            if not short or not shortfalls(command, scan.scene):
                break
            boxes = _boxes(scan.scene)
            hidden, _ = hidden_samples(hidden, [frame], boxes)
    finally:
        if moved_off:
            robot.move_viewpoint(*start)
    if not look.views and not look.skipped:
        look.skipped = "no viewpoint within reach sees the hidden table"
    perceiver.refresh_from(scan)
    look.seconds = time.perf_counter() - t0
    return look
