"""From a camera frame to a labelled ``Scene``: detect, place in 3-D (Eq. 1–2), label (Algorithm 1).

The label tracker across frames and scans is ``tracking``; polygon maths is ``polygons``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from llmhrc.core import Scene, SceneObject
from llmhrc.core.camera import CameraFrame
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
from llmhrc.perception.appliance_fit import BodyFit, BodyView, door_for, fit_appliance_body, fuse_body_views
from llmhrc.perception.appliance_model import part_points
from llmhrc.perception.containers import fit_container
from llmhrc.perception.detection import Detection, Detector
from llmhrc.perception.geometry import bar_front, box_size, deproject, robust_depth, surface_point, to_world
from llmhrc.perception.metrics import iou

APPLIANCE_SUPPORT = TABLE_HEIGHT  # appliances stand on the table: a prior for their height

CONTAINER_SUPPORT = TABLE_HEIGHT  # so do plates, bowls and boxes

MAX_BODY_VIEWS = 4  # an appliance's pose is fitted to at most this many views (the fullest)

MIN_BODY_INLIERS = 0.5  # a detection whose best body fit explains less of its points is dropped


PART_FIT_INLIERS = 0.7  # a body fit explaining this share of its points places the handle and knob

HANDLE_ON_ARC = 0.04  # a handle detection this far from every place its door can put it is ignored

BORDER_PX = 4  # a box this near the image's border is cut off (the detector's edges wander a few pixels)

SAME_CONTAINER_IOU = 0.7  # two container boxes overlapping more than this in a frame are one container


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
    range_m: float = 0.0  # horizontal distance from the camera to the surface seen (0: not from a frame)


def _front_plane(frame: CameraFrame, det: Detection, d: float) -> tuple[float, np.ndarray, np.ndarray] | None:
    """An appliance's front as a vertical plane: (yaw, a point on it, along-front direction).

    Fitted to the box's depth points near the front's depth; None if there are too few.
    The returned point is the middle of the front's extent along the plane.
    """
    depth, K, T = frame.depth, frame.K, frame.T_cw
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


def place(det: Detection, frame: CameraFrame, others: tuple[Detection, ...] = ()) -> Percept | None:
    """Eq. 1–2 for one detection; None when its box has no usable depth.

    ``others``: the frame's other detections. An appliance's pose comes from a fit of its box
    model to its depth points (``fit_appliance_body``); without a mask, the pixels of the other
    detections' boxes are left out of that.
    """
    depth, K, T = frame.depth, frame.K, frame.T_cw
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
    return Percept(
        det.cls, det.score, det.box, surf, pos, size, yaw, truncated, quality, body, float(np.linalg.norm(ray[:2]))
    )


def perceive_frame(detector: Detector, frame: CameraFrame) -> list[Percept]:
    """Detect and place every object in one frame (detections without depth are dropped)."""
    out = []
    dets = tuple(detector.detect(frame))
    for det in dets:
        p = place(det, frame, dets)
        if p is not None:
            out.append(p)
    return one_per_place(out)


def _body_radius(cls: str) -> float | None:
    if cls in GRASPABLES:
        return GRASPABLES[cls].radius
    if cls in CONTAINERS:
        return min(CONTAINERS[cls].radius_x, CONTAINERS[cls].radius_y)
    return None


def _same_thing(k: Percept, p: Percept) -> bool:
    """Whether the better detection ``k`` and ``p`` are one free object: of one class and closer than
    its radius, or two containers boxed alike (a cut-off bowl was boxed as a storage box too; a
    thing inside a container is none of these)."""
    rk, rp = _body_radius(k.cls), _body_radius(p.cls)
    if rk is None or rp is None:
        return False
    if k.cls == p.cls and np.linalg.norm(k.position[:2] - p.position[:2]) < min(rk, rp):
        return True
    return k.cls in CONTAINERS and p.cls in CONTAINERS and iou(k.box, p.box) > SAME_CONTAINER_IOU


def one_per_place(percepts: list[Percept]) -> list[Percept]:
    """One free object per place (``_same_thing``), the better detection: the image overlap keeps
    apart a storage box boxed whole and again without its contents, but two real ones cannot
    stand that close."""
    keep: list[Percept] = []
    for p in sorted(percepts, key=lambda p: -p.score):
        if not any(_same_thing(k, p) for k in keep):
            keep.append(p)
    return [p for p in percepts if any(p is k for k in keep)]


def _owner(cls: str) -> str | None:
    """The appliance class a handle or knob class belongs to (None for other classes)."""
    return cls.rsplit("_", 1)[0] if kind_of(cls) in (Kind.HANDLE, Kind.KNOB) else None


def anchor(p: Percept) -> np.ndarray:
    """Where a percept is for matching: an appliance's footprint centre, else its position."""
    if kind_of(p.cls) is not Kind.APPLIANCE:
        return p.position
    d = APPLIANCES[p.cls].depth / 2
    return p.position + np.array([np.cos(p.yaw) * d, np.sin(p.yaw) * d, 0.0])


def align_part_list(percepts: list[Percept]) -> list[Percept]:
    """Handles and knobs face the way their appliance does (the nearest of its class, where a
    detector saw two: a misdetection's facing must not turn the real one's parts)."""
    apps = [p for p in percepts if kind_of(p.cls) is Kind.APPLIANCE]
    out = []
    for p in percepts:
        owner = _owner(p.cls)
        mine = [a for a in apps if a.cls == owner]
        if mine:
            a = min(mine, key=lambda a: float(np.linalg.norm((anchor(a) - p.position)[:2])))
            if a.yaw != p.yaw:
                p = replace(p, yaw=a.yaw)
        out.append(p)
    return out


def align_parts(labelled: dict[str, Percept]) -> dict[str, Percept]:
    """``labelled`` with each handle and knob facing the way its appliance (by class) does."""
    aligned = align_part_list(list(labelled.values()))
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


def to_scene(labelled: dict[str, Percept]) -> Scene:
    return Scene(
        tuple(
            SceneObject(name, p.cls, tuple(float(v) for v in p.position), tuple(float(v) for v in p.size), p.yaw)  # type: ignore[arg-type]
            for name, p in labelled.items()
        )
    )
