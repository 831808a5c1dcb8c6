"""From a camera frame to a labelled ``Scene``: detect, place in 3-D (Eq. 1–2), label (Algorithm 1), track."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.catalog import APPLIANCES, CONTAINERS, GRASPABLES, HANDLE_RADIUS, KNOB_BAR, Kind, kind_of
from llmhrc.perception.detection import Detection, Detector
from llmhrc.perception.geometry import bar_front, box_size, deproject, robust_depth, surface_point, to_world
from llmhrc.perception.labelling import label_left_to_right

TRACK_RADIUS = 0.10  # a re-detection this close keeps its label


@dataclass(frozen=True)
class Percept:
    """One detection placed in the world.

    Attributes:
        surface: the centre of the object's surface facing the camera (the paper's AR-marker point).
        position: the object's reference point as the motion functions use it (centre of a free
            object, the grasp point of a handle or knob, the front-bottom-middle of an appliance).
    """

    cls: str
    score: float
    box: tuple[float, float, float, float]
    surface: np.ndarray
    position: np.ndarray
    size: tuple[float, float, float]
    yaw: float = 0.0
    truncated: bool = False  # the box touches the image border: the object is partly out of view


def _front_plane(frame: object, det: Detection, d: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """An appliance's front as a vertical plane: (yaw, a point on it, along-front direction).

    Fitted to the box's depth points near the front's depth; None if there are too few.
    The returned point is the middle of the front's extent along the plane.
    """
    depth, K, T = frame.depth, frame.K, frame.T_cw  # type: ignore[attr-defined]
    x1, y1, x2, y2 = (round(c) for c in det.box)
    xs, ys = np.meshgrid(np.arange(x1, x2, 3), np.arange(y1, y2, 3))
    xs, ys = xs.ravel(), ys.ravel()
    ok = (xs < depth.shape[1]) & (ys < depth.shape[0])
    xs, ys = xs[ok], ys[ok]
    dv = depth[ys, xs]
    keep = (dv > 0.05) & (np.abs(dv - d) < 0.06)
    if det.mask is not None:
        keep &= det.mask[ys, xs]
    if keep.sum() < 20:
        return None
    pts = (np.linalg.inv(K) @ np.vstack([xs[keep], ys[keep], np.ones(int(keep.sum()))])) * dv[keep]
    pw = (T[:3, :3] @ pts).T + T[:3, 3]
    xy = pw[:, :2]
    mean = xy.mean(0)
    _, _, vt = np.linalg.svd(xy - mean, full_matrices=False)
    along, n = vt[0], vt[1]
    if n @ T[:3, 2][:2] < 0:  # the normal points away from the camera, into the appliance
        n = -n
    t = (xy - mean) @ along
    lo, hi = np.percentile(t, [2, 98])
    mid = mean + along * (lo + hi) / 2
    return float(np.arctan2(n[1], n[0])), mid, along


def place(det: Detection, frame: object) -> Percept | None:
    """Eq. 1–2 for one detection; None when its box has no usable depth."""
    depth, K, T = frame.depth, frame.K, frame.T_cw  # type: ignore[attr-defined]
    kind = kind_of(det.cls)
    # a handle's or knob's front is a thin layer in front of the door or panel
    d = robust_depth(depth, det.box, det.mask, layer=0.01 if kind in (Kind.HANDLE, Kind.KNOB) else 0.04)
    if d is None:
        return None
    surf = surface_point(det.box, d, K, T)
    if kind in (Kind.HANDLE, Kind.KNOB):
        bar = bar_front(depth, det.box, K, standoff=0.02 if kind is Kind.HANDLE else 0.015)
        if bar is not None:
            surf = to_world(deproject(bar[0], bar[1], bar[2], K), T)
    ray = surf - T[:3, 3]
    ray_h = np.array([ray[0], ray[1], 0.0])
    ray_h /= max(float(np.linalg.norm(ray_h)), 1e-9)
    w, h = box_size(det.box, d, K)
    size = (w, w, h)
    yaw = 0.0
    if kind is Kind.GRASPABLE:
        g = GRASPABLES[det.cls]
        pos = surf + ray_h * g.radius
        size = (2 * g.radius, 2 * g.radius, g.height)
    elif kind is Kind.CONTAINER:
        c = CONTAINERS[det.cls]
        # the box centre sees the container's front; its centre lies one radius further
        pos = surf + ray_h * c.radius_x
        bottom = to_world(deproject((det.box[0] + det.box[2]) / 2, det.box[3], d, K), T)[2]
        pos[2] = bottom + c.height / 2
        size = (2 * c.radius_x, 2 * c.radius_y, c.height)
    elif kind is Kind.HANDLE:
        pos = surf + ray_h * HANDLE_RADIUS
        yaw = float(np.arctan2(ray_h[1], ray_h[0]))
    elif kind is Kind.KNOB:
        pos = surf + ray_h * KNOB_BAR[0]
        yaw = float(np.arctan2(ray_h[1], ray_h[0]))
    else:  # appliance: the front-bottom-middle point and the facing
        g = APPLIANCES[det.cls]
        fit = _front_plane(frame, det, d)
        bottom = to_world(deproject((det.box[0] + det.box[2]) / 2, det.box[3], d, K), T)
        if fit is None:
            yaw, pos = float(np.arctan2(ray_h[1], ray_h[0])), bottom
        else:
            yaw, mid, _ = fit
            # the door's outer face is what is seen; the appliance's front lies a door behind it
            facing = np.array([np.cos(yaw), np.sin(yaw)])
            xy = mid + facing * g.door_thickness
            pos = np.array([xy[0], xy[1], bottom[2]])
        size = (g.depth, g.width, g.height)
    hgt, wid = depth.shape
    truncated = det.box[0] <= 1 or det.box[1] <= 1 or det.box[2] >= wid - 1 or det.box[3] >= hgt - 1
    return Percept(det.cls, det.score, det.box, surf, pos, size, yaw, truncated)


def perceive_frame(detector: Detector, frame: object) -> list[Percept]:
    """Detect and place every object in one frame (detections without depth are dropped)."""
    out = []
    for det in detector.detect(frame):
        p = place(det, frame)
        if p is not None:
            out.append(p)
    return out


def _align_parts(percepts: list[Percept]) -> list[Percept]:
    """Handles and knobs face the way their appliance does."""
    faces = {p.cls: p.yaw for p in percepts if kind_of(p.cls) is Kind.APPLIANCE}
    out = []
    for p in percepts:
        owner = p.cls.rsplit("_", 1)[0] if kind_of(p.cls) in (Kind.HANDLE, Kind.KNOB) else None
        if owner in faces:
            p = Percept(p.cls, p.score, p.box, p.surface, p.position, p.size, faces[owner], p.truncated)
        out.append(p)
    return out


@dataclass
class _Track:
    label: str
    cls: str
    percept: Percept
    seen: int = 0


@dataclass
class LabelTracker:
    """Keeps Algorithm 1's labels stable across frames for one command.

    The first update labels everything left to right from the robot's viewpoint; later
    updates give a re-detected object (same class, within ``radius`` horizontally) its old label, and
    new objects the next free number.
    """

    radius: float = TRACK_RADIUS
    tracks: list[_Track] = field(default_factory=list)

    def reset(self) -> None:
        self.tracks.clear()

    def relabel(self, base: tuple[float, float, float]) -> dict[str, Percept]:
        """Algorithm 1 over everything tracked so far: call once after the first head scan."""
        labelled = label_left_to_right(self.tracks, lambda t: t.cls, lambda t: t.percept.position, base)
        for label, t in labelled:
            t.label = label
        return {t.label: t.percept for t in self.tracks}

    def _radius(self, cls: str) -> float:
        if kind_of(cls) is Kind.APPLIANCE:
            return max(self.radius, APPLIANCES[cls].width)
        return self.radius

    def update(self, percepts: list[Percept], base: tuple[float, float, float]) -> dict[str, Percept]:
        percepts = _align_parts(percepts)
        if not self.tracks:
            labelled = label_left_to_right(percepts, lambda p: p.cls, lambda p: p.position, base)
            self.tracks = [_Track(lbl, p.cls, p, 1) for lbl, p in labelled]
            return {t.label: t.percept for t in self.tracks}
        pairs = sorted(
            (
                (float(np.linalg.norm((p.position - t.percept.position)[:2])), i, j)
                for i, p in enumerate(percepts)
                for j, t in enumerate(self.tracks)
                if t.cls == p.cls
            ),
        )
        used_p, used_t = set(), set()
        for dist, i, j in pairs:
            if dist > self._radius(percepts[i].cls) or i in used_p or j in used_t:
                continue
            used_p.add(i)
            used_t.add(j)
            track = self.tracks[j]
            # a view that cuts the object off is worse than the one we have
            if not percepts[i].truncated or track.percept.truncated:
                track.percept = percepts[i]
            track.seen += 1
        for i, p in enumerate(percepts):
            if i in used_p or (p.truncated and kind_of(p.cls) is Kind.APPLIANCE):
                continue  # a cut-off view of an appliance does not found a new one
            same = [t for t in self.tracks if t.cls == p.cls]
            if len(same) == 1 and same[0].label == p.cls:  # a second one appears: the first keeps its name
                label = f"{p.cls}2"
            else:
                label = f"{p.cls}{len(same) + 1}" if same else p.cls
            self.tracks.append(_Track(label, p.cls, p, 1))
        return {t.label: t.percept for t in self.tracks}


def to_scene(labelled: dict[str, Percept]) -> Scene:
    return Scene(
        tuple(
            SceneObject(name, p.cls, tuple(float(v) for v in p.position), tuple(float(v) for v in p.size), p.yaw)  # type: ignore[arg-type]
            for name, p in labelled.items()
        )
    )
