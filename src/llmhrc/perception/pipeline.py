"""From a camera frame to a labelled ``Scene``: detect, place in 3-D (Eq. 1–2), label (Algorithm 1), track."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.catalog import (
    APPLIANCES,
    CONTAINERS,
    GRASPABLES,
    HANDLE_RADIUS,
    KNOB_BAR,
    KNOB_DISC_RADIUS,
    TABLE_HEIGHT,
    Kind,
    kind_of,
)
from llmhrc.perception.containers import fit_container
from llmhrc.perception.detection import Detection, Detector
from llmhrc.perception.geometry import (
    BodyFit,
    BodyView,
    bar_front,
    box_size,
    deproject,
    door_corners,
    door_for,
    fit_appliance_body,
    fuse_body_views,
    part_points,
    pose_cost,
    robust_depth,
    surface_point,
    to_world,
)
from llmhrc.perception.labelling import label_left_to_right

TRACK_RADIUS = 0.10  # a re-detection this close keeps its label
APPLIANCE_SUPPORT = TABLE_HEIGHT  # appliances stand on the table: a prior for their height
CONTAINER_SUPPORT = TABLE_HEIGHT  # so do plates, bowls and boxes
MAX_BODY_VIEWS = 4  # an appliance's pose is fitted to at most this many views (the fullest)
MIN_BODY_INLIERS = 0.5  # a detection whose best body fit explains less of its points is dropped
MAX_FOUNDING_COST = 3.0  # a cut-off appliance view fitted worse than this founds no track
PART_FIT_INLIERS = 0.7  # a body fit explaining this share of its points places the handle and knob
SAME_APPLIANCE_MARGIN = 1.0  # see LabelTracker._explained_by (units of BodyFit.cost)
HANDLE_ON_ARC = 0.04  # a handle detection this far from every place its door can put it is ignored
BORDER_PX = 4  # a box this near the image's border is cut off (the detector's edges wander a few pixels)
FOOTPRINT_SHARE = 0.3  # an appliance shape covering this share of another's: one of the two is wrong


@dataclass(frozen=True)
class BodyEvidence:
    """What an appliance's pose was fitted to: its views and the candidate fits (best first)."""

    views: tuple[BodyView, ...]
    fits: tuple[BodyFit, ...]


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
    # appliances: how well what was seen pins the fitted pose down (``BodyFit.info``) and the
    # evidence it was fitted to; 0 and None where the pose did not come from a body fit
    quality: float = 0.0
    body: BodyEvidence | None = None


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


def place(det: Detection, frame: object, others: tuple[Detection, ...] = ()) -> Percept | None:
    """Eq. 1–2 for one detection; None when its box has no usable depth.

    ``others``: the frame's other detections. An appliance's pose comes from a fit of its box
    model to its depth points (``fit_appliance_body``); without a mask, the pixels of the other
    detections' boxes are left out of that.
    """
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
    quality, body = 0.0, None
    if kind is Kind.GRASPABLE:
        g = GRASPABLES[det.cls]
        if det.cls == "apple":  # round: its centre lies a radius behind the point seen, along the ray
            pos = surf + ray / max(float(np.linalg.norm(ray)), 1e-9) * g.radius
        else:
            pos = surf + ray_h * g.radius
        size = (2 * g.radius, 2 * g.radius, g.height)
    elif kind is Kind.CONTAINER:
        c = CONTAINERS[det.cls]
        # the box centre sees the container's front; its centre lies one radius further
        pos = surf + ray_h * c.radius_x
        bottom = to_world(deproject((det.box[0] + det.box[2]) / 2, det.box[3], d, K), T)[2]
        pos[2] = bottom + c.height / 2
        fit = fit_container(det.cls, depth, K, T, det.box, det.mask, pos, support=CONTAINER_SUPPORT)
        if fit is not None:  # refined from its depth points (see perception.containers)
            pos = np.array([fit.x, fit.y, CONTAINER_SUPPORT + c.height / 2])
            yaw = fit.yaw
        size = (2 * c.radius_x, 2 * c.radius_y, c.height)
    elif kind is Kind.HANDLE:
        pos = surf + ray_h * HANDLE_RADIUS
        yaw = float(np.arctan2(ray_h[1], ray_h[0]))
    elif kind is Kind.KNOB:
        pos = surf + ray_h * KNOB_BAR[0]
        yaw = float(np.arctan2(ray_h[1], ray_h[0]))
    else:  # appliance: the front-bottom-middle point and the facing
        g = APPLIANCES[det.cls]
        # its own handle and knob are part of the model: their pixels count, the others' do not
        own = [o for o in others if o is not det and o.cls in (f"{det.cls}_handle", f"{det.cls}_knob")]
        boxes = tuple(o.box for o in others if o is not det and all(o is not p for p in own))
        mask = det.mask
        if mask is not None:
            for o in own:
                if o.mask is not None:
                    mask = mask | o.mask
        got = fit_appliance_body(
            det.cls,
            depth,
            K,
            T,
            det.box,
            mask,
            exclude=() if mask is not None else boxes,
            occluders=boxes,
            support=APPLIANCE_SUPPORT,
        )
        if got is not None and got[0][0].inliers < MIN_BODY_INLIERS:
            return None  # its depth points do not look like that appliance: a false detection
        if got is not None:
            fits, view = got
            pos, yaw = fits[0].pose[:3].copy(), float(fits[0].pose[3])
            quality, body = fits[0].info, BodyEvidence((view,), tuple(fits))
        else:  # too few depth points for a fit: the plane of the front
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
    m = BORDER_PX
    truncated = det.box[0] <= m or det.box[1] <= m or det.box[2] >= wid - m or det.box[3] >= hgt - m
    return Percept(det.cls, det.score, det.box, surf, pos, size, yaw, truncated, quality, body)


def perceive_frame(detector: Detector, frame: object) -> list[Percept]:
    """Detect and place every object in one frame (detections without depth are dropped)."""
    out = []
    dets = tuple(detector.detect(frame))
    for det in dets:
        p = place(det, frame, dets)
        if p is not None:
            out.append(p)
    return out


def _owner(cls: str) -> str | None:
    """The appliance class a handle or knob class belongs to (None for other classes)."""
    return cls.rsplit("_", 1)[0] if kind_of(cls) in (Kind.HANDLE, Kind.KNOB) else None


def _align_parts(percepts: list[Percept]) -> list[Percept]:
    """Handles and knobs face the way their appliance does (the nearest of its class, where a
    detector saw two: a misdetection's facing must not turn the real one's parts)."""
    apps = [p for p in percepts if kind_of(p.cls) is Kind.APPLIANCE]
    out = []
    for p in percepts:
        owner = _owner(p.cls)
        mine = [a for a in apps if a.cls == owner]
        if mine:
            a = min(mine, key=lambda a: float(np.linalg.norm((_anchor(a) - p.position)[:2])))
            if a.yaw != p.yaw:
                p = replace(p, yaw=a.yaw)
        out.append(p)
    return out


def align_parts(labelled: dict[str, Percept]) -> dict[str, Percept]:
    """``labelled`` with each handle and knob facing the way its appliance (by class) does."""
    aligned = _align_parts(list(labelled.values()))
    return dict(zip(labelled, aligned))


def fuse_appliance(old: Percept, new: Percept) -> Percept:
    """Two percepts of one appliance as one: its pose fitted to the views of both.

    The fullest views are kept (at most ``MAX_BODY_VIEWS``); the candidates are both percepts'
    fits. The fused percept keeps the box and surface point of the less cut-off view.
    """
    if old.body is None and new.body is None:
        return new if not new.truncated or old.truncated else old
    if old.body is None or new.body is None:  # a fitted pose beats the plane of a front
        return new if old.body is None else old
    views = sorted((*old.body.views, *new.body.views), key=lambda v: -v.count)[:MAX_BODY_VIEWS]
    fit = fuse_body_views(old.cls, list(views), [*old.body.fits, *new.body.fits], support=APPLIANCE_SUPPORT)
    base = new if not new.truncated or old.truncated else old
    pos, yaw = fit.pose[:3].copy(), float(fit.pose[3])
    return replace(
        base,
        position=pos,
        yaw=yaw,
        truncated=old.truncated and new.truncated,
        quality=fit.info,
        body=BodyEvidence(tuple(views), (fit, *new.body.fits[:1], *old.body.fits[1:2])),
    )


def model_parts(app: Percept, door: float | None = None) -> list[Percept]:
    """The handle and knob of appliance percept ``app`` where its fitted box model puts them, its
    door at ``door`` (default: the fitted angle); none without a good enough body fit.

    The fit places the handle from the depth points of the whole door (and the knob from the
    body's): better than the handle's or knob's own box, which occlusion and misdetection
    shift, and there when the detector misses the part.
    """
    if app.body is None or app.body.fits[0].inliers < PART_FIT_INLIERS:
        return []
    fit = app.body.fits[0]
    g = APPLIANCES[app.cls]
    out = []
    for cls, p in part_points(app.cls, fit.pose, fit.door if door is None else door).items():
        if cls.endswith("_handle"):
            hl, d = g.handle_half_length, 2 * HANDLE_RADIUS
            size = (d, d, 2 * hl) if g.hinge == "left" else (d, 2 * hl, d)
        else:
            size = (2 * KNOB_BAR[0], 2 * KNOB_DISC_RADIUS, 2 * KNOB_DISC_RADIUS)
        out.append(Percept(cls, app.score, app.box, p.copy(), p, size, float(fit.pose[3])))
    return out


def refresh_parts(
    known: dict[str, Percept], fresh: dict[str, Percept], before: dict[str, Percept] | None = None
) -> dict[str, Percept]:
    """``known`` with the parts of each appliance it kept from an earlier scan placed anew.

    The appliance does not move, its handle moves with its door: the door angle is read again,
    from this scan's views of the appliance (``fresh``), or else from where its handles were
    detected (the angles that put the model's handle nearest them, of those within
    ``HANDLE_ON_ARC``); the parts then go where the model puts them. The knob stays on the kept
    body. A handle not read again stays where it was ``before`` this scan. Each part keeps the
    label it had before; other detections of it (misdetections, or one part seen twice) go.
    """
    out = dict(known)
    before = before or {}
    for app in known.values():
        if kind_of(app.cls) is not Kind.APPLIANCE or app.body is None:
            continue
        if sum(p.cls == app.cls for p in known.values()) != 1:
            continue  # two of a class: which parts are whose is not known
        now = [p for p in fresh.values() if p.cls == app.cls]
        pose = app.body.fits[0].pose
        door: float | None = None
        if len(now) == 1 and now[0] is app:  # this scan's own estimate: its parts where its fit puts them
            door = float(app.body.fits[0].door)
        elif len(now) == 1 and now[0].body is not None:
            door, _ = door_for(app.cls, list(now[0].body.views), pose)
        else:
            seen = [p.position for p in fresh.values() if p.cls == f"{app.cls}_handle"]
            doors = [d for d in (_door_from_handle(app.cls, pose, h) for h in seen) if d is not None]
            door = float(np.median(doors)) if doors else None
        placed = {p.cls: p for p in model_parts(app, door)}
        parts = [f"{app.cls}_handle"] + ([f"{app.cls}_knob"] if APPLIANCES[app.cls].has_knob else [])
        for cls in parts:
            labels = [n for n, p in out.items() if p.cls == cls]
            prior = [n for n, p in before.items() if p.cls == cls]
            keep = prior[0] if prior else (labels[0] if labels else cls)
            if cls in placed and (door is not None or not cls.endswith("_handle")):
                value: Percept | None = placed[cls]
            else:  # the door was not seen again: its handle stays where it was
                value = before.get(keep, out.get(keep))
            if value is None:
                continue
            for n in labels:
                del out[n]
            out[keep] = value
    return out


def _door_from_handle(cls: str, pose: np.ndarray, handle: np.ndarray) -> float | None:
    """The door angle that puts the model's handle nearest ``handle`` (None if it is further
    than ``HANDLE_ON_ARC`` from every place the handle can be: a misdetection)."""
    doors = np.linspace(-0.05, APPLIANCES[cls].open_limit, 120)
    d = [float(np.linalg.norm(part_points(cls, pose, th)[f"{cls}_handle"] - handle)) for th in doors]
    i = int(np.argmin(d))
    return float(doors[i]) if d[i] <= HANDLE_ON_ARC else None


def _anchor(p: Percept) -> np.ndarray:
    """Where a percept is for matching: an appliance's footprint centre, else its position."""
    if kind_of(p.cls) is not Kind.APPLIANCE:
        return p.position
    d = APPLIANCES[p.cls].depth / 2
    return p.position + np.array([np.cos(p.yaw) * d, np.sin(p.yaw) * d, 0.0])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(points, 9)))

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while len(out) >= 2 and _cross(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _footprints(p: Percept) -> list[np.ndarray]:
    """An appliance's footprints on the floor plan: its body's, and its door's where it was fitted."""
    g = APPLIANCES[p.cls]
    c, s = np.cos(p.yaw), np.sin(p.yaw)
    local = np.array([[0.0, -g.width / 2], [g.depth, -g.width / 2], [g.depth, g.width / 2], [0.0, g.width / 2]])
    out = [local @ np.array([[c, s], [-s, c]]) + p.position[:2]]  # counter-clockwise
    if p.body is not None:
        out.append(_hull(door_corners(p.cls, p.body.fits[0].pose, p.body.fits[0].door)[:, :2]))
    return out


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _clip(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """The intersection of two convex polygons, ``clip`` counter-clockwise (Sutherland-Hodgman)."""
    out = list(map(np.asarray, subject))
    for k in range(len(clip)):
        a, b = clip[k], clip[(k + 1) % len(clip)]
        inside = [_cross(b - a, p - a) >= 0 for p in out]
        nxt = []
        for i, p in enumerate(out):
            q = out[i - 1]
            if inside[i] != inside[i - 1]:  # the edge q → p crosses the clip line
                d = p - q
                t = _cross(b - a, a - q) / _cross(b - a, d)
                nxt.append(q + t * d)
            if inside[i]:
                nxt.append(p)
        out = nxt
        if not out:
            break
    return np.array(out).reshape(-1, 2)


def overlapping(a: Percept, b: Percept) -> bool:
    """Whether two appliances stand in one another: a shape of one (body, or door as fitted)
    covers more than ``FOOTPRINT_SHARE`` of the other's on the floor plan. Neighbours touch at
    most (a door swung against the next appliance grazes it); a misdetection stands inside."""
    for x in _footprints(a):
        for y in _footprints(b):
            small = min(_area(x), _area(y))
            if small > 0 and _area(_clip(x, y)) > FOOTPRINT_SHARE * small:
                return True
    return False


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

    Appliances do not move: a re-detection (its footprint centre within the appliance's size, or
    its view explained by the track's pose) adds its view to the track and the pose is fitted to
    all of them (``fuse_appliance``); handles and knobs face the way their appliance does.
    """

    radius: float = TRACK_RADIUS
    tracks: list[_Track] = field(default_factory=list)

    def reset(self) -> None:
        self.tracks.clear()

    def place_parts(self) -> None:
        """Each appliance's handle and knob where its fitted model puts them (``model_parts``):
        the part's track takes that percept, or one is made for a part not detected; further
        tracks of the part (misdetections) are dropped."""
        for app in [t for t in self.tracks if kind_of(t.cls) is Kind.APPLIANCE]:
            if sum(t.cls == app.cls for t in self.tracks) != 1:
                continue  # two of a class: which parts are whose is not known
            for part in model_parts(app.percept):
                mine = sorted(
                    (t for t in self.tracks if t.cls == part.cls),
                    key=lambda t: float(np.linalg.norm(t.percept.position - part.position)),
                )
                if mine:
                    mine[0].percept = part
                    self.tracks = [t for t in self.tracks if t not in mine[1:]]
                else:
                    self.tracks.append(_Track(part.cls, part.cls, part, 0))

    def drop_overlapping(self) -> None:
        """Two appliances cannot stand in one place: of two appliance tracks whose footprints
        (bodies and doors) overlap (a detector that took one appliance or a door for another, or
        a view fitted far off), the one seen in more frames stays (then the better fitted); the
        other is dropped."""
        apps = [t for t in self.tracks if kind_of(t.cls) is Kind.APPLIANCE]

        def rank(t: _Track) -> tuple[int, float]:
            cost = t.percept.body.fits[0].cost if t.percept.body is not None else np.inf
            return (t.seen, -cost)

        dropped: list[_Track] = []
        for a in sorted(apps, key=rank, reverse=True):
            if any(a is d for d in dropped):
                continue
            for b in apps:
                if b is a or any(b is d for d in dropped) or rank(b) > rank(a):
                    continue
                if overlapping(a.percept, b.percept):
                    dropped.append(b)
        self.tracks = [t for t in self.tracks if all(t is not d for d in dropped)]

    def drop_unfitted(self) -> None:
        """An appliance track whose views were too sparse for a body fit (its pose is the plane of
        a front) is dropped when another of its class has a fit: a small false detection (a
        cabinet seen in a patch of wall) must not take the real one's label."""
        fitted = {t.cls for t in self.tracks if kind_of(t.cls) is Kind.APPLIANCE and t.percept.body is not None}
        self.tracks = [
            t
            for t in self.tracks
            if not (kind_of(t.cls) is Kind.APPLIANCE and t.percept.body is None and t.cls in fitted)
        ]

    def relabel(self, base: tuple[float, float, float]) -> dict[str, Percept]:
        """Algorithm 1 over everything tracked so far: call once after the first head scan.
        Unfitted and overlapping appliances are resolved (``drop_unfitted``, ``drop_overlapping``)
        and the appliances' parts placed from their fitted models (``place_parts``) first."""
        self.drop_unfitted()
        self.drop_overlapping()
        self.place_parts()
        labelled = label_left_to_right(self.tracks, lambda t: t.cls, lambda t: t.percept.position, base)
        for label, t in labelled:
            t.label = label
        return {t.label: t.percept for t in self.tracks}

    def _radius(self, cls: str) -> float:
        if kind_of(cls) is Kind.APPLIANCE:  # footprints that overlap are one appliance
            g = APPLIANCES[cls]
            return max(self.radius, g.width, g.depth)
        return self.radius

    @staticmethod
    def _founds(p: Percept, same: list[_Track]) -> bool:
        """Whether a cut-off view of an appliance founds a track: only the first of its class, and
        only with a body fit that explains what was seen (a sliver at the border rarely does)."""
        return not same and p.body is not None and p.body.fits[0].cost < MAX_FOUNDING_COST

    @staticmethod
    def _explained_by(p: Percept, same: list[_Track]) -> _Track | None:
        """For an appliance percept that matched no track by distance: the track of its class
        whose pose explains its view about as well as its own fit (then it is that appliance,
        estimated poorly from this view), if any."""
        if kind_of(p.cls) is not Kind.APPLIANCE or p.body is None:
            return None
        for t in same:
            if t.percept.body is not None:
                cost = pose_cost(p.cls, list(p.body.views), t.percept.body.fits[0].pose)
                if cost <= p.body.fits[0].cost + SAME_APPLIANCE_MARGIN:
                    return t
        return None

    def update(self, percepts: list[Percept], base: tuple[float, float, float]) -> dict[str, Percept]:
        percepts = _align_parts(percepts)
        if not self.tracks:
            labelled = label_left_to_right(percepts, lambda p: p.cls, lambda p: p.position, base)
            self.tracks = [_Track(lbl, p.cls, p, 1) for lbl, p in labelled]
            return {t.label: t.percept for t in self.tracks}
        pairs = sorted(
            (
                (float(np.linalg.norm((_anchor(p) - _anchor(t.percept))[:2])), i, j)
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
            if kind_of(percepts[i].cls) is Kind.APPLIANCE:  # fixed: fit its pose to all its views
                track.percept = fuse_appliance(track.percept, percepts[i])
            # a view that cuts the object off is worse than the one we have
            elif not percepts[i].truncated or track.percept.truncated:
                track.percept = percepts[i]
            track.seen += 1
        for i, p in enumerate(percepts):
            same = [t for t in self.tracks if t.cls == p.cls]
            if i in used_p or (p.truncated and kind_of(p.cls) is Kind.APPLIANCE and not self._founds(p, same)):
                continue  # a cut-off view of an appliance does not found a new one (but see _founds)
            known = self._explained_by(p, same)
            if known is not None:  # a poor estimate of one we have: its view joins that one's
                known.percept = fuse_appliance(known.percept, p)
                known.seen += 1
                continue
            if len(same) == 1 and same[0].label == p.cls:  # a second one appears: the first keeps its name
                label = f"{p.cls}2"
            else:
                label = f"{p.cls}{len(same) + 1}" if same else p.cls
            self.tracks.append(_Track(label, p.cls, p, 1))
        # the parts face the way their appliance's fused pose does
        for t, p in zip(self.tracks, _align_parts([t.percept for t in self.tracks])):
            t.percept = p
        return {t.label: t.percept for t in self.tracks}


def better_fixture(old: Percept, new: Percept, margin: float = 0.3) -> Percept:
    """The better of two estimates of one appliance, which has not moved in between.

    Each pose is scored on both estimates' views (the door at its best angle for each set: it
    may have moved); one that explains them clearly better (by ``margin``) wins. Otherwise both
    fit, and the one the views pin down better (``quality``) is kept.
    """
    if old.body is None or new.body is None:
        return old if old.quality > new.quality else new
    views_old, views_new = list(old.body.views), list(new.body.views)
    pose_old, pose_new = old.body.fits[0].pose, new.body.fits[0].pose
    c_old = pose_cost(old.cls, views_old, pose_old) + pose_cost(old.cls, views_new, pose_old)
    c_new = pose_cost(old.cls, views_old, pose_new) + pose_cost(old.cls, views_new, pose_new)
    if abs(c_old - c_new) > margin:
        return old if c_old < c_new else new
    return old if old.quality > new.quality else new


def to_scene(labelled: dict[str, Percept]) -> Scene:
    return Scene(
        tuple(
            SceneObject(name, p.cls, tuple(float(v) for v in p.position), tuple(float(v) for v in p.size), p.yaw)  # type: ignore[arg-type]
            for name, p in labelled.items()
        )
    )
