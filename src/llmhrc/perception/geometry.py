"""The paper's Eq. 1 and 2: pixels and depth to camera and world coordinates; appliance bodies."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

MIN_DEPTH_POINTS = 8


def deproject(u: float, v: float, d: float, K: np.ndarray) -> np.ndarray:
    """Eq. 1: P_c = d · K⁻¹ · [u v 1]ᵀ (OpenCV camera frame, metres)."""
    return d * (np.linalg.inv(K) @ np.array([u, v, 1.0]))


def to_world(p_c: np.ndarray, T_cw: np.ndarray) -> np.ndarray:
    """Eq. 2: P_w = T_c^w · P_c."""
    return T_cw[:3, :3] @ p_c + T_cw[:3, 3]


def robust_depth(
    depth: np.ndarray,
    box: tuple[float, float, float, float],
    mask: np.ndarray | None = None,
    *,
    window: float = 0.2,
    layer: float = 0.04,
    max_range: float = 5.0,
) -> float | None:
    """The depth of the object in ``box``: a median over its depth points, background rejected.

    The points come from the box's central ``window`` (a fraction of its width and height),
    where the surface faces the camera, so the median sits on the surface at the box centre
    rather than behind it. With a mask only the mask's pixels count (the whole mask if the
    window holds too few). Then the nearest dense layer (within ``layer`` of the 20th
    percentile) is kept, which drops the table or wall seen behind a thin object, or a
    knob's disc behind its bar.
    Returns None when there are too few valid depth points.
    """
    h, w = depth.shape
    x1, y1, x2, y2 = box
    if not (x2 > x1 and y2 > y1):
        return None
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    hw, hh = max(1.5, (x2 - x1) * window / 2), max(1.5, (y2 - y1) * window / 2)
    wx1, wx2 = max(0, int(np.floor(cx - hw))), min(w, int(np.ceil(cx + hw)))
    wy1, wy2 = max(0, int(np.floor(cy - hh))), min(h, int(np.ceil(cy + hh)))
    if wx2 <= wx1 or wy2 <= wy1:
        return None
    win = depth[wy1:wy2, wx1:wx2]
    valid = (win > 0.05) & (win < max_range) & np.isfinite(win)
    if mask is not None:
        vals = win[valid & mask[wy1:wy2, wx1:wx2]]
        if vals.size < MIN_DEPTH_POINTS:
            all_vals = depth[mask]
            vals = all_vals[(all_vals > 0.05) & (all_vals < max_range)]
        if not vals.size:
            return None
    else:
        vals = win[valid]
        if vals.size < MIN_DEPTH_POINTS:
            return None
    ref = float(np.percentile(vals, 20))
    front = vals[np.abs(vals - ref) < layer]
    return float(np.median(front if front.size else vals))


def _bar_dips(lines: np.ndarray, k: int, standoff: float) -> tuple[list[int], list[float]]:
    """Per line, the column of the most prominent depth dip (a bar in front of both sides)."""
    from numpy.lib.stride_tricks import sliding_window_view

    r = np.where(lines > 0.05, lines, np.inf)
    n, m = r.shape
    w = 2 * k
    pad = np.full((n, w), -np.inf)
    left = sliding_window_view(np.hstack([pad, r]), w, axis=1)[:, :m].max(axis=2)  # r[x-w .. x-1]
    right = sliding_window_view(np.hstack([r, pad]), w, axis=1)[:, 1 : m + 1].max(axis=2)  # r[x+1 .. x+w]
    prominence = np.minimum(left, right) - r
    prominence[~np.isfinite(prominence) | ~np.isfinite(r)] = -np.inf
    top = prominence.max(axis=1)
    picks, depths = [], []
    for i in np.nonzero(top > standoff)[0]:
        cols = np.nonzero(prominence[i] >= top[i] - 0.002)[0]  # the middle of a flat-fronted bar
        c = int(np.median(cols))
        picks.append(c)
        depths.append(float(r[i, c]))
    return picks, depths


def bar_front(
    depth: np.ndarray, box: tuple[float, float, float, float], K: np.ndarray, *, standoff: float = 0.02
) -> tuple[float, float, float] | None:
    """(u, v, d) of a bar's front at the box's middle, from depth alone.

    A handle's box also covers its posts, a knob's its disc, so the box centre can miss the
    bar. Along the bar, the middle 40% of the box shows the bar in front of the door or
    disc: on each line across it the bar is the depth dip that stands ``standoff`` or more
    in front of both sides. Both orientations are tried; the one whose dips line up wins.
    """
    h, w = depth.shape
    x1, y1 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x2, y2 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    if x2 - x1 < 3 or y2 - y1 < 3:
        return None
    inner = depth[y1:y2, x1:x2]
    valid = inner[inner > 0.05]
    if not valid.size:
        return None
    k = max(2, round(0.02 * K[0, 0] / float(np.median(valid))))  # ~2 cm in pixels
    best: tuple[tuple[int, float], tuple[float, float, float]] | None = None
    for vertical in (True, False):
        # look 2k pixels past the box across the bar: the door or disc around it lies there
        if vertical:
            lo, hi = max(0, x1 - 2 * k), min(w, x2 + 2 * k)
            lines, start, off = depth[y1:y2, lo:hi].astype(float), lo, x1 - lo
        else:
            lo, hi = max(0, y1 - 2 * k), min(h, y2 + 2 * k)
            lines, start, off = depth[lo:hi, x1:x2].astype(float).T, lo, y1 - lo
        n = lines.shape[0]
        band = lines[int(0.3 * n) : max(int(0.3 * n) + 1, int(0.7 * n))]
        picks, depths = _bar_dips(band, k, standoff)
        span = (x2 - x1) if vertical else (y2 - y1)
        kept = [(p, d) for p, d in zip(picks, depths) if off <= p < off + span]  # on the part itself
        if len(kept) < 2:
            continue
        across, along = start + float(np.median([p for p, _ in kept])) + 0.5, 0.5 * n
        u, v = (across, y1 + along) if vertical else (x1 + along, across)
        score = (len(kept), -float(np.std([p for p, _ in kept])))
        if best is None or score > best[0]:
            best = (score, (u, v, float(np.median([d for _, d in kept]))))
    return None if best is None else best[1]


def surface_point(box: tuple[float, float, float, float], d: float, K: np.ndarray, T_cw: np.ndarray) -> np.ndarray:
    """World point at the box centre and depth ``d``: the object's surface facing the camera."""
    u, v = (box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0
    return to_world(deproject(u, v, d, K), T_cw)


def box_size(box: tuple[float, float, float, float], d: float, K: np.ndarray) -> tuple[float, float]:
    """Metric width and height of a box seen at depth ``d``."""
    return (box[2] - box[0]) * d / K[0, 0], (box[3] - box[1]) * d / K[1, 1]


# ----------------------------------------------------------------------------- appliance bodies
#
# An appliance is a box of known size with a door (the catalog). Its pose is fitted to the depth
# points of its detection by matching them to the faces of that box model, door included at a
# fitted angle, so a door swung open explains its own points instead of tilting the front.


@dataclass(frozen=True)
class _Faces:
    """Axis-aligned rectangles: each a degenerate box ``lo``–``hi`` with an outward ``normal``."""

    lo: np.ndarray
    hi: np.ndarray
    normal: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.lo + self.hi) / 2.0


def _box_faces(boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]]) -> _Faces:
    lo, hi, n = [], [], []
    for c, h in boxes:
        c_, h_ = np.asarray(c, float), np.asarray(h, float)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                a, b = c_ - h_, c_ + h_
                a[axis] = b[axis] = c_[axis] + sign * h_[axis]
                e = np.zeros(3)
                e[axis] = sign
                lo.append(a)
                hi.append(b)
                n.append(e)
    return _Faces(np.array(lo), np.array(hi), np.array(n))


@dataclass(frozen=True)
class ApplianceModel:
    """An appliance's surfaces in its own frame (catalog convention: x into the appliance, y to the
    viewer's left, origin at the middle of the front's bottom edge); the door's in the door frame."""

    cls: str
    body: _Faces
    door: _Faces
    hinge: np.ndarray  # the door frame's origin in the appliance frame
    vertical_hinge: bool  # about -z at the left edge (True) or about -y at the bottom (False)
    open_limit: float

    def door_map(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """M and dM/dθ with ``p_door = M · (p − hinge)`` at door angle ``theta``."""
        c, s = np.cos(theta), np.sin(theta)
        if self.vertical_hinge:
            return (np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                    np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]]))  # fmt: skip
        return (np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]),
                np.array([[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]]))  # fmt: skip


@cache
def appliance_model(cls: str) -> ApplianceModel:
    """The box model of an appliance class, built from the catalog the kitchen is built from.

    Body: bottom, top, back and side walls; where there is a control panel, its divider wall and
    the panel (2 mm proud of the body); above a bottom-hinged door, the strip over it; the
    cabinet's shelf. Door: one slab ``door_thickness`` thick in front of the opening. Handles and
    knobs are left out (they are detected on their own; their points count as outliers).
    """
    from llmhrc.core.catalog import APPLIANCES

    g = APPLIANCES[cls]
    W, D, H, t = g.width, g.depth, g.height, g.wall
    body = [
        ((D / 2, 0.0, t / 2), (D / 2, W / 2, t / 2)),
        ((D / 2, 0.0, H - t / 2), (D / 2, W / 2, t / 2)),
        ((D - t / 2, 0.0, H / 2), (t / 2, W / 2, H / 2)),
        ((D / 2, W / 2 - t / 2, H / 2), (D / 2, t / 2, H / 2)),
        ((D / 2, -W / 2 + t / 2, H / 2), (D / 2, t / 2, H / 2)),
    ]
    panel_w = W - g.door_width
    if panel_w > 0.01:
        body.append(((D / 2, W / 2 - g.door_width - t / 2, H / 2), (D / 2, t / 2, H / 2)))
        body.append(((t / 2 - 0.002, -W / 2 + panel_w / 2, H / 2), (t / 2, panel_w / 2, H / 2)))
    if g.hinge == "bottom" and g.door_height < H - 2 * t:
        top_h = H - g.door_height - t
        body.append(((t / 2, W / 2 - g.door_width / 2, H - top_h / 2), (t / 2, g.door_width / 2, top_h / 2)))
    if g.push_latch:  # the cabinet: a shelf half-way up
        body.append(((D / 2, 0.0, H / 2), (D / 2 - t, W / 2 - t, t / 2)))
    dt = g.door_thickness
    if g.hinge == "left":
        z0 = (H - g.door_height) / 2
        hinge = np.array([0.0, W / 2, 0.0])
        door = [((-dt / 2, -g.door_width / 2, z0 + g.door_height / 2), (dt / 2, g.door_width / 2, g.door_height / 2))]
    else:
        hinge = np.array([0.0, W / 2 - g.door_width / 2, t])
        door = [((-dt / 2, 0.0, g.door_height / 2), (dt / 2, g.door_width / 2, g.door_height / 2))]
    return ApplianceModel(cls, _box_faces(body), _box_faces(door), hinge, g.hinge == "left", g.open_limit)


def _nearest_face(p: np.ndarray, faces: _Faces, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point: distance to the nearest face that faces ``cam``, a signed residual and its gradient.

    Where the point projects onto the face the residual is its signed distance along the face's
    normal (point-to-plane), else the distance to the face's nearest edge or corner.
    """
    live = ((cam - faces.centre) * faces.normal).sum(1) > 0  # back faces cannot be seen
    lo, hi, nrm = faces.lo[live], faces.hi[live], faces.normal[live]
    n = len(p)
    if not len(lo):
        return np.full(n, np.inf), np.zeros(n), np.zeros((n, 3))
    d = p[:, None, :] - np.minimum(np.maximum(p[:, None, :], lo[None]), hi[None])
    dist = np.sqrt((d * d).sum(2))
    k = dist.argmin(1)
    idx = np.arange(n)
    dk, rk, nk = d[idx, k], dist[idx, k], nrm[k]
    along = (dk * nk).sum(1)
    onto = np.abs(along) >= rk - 1e-9
    res = np.where(onto, along, rk)
    grad = np.where(onto[:, None], nk, dk / np.maximum(rk, 1e-12)[:, None])
    return rk, res, grad


def _to_local(w: np.ndarray, pose: np.ndarray) -> np.ndarray:
    c, s = np.cos(pose[3]), np.sin(pose[3])
    d = w - pose[:3]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)


def model_residuals(
    model: ApplianceModel, w: np.ndarray, cam: np.ndarray, pose: np.ndarray, theta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances of world points ``w`` to the model at ``pose`` (x, y, z, yaw) and door
    angle ``theta`` seen from ``cam``, and their Jacobian (N, 5) in (x, y, z, yaw, theta)."""
    p = _to_local(w, pose)
    cl = _to_local(cam[None], pose)[0]
    db, rb, gb = _nearest_face(p, model.body, cl)
    M, dM = model.door_map(theta)
    pd = (p - model.hinge) @ M.T
    dd, rd, gd = _nearest_face(pd, model.door, M @ (cl - model.hinge))
    door = dd < db
    r = np.where(door, rd, rb)
    g = np.where(door[:, None], gd @ M, gb)  # gradient wrt the local point
    c, s = np.cos(pose[3]), np.sin(pose[3])
    J = np.empty((len(w), 5))
    J[:, 0] = -(g[:, 0] * c - g[:, 1] * s)
    J[:, 1] = -(g[:, 0] * s + g[:, 1] * c)
    J[:, 2] = -g[:, 2]
    J[:, 3] = g[:, 0] * p[:, 1] - g[:, 1] * p[:, 0]
    J[:, 4] = np.where(door, (gd * ((p - model.hinge) @ dM.T)).sum(1), 0.0)
    bad = ~np.isfinite(r)
    if bad.any():
        r, J = np.where(bad, np.inf, r), np.where(bad[:, None], 0.0, J)
    return r, J


@dataclass(frozen=True)
class BodyFit:
    pose: np.ndarray  # x, y, z, yaw of the appliance frame's origin
    door: float  # fitted door angle (radians)
    cost: float  # mean truncated squared residual, in units of the final scale
    inliers: float  # fraction of points within the final scale of the model


def refine_body(
    model: ApplianceModel,
    w: np.ndarray,
    cam: np.ndarray,
    pose: np.ndarray,
    theta: float,
    *,
    scales: tuple[float, ...] = (0.03, 0.015, 0.008, 0.005),
    iters: int = 12,
    z_prior: float | None = None,
    z_weight: float = 0.02,
) -> BodyFit:
    """Robust Gauss-Newton (Cauchy weights, annealed scale) of pose and door angle.

    ``z_prior``: the support's height; the fit is pulled towards it with the weight of
    ``z_weight`` × the number of points (the bottom is often hidden or cut off).
    """
    pose = np.array(pose, float)
    theta = float(theta)
    cap = 4.0
    for it in range(iters):
        sc = scales[min(it * len(scales) // iters, len(scales) - 1)]
        r, J = model_residuals(model, w, cam, pose, theta)
        wt = 1.0 / (1.0 + (r / sc) ** 2)
        wt[~(np.abs(r) < cap * sc)] = 0.0
        r = np.where(wt > 0, r, 0.0)
        A = (J * wt[:, None]).T @ J
        b = -(J * wt[:, None]).T @ r
        A += np.eye(5) * 1e-6 * max(float(wt.sum()), 1.0)
        if z_prior is not None:
            lam = z_weight * len(w)
            A[2, 2] += lam
            b[2] -= lam * (pose[2] - z_prior)
        step = np.linalg.solve(A, b)
        step = np.clip(step, [-0.05, -0.05, -0.03, -0.1, -0.3], [0.05, 0.05, 0.03, 0.1, 0.3])
        pose += step[:4]
        theta = float(np.clip(theta + step[4], -0.05, model.open_limit))
        if np.abs(step[:3]).max() < 2e-4 and abs(step[3]) < 5e-4 and it >= iters // 2:
            break
    r, _ = model_residuals(model, w, cam, pose, theta)
    sc = scales[-1]
    ra = np.where(np.isfinite(r), np.abs(r), 1e3)
    cost = float(np.mean(np.minimum((ra / sc) ** 2, cap**2)))
    pose[3] = float(np.arctan2(np.sin(pose[3]), np.cos(pose[3])))
    return BodyFit(pose, theta, cost, float(np.mean(ra < sc)))


def grid_points(
    depth: np.ndarray, K: np.ndarray, T_cw: np.ndarray, box: tuple[float, float, float, float], stride: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World points on a pixel grid over ``box``: (points (h, w, 3), valid (h, w), us, vs)."""
    hgt, wid = depth.shape
    x1, y1 = max(0, round(box[0])), max(0, round(box[1]))
    x2, y2 = min(wid, round(box[2])), min(hgt, round(box[3]))
    us, vs = np.meshgrid(np.arange(x1, x2, stride), np.arange(y1, y2, stride))
    dv = depth[vs, us].astype(float)
    valid = (dv > 0.05) & (dv < 5.0) & np.isfinite(dv)
    Ki = np.linalg.inv(K)
    rays = np.stack([Ki[0, 0] * us + Ki[0, 2], Ki[1, 1] * vs + Ki[1, 2], np.ones(us.shape)], -1)
    pw = (rays * dv[..., None]) @ T_cw[:3, :3].T + T_cw[:3, 3]
    return pw, valid, us, vs


def vertical_orientations(pw: np.ndarray, valid: np.ndarray, max_peaks: int = 2) -> list[float]:
    """Orientations (mod π/2) of the vertical surfaces in a grid of world points, strongest first.

    Normals from neighbouring grid points; those of vertical surfaces vote in a 1° histogram.
    """
    ok = valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    dx = pw[1:-1, 2:] - pw[1:-1, :-2]
    dy = pw[2:, 1:-1] - pw[:-2, 1:-1]
    ok &= ((dx * dx).sum(2) < 0.05**2) & ((dy * dy).sum(2) < 0.05**2)  # no depth edge
    n = np.cross(dx[ok], dy[ok])
    nn = np.linalg.norm(n, axis=1)
    n = n[nn > 1e-12] / nn[nn > 1e-12, None]
    n = n[np.abs(n[:, 2]) < 0.3]
    if not len(n):
        return []
    quarter = np.pi / 2
    ang = np.mod(np.arctan2(n[:, 1], n[:, 0]), quarter)
    hist, edges = np.histogram(ang, bins=90, range=(0.0, quarter))
    smooth = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
    peaks: list[float] = []
    for i in np.argsort(smooth)[::-1]:
        if smooth[i] < 0.2 * smooth.max() or len(peaks) == max_peaks:
            break
        a = (edges[i] + edges[i + 1]) / 2
        off = (ang - a + quarter / 2) % quarter - quarter / 2
        if any(abs((a - b + quarter / 2) % quarter - quarter / 2) < np.radians(8) for b in peaks):
            continue
        near = np.abs(off) < np.radians(2)
        peaks.append(float(a + off[near].mean()) if near.any() else float(a))
    return peaks


def fit_appliance_body(
    cls: str,
    depth: np.ndarray,
    K: np.ndarray,
    T_cw: np.ndarray,
    box: tuple[float, float, float, float],
    mask: np.ndarray | None = None,
    *,
    support: float | None = None,
    stride: int = 3,
    coarse_points: int = 120,
    fine_points: int = 500,
) -> tuple[BodyFit, int] | None:
    """The pose of appliance ``cls`` from the depth points of its detection, and how many there were.

    Starts: each orientation of the vertical surfaces seen (turned by quarter turns so that the
    front faces the camera), placed with its back or its front on the points' extent, door closed,
    half open and open; a coarse robust fit from each on a few points, then the two best on more.
    ``support``: the height the appliance stands on (a prior for z). None if too few points.
    """
    from llmhrc.core.catalog import APPLIANCES

    g = APPLIANCES[cls]
    model = appliance_model(cls)
    pw, valid, us, vs = grid_points(depth, K, T_cw, box, stride)
    if mask is not None:
        valid &= mask[vs, us]
    else:
        # a box holds what lies behind the appliance too: keep what lies within its reach of the front
        cam_d = ((pw - T_cw[:3, 3]) @ T_cw[:3, 2]).astype(float)
        if valid.sum() < 30:
            return None
        near = float(np.percentile(cam_d[valid], 10))
        valid &= cam_d < near + g.depth + g.width / 2 + 0.1
    n_valid = int(valid.sum())
    if n_valid < 30:
        return None
    pts = pw[valid]
    cam = T_cw[:3, 3]
    peaks = vertical_orientations(pw, valid)
    if not peaks:
        return None
    to_app = np.median(pts[:, :2], 0) - cam[:2]
    to_app /= max(float(np.linalg.norm(to_app)), 1e-9)
    z0 = support if support is not None else float(np.percentile(pts[:, 2], 2))
    starts = []
    for ph in peaks:
        for k in range(4):
            yaw = float(np.arctan2(np.sin(ph + k * np.pi / 2), np.cos(ph + k * np.pi / 2)))
            a = np.array([np.cos(yaw), np.sin(yaw)])
            if a @ to_app < np.cos(np.radians(80)):  # the camera must be in front of the front
                continue
            b = np.array([-a[1], a[0]])
            u, v = pts[:, :2] @ b, pts[:, :2] @ a
            u0 = (np.percentile(u, 2) + np.percentile(u, 98)) / 2
            # the front a door's thickness behind the nearest points, or a depth before the farthest
            fronts = {
                round(float(np.percentile(v, 2)) + g.door_thickness, 3),
                round(float(np.percentile(v, 98)) - g.depth, 3),
            }
            for v0 in fronts:
                xy = a * v0 + b * u0
                for theta in (0.0, 0.75, 1.5):
                    starts.append((np.array([xy[0], xy[1], z0, yaw]), min(theta, model.open_limit)))
    if not starts:
        return None
    rng = np.random.default_rng(0)
    few = pts[rng.choice(len(pts), min(len(pts), coarse_points), replace=False)]
    coarse = sorted(
        (refine_body(model, few, cam, p0, t0, iters=8, z_prior=support) for p0, t0 in starts), key=lambda f: f.cost
    )
    many = pts[rng.choice(len(pts), min(len(pts), fine_points), replace=False)]
    fits = [
        refine_body(model, many, cam, f.pose, f.door, scales=(0.01, 0.005, 0.003), iters=10, z_prior=support)
        for f in coarse[:2]
    ]
    return min(fits, key=lambda f: f.cost), n_valid
