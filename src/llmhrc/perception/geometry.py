"""The paper's Eq. 1 and 2: pixels and depth to camera and world coordinates; appliance bodies."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from llmhrc.core.catalog import APPLIANCES, HANDLE_RADIUS, KNOB_BAR, KNOB_DISC_DEPTH, KNOB_DISC_RADIUS

MIN_DEPTH_POINTS = 8
FINE_BOX_WEIGHT = 0.01
SEE_THROUGH_WEIGHT = 1.0  # a ray seen through the model costs as much as an outlier point
SEEN_SAMPLE = 100
# a door is taken for closed unless the views say otherwise: a door that hides the body leaves
# the body free to turn about the hinge (the door angle making up for it); this breaks the tie
# between fits (it is not part of what the fit minimises, which would slide it along that freedom).
# In units of the mean squared residual (final scale) per radian of door angle.
DOOR_PRIOR = 0.2
FINE_POINTS = 250  # points per view in the last steps of a fit
MAX_STARTS = 10  # body fits refined from at most this many starts (the best as they stand)
LEVER = 0.3  # metres: a yaw error counts as this lever's displacement (about an appliance's depth)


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
    """The faces of axis-aligned boxes ``lo``–``hi`` (B, 3); face ``6b + 2a + side`` lies on axis
    ``a`` of box ``b``, at ``lo`` (side 0, outward normal −e_a) or ``hi`` (side 1, +e_a)."""

    lo: np.ndarray
    hi: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        n = np.zeros((len(self.lo), 3, 2, 3))
        for ax in range(3):
            n[:, ax, 0, ax], n[:, ax, 1, ax] = -1.0, 1.0
        return n.reshape(-1, 3)

    @property
    def centre(self) -> np.ndarray:
        c = np.repeat(((self.lo + self.hi) / 2)[:, None, None, :], 3, 1).repeat(2, 2)
        for ax in range(3):
            c[:, ax, 0, ax], c[:, ax, 1, ax] = self.lo[:, ax], self.hi[:, ax]
        return c.reshape(-1, 3)


def _box_faces(boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]]) -> _Faces:
    c = np.array([b[0] for b in boxes], float)
    h = np.array([b[1] for b in boxes], float)
    return _Faces(c - h, c + h)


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
    body_corners: np.ndarray  # (8, 3): the body's outer box
    door_corners: np.ndarray  # (8, 3): the door slab's, in the door frame
    body_solids: int  # the first this many body boxes are walls (then the knob's disc)
    # the faces' outward normals and centres (for culling the ones turned away from a camera)
    body_normal: np.ndarray = field(init=False)
    body_centre: np.ndarray = field(init=False)
    door_normal: np.ndarray = field(init=False)
    door_centre: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        body_normal = self.body.normal.copy()
        # the faces the appliance stands on cannot be seen: give them a normal no camera faces
        body_normal[(self.body.normal[:, 2] < 0) & (self.body.centre[:, 2] < 1e-6)] = 0.0
        object.__setattr__(self, "body_normal", body_normal)
        object.__setattr__(self, "body_centre", self.body.centre)
        object.__setattr__(self, "door_normal", self.door.normal)
        object.__setattr__(self, "door_centre", self.door.centre)


@cache
def appliance_model(cls: str) -> ApplianceModel:
    """The box model of an appliance class, built from the catalog the kitchen is built from.

    Body: bottom, top, back and side walls; where there is a control panel, its divider wall and
    the panel (2 mm proud of the body) with the knob's disc; above a bottom-hinged door, the
    strip over it; the cabinet's shelf. Door: a slab ``door_thickness`` thick in front of the
    opening, the handle's bar (a box round it) and posts. Cylinders are boxes here: the points
    seen on them lie on the boxes' faces.
    """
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
    solids = len(body)  # the walls; the parts after them are too thin to tell seeing through
    if g.has_knob:  # the knob's disc (its bar turns with the knob and is left out)
        r, kd = KNOB_DISC_RADIUS, KNOB_DISC_DEPTH
        body.append(((-kd / 2, g.panel_center_y, g.knob_height * H), (kd / 2, r, r)))
    dt, so, hl, hr = g.door_thickness, g.handle_standoff, g.handle_half_length, HANDLE_RADIUS
    post = (so / 2, 0.008, 0.008)  # the handle's posts, as the kitchen builds them
    if g.hinge == "left":
        z0 = (H - g.door_height) / 2
        hinge = np.array([0.0, W / 2, 0.0])
        slab = ((-dt / 2, -g.door_width / 2, z0 + g.door_height / 2), (dt / 2, g.door_width / 2, g.door_height / 2))
        bar = ((-dt - so, -g.handle_offset, H / 2), (hr, hr, hl + hr))
        posts = [((-dt - so / 2, -g.handle_offset, H / 2 + s * (hl - 0.012)), post) for s in (-1, 1)]
    else:
        hinge = np.array([0.0, W / 2 - g.door_width / 2, t])
        slab = ((-dt / 2, 0.0, g.door_height / 2), (dt / 2, g.door_width / 2, g.door_height / 2))
        bar = ((-dt - so, 0.0, g.handle_offset), (hr, hl + hr, hr))
        posts = [((-dt - so / 2, s * (hl - 0.012), g.handle_offset), (post[0], post[2], post[1])) for s in (-1, 1)]
    door = [slab, bar, *posts]

    def corners(c: tuple[float, ...], h: tuple[float, ...]) -> np.ndarray:
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return np.asarray(c) + signs * np.asarray(h)

    return ApplianceModel(
        cls,
        _box_faces(body),
        _box_faces(door),
        hinge,
        g.hinge == "left",
        g.open_limit,
        corners((D / 2, 0.0, H / 2), (D / 2, W / 2, H / 2)),
        corners(*slab),  # a detection's box is the body's and the door's, not the handle's
        solids,
    )


def _to_local(w: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the frames of poses (P, 4: x, y, z, yaw): (P, N, 3)."""
    c, s = np.cos(poses[:, 3])[:, None], np.sin(poses[:, 3])[:, None]
    d = w[None] - poses[:, None, :3]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)


def _door_maps(model: ApplianceModel, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3, 3) M and dM/dθ with ``p_door = M · (p − hinge)`` at door angles ``thetas``."""
    c, s = np.cos(thetas), np.sin(thetas)
    M = np.zeros((len(thetas), 3, 3))
    dM = np.zeros((len(thetas), 3, 3))
    i, j, k = (0, 1, 2) if model.vertical_hinge else (0, 2, 1)  # the plane it turns in; the axis
    sign = -1.0 if model.vertical_hinge else 1.0  # about -z: x' = c x - s y; about -y: x' = c x + s z
    M[:, i, i] = M[:, j, j] = c
    M[:, i, j], M[:, j, i] = sign * s, -sign * s
    M[:, k, k] = 1.0
    dM[:, i, i] = dM[:, j, j] = -s
    dM[:, i, j], dM[:, j, i] = sign * c, -sign * c
    return M, dM


def part_points(cls: str, pose: np.ndarray, door: float) -> dict[str, np.ndarray]:
    """World positions of an appliance's handle and knob (their grasp points, where the kitchen
    puts its ``_handle`` and ``_knob`` sites) for the appliance at ``pose`` with its door at
    ``door`` radians."""
    g = APPLIANCES[cls]
    model = appliance_model(cls)
    dt, so = g.door_thickness, g.handle_standoff
    site = (
        np.array([-dt - so, -g.handle_offset, g.height / 2])
        if g.hinge == "left"
        else np.array([-dt - so, 0.0, g.handle_offset])
    )
    M, _ = _door_maps(model, np.array([door]))
    local = {f"{cls}_handle": model.hinge + M[0].T @ site}
    if g.has_knob:
        local[f"{cls}_knob"] = np.array([-KNOB_DISC_DEPTH - KNOB_BAR[0], g.panel_center_y, g.knob_height * g.height])
    c, s_ = np.cos(pose[3]), np.sin(pose[3])
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    return {k: R @ v + np.asarray(pose[:3]) for k, v in local.items()}


def door_corners(cls: str, pose: np.ndarray, door: float) -> np.ndarray:
    """World corners (8, 3) of an appliance's door slab at ``pose`` with the door at ``door``."""
    model = appliance_model(cls)
    M, _ = _door_maps(model, np.array([door]))
    local = model.hinge + model.door_corners @ M[0]  # M^T · corner, row-wise
    c, s_ = np.cos(pose[3]), np.sin(pose[3])
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ R.T + np.asarray(pose[:3])


def _nearest_face(
    p: np.ndarray, faces: _Faces, cam: np.ndarray, normal: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point (P, N, 3): distance to the nearest face that faces its hypothesis's ``cam`` (P, 3),
    a signed residual and its gradient wrt the point.

    Where the point projects onto the face the residual is its signed distance along the face's
    normal (point-to-plane), else the distance to the face's nearest edge or corner. Faces turned
    away from the camera cannot have been seen and do not count.
    """
    live = ((cam[:, None, :] - centre[None]) * normal[None]).sum(-1) > 0  # (P, F)
    q = p[:, :, None, :]
    dlo, dhi = q - faces.lo, q - faces.hi  # (P, N, B, 3)
    sx = np.where(dlo < 0, dlo, np.where(dhi > 0, dhi, 0.0))  # signed excess outside the box
    ex2 = sx * sx
    rest = ex2.sum(-1, keepdims=True) - ex2  # a face on axis a: the other axes' excess
    d2 = np.stack([dlo * dlo + rest, dhi * dhi + rest], -1)  # (P, N, B, 3, 2)
    P, N, B = d2.shape[:3]
    d2 = np.where(live.reshape(P, 1, B, 3, 2), d2, np.inf).reshape(P, N, -1)
    k = d2.argmin(-1)  # (P, N)
    pi, ni = np.indices(k.shape)
    rk = np.sqrt(d2[pi, ni, k])
    kb, ka, ks = k // 6, (k // 2) % 3, k % 2
    sxk = sx[pi, ni, kb]  # (P, N, 3)
    plane = np.where((ks == 1)[..., None], dhi[pi, ni, kb], dlo[pi, ni, kb])
    axis = np.arange(3) == ka[..., None]
    dk = np.where(axis, plane, sxk)  # point minus its nearest point on the face
    sign = np.where(ks == 1, 1.0, -1.0)
    along = dk[pi, ni, ka] * sign
    onto = np.abs(along) >= rk - 1e-9
    res = np.where(onto, along, rk)
    nk = np.where(axis, sign[..., None], 0.0)
    grad = np.where(onto[..., None], nk, dk / np.maximum(rk, 1e-12)[..., None])
    return rk, res, grad


def model_residuals(
    model: ApplianceModel, w: np.ndarray, cam: np.ndarray, poses: np.ndarray, thetas: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances (P, N) of world points ``w`` (N, 3) seen from ``cam`` to the model at each
    pose (P, 4: x, y, z, yaw) and door angle (P,), and their Jacobian (P, N, 5) in
    (x, y, z, yaw, door); inf where no face can be seen."""
    p = _to_local(w, poses)
    cl = _to_local(cam[None], poses)[:, 0]
    db, rb, gb = _nearest_face(p, model.body, cl, model.body_normal, model.body_centre)
    M, dM = _door_maps(model, thetas)
    q = p - model.hinge
    pd = np.einsum("pij,pnj->pni", M, q)
    camd = np.einsum("pij,pj->pi", M, cl - model.hinge)
    dd, rd, gd = _nearest_face(pd, model.door, camd, model.door_normal, model.door_centre)
    door = dd < db
    r = np.where(door, rd, rb)
    g = np.where(door[..., None], np.einsum("pni,pij->pnj", gd, M), gb)  # wrt the local point
    c, s = np.cos(poses[:, 3])[:, None], np.sin(poses[:, 3])[:, None]
    J = np.stack(
        [
            -(g[..., 0] * c - g[..., 1] * s),
            -(g[..., 0] * s + g[..., 1] * c),
            -g[..., 2],
            g[..., 0] * p[..., 1] - g[..., 1] * p[..., 0],
            np.where(door, (gd * np.einsum("pij,pnj->pni", dM, q)).sum(-1), 0.0),
        ],
        -1,
    )
    bad = ~np.isfinite(np.minimum(db, dd))
    if bad.any():
        r, J = np.where(bad, np.inf, r), np.where(bad[..., None], 0.0, J)
    return r, J


@dataclass(frozen=True)
class BoxView:
    """The detection box an appliance was seen in, and the camera (for the silhouette term)."""

    box: tuple[float, float, float, float]
    K: np.ndarray
    T_cw: np.ndarray
    shape: tuple[int, int]  # image height, width
    others: tuple[tuple[float, float, float, float], ...] = ()  # the frame's other detections

    def edges(self) -> np.ndarray:
        """Which of the box's edges (x1, y1, x2, y2) are the object's own: not on the image border
        and not straddled by another detection's box (where one of the two hides the other); the
        top and bottom only where both sides are."""
        return _own_edges(self.box, self.shape, self.others)


@cache
def _own_edges(
    box: tuple[float, float, float, float],
    shape: tuple[int, int],
    others: tuple[tuple[float, float, float, float], ...],
) -> np.ndarray:
    h, w = shape
    x1, y1, x2, y2 = box
    m = 6  # a detector's box stops a few pixels short of the border it is cut off by
    ok = np.array([x1 > m, y1 > m, x2 < w - m, y2 < h - m])
    for ox1, oy1, ox2, oy2 in others:
        across_y = max(0.0, min(y2, oy2) - max(y1, oy1)) > 0.25 * (y2 - y1)
        across_x = max(0.0, min(x2, ox2) - max(x1, ox1)) > 0.25 * (x2 - x1)
        ok &= ~np.array(
            [
                across_y and ox1 < x1 - 2 < x1 + 2 < ox2,
                across_x and oy1 < y1 - 2 < y1 + 2 < oy2,
                across_y and ox1 < x2 - 2 < x2 + 2 < ox2,
                across_x and oy1 < y2 - 2 < y2 + 2 < oy2,
            ]
        )
    # cut off at the side or hidden in part, the box's top and bottom are those of what is left in
    # view, not of the whole silhouette (its top and bottom slant in perspective)
    if not (ok[0] and ok[2]):
        ok[1] = ok[3] = False
    ok.flags.writeable = False
    return ok


def silhouette_boxes(model: ApplianceModel, poses: np.ndarray, thetas: np.ndarray, view: BoxView) -> np.ndarray:
    """(P, 4) image boxes (x1, y1, x2, y2) the model covers at each pose: its corners' projections
    (NaN where a corner lies behind the camera)."""
    c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    M, _ = _door_maps(model, thetas)
    door = model.hinge + np.einsum("kj,pji->pki", model.door_corners, M)  # M^T · corner
    local = np.concatenate([np.broadcast_to(model.body_corners, (len(poses), 8, 3)), door], 1)
    wx = c[:, None] * local[..., 0] - s[:, None] * local[..., 1] + poses[:, None, 0]
    wy = s[:, None] * local[..., 0] + c[:, None] * local[..., 1] + poses[:, None, 1]
    wz = local[..., 2] + poses[:, None, 2]
    pc = (np.stack([wx, wy, wz], -1) - view.T_cw[:3, 3]) @ view.T_cw[:3, :3]
    zc = np.where(pc[..., 2] > 0.05, pc[..., 2], np.nan)
    u = view.K[0, 0] * pc[..., 0] / zc + view.K[0, 2]
    v = view.K[1, 1] * pc[..., 1] / zc + view.K[1, 2]
    return np.stack([u.min(1), v.min(1), u.max(1) + 1.0, v.max(1) + 1.0], -1)


def _box_terms(
    model: ApplianceModel, poses: np.ndarray, thetas: np.ndarray, view: BoxView
) -> tuple[np.ndarray, np.ndarray]:
    """Silhouette minus box on the box's edges inside the image (P, E), in pixels, and (P, E, 5)."""
    edges = view.edges()
    h = 1e-3
    P = len(poses)
    steps = np.vstack([np.zeros(5), np.eye(5) * h])  # (6, 5)
    pp = (poses[:, None, :] + steps[None, :, :4]).reshape(-1, 4)
    tt = (thetas[:, None] + steps[None, :, 4]).reshape(-1)
    sil = silhouette_boxes(model, pp, tt, view).reshape(P, 6, 4)[..., edges]
    e = sil[:, 0] - np.asarray(view.box)[edges]
    J = np.moveaxis((sil[:, 1:] - sil[:, :1]) / h, 1, 2)
    return e, np.nan_to_num(J)


@dataclass(frozen=True)
class BodyView:
    """What one camera frame shows of an appliance: its body's depth points and its box."""

    points: np.ndarray  # (N, 3) world points, a sample of those in the detection
    cam: np.ndarray  # camera position
    view: BoxView
    count: int  # how many points the detection had (on the sampling grid)
    seen: np.ndarray | None = None  # (M, 3) a sample of everything seen in the box, background too


def see_through(
    model: ApplianceModel, seen: np.ndarray, cam: np.ndarray, poses: np.ndarray, thetas: np.ndarray, tol: float = 0.008
) -> np.ndarray:
    """(P,) the share of the rays to ``seen`` points that pass more than ``tol`` through the model's
    walls or door before they end: the camera saw through where the model says there is a solid.

    A model turned or moved onto the right surfaces can still put its body where the camera saw
    the table or the wall behind; surface distances alone do not notice, this does.
    """
    o = _to_local(cam[None], poses)[:, 0]  # (P, 3)
    e = _to_local(seen, poses)  # (P, M, 3)
    M, _ = _door_maps(model, thetas)
    od = np.einsum("pij,pj->pi", M, o - model.hinge)
    ed = np.einsum("pij,pmj->pmi", M, e - model.hinge)
    inside = np.zeros(e.shape[:2])
    for org, end, faces, n in ((o, e, model.body, model.body_solids), (od, ed, model.door, 1)):
        lo, hi = faces.lo[:n], faces.hi[:n]  # the walls and the door slab (the parts are too thin)
        d = end - org[:, None, :]  # (P, M, 3), the segment camera → point
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(np.abs(d) > 1e-12, d, 1e-12)
            t1 = (lo[None, None] - org[:, None, None, :]) * inv[:, :, None, :]  # (P, M, B, 3)
            t2 = (hi[None, None] - org[:, None, None, :]) * inv[:, :, None, :]
        t_in = np.maximum(np.minimum(t1, t2).max(-1), 0.0)
        t_out = np.minimum(np.maximum(t1, t2).min(-1), 1.0)
        run = np.clip(t_out - t_in, 0.0, None) * np.linalg.norm(d, axis=-1)[..., None]  # (P, M, B)
        inside = np.maximum(inside, run.max(-1))
    return (inside > tol).mean(1)


@dataclass(frozen=True)
class BodyFit:
    """One fit of an appliance's box model (see ``refine_bodies``)."""

    pose: np.ndarray  # x, y, z, yaw of the appliance frame's origin
    door: float  # fitted door angle (radians)
    cost: float  # what fits are ranked by, lower is better (see refine_bodies)
    inliers: float  # fraction of points within the final scale of the model
    support: float  # inlier points, counted over the detections' full grids
    # how well the views pin the pose down: 1 / (σx² + σy² + (LEVER·σyaw)²) in 1/m², from the
    # fit's information matrix over the detections' full grids (door angle and z marginalised)
    info: float = 0.0


def refine_bodies(
    model: ApplianceModel,
    views: list[BodyView],
    poses: np.ndarray,
    thetas: np.ndarray,
    *,
    scales: tuple[float, ...] = (0.03, 0.015, 0.008, 0.005),
    iters: int = 12,
    points: int | None = None,
    z_prior: float | None = None,
    z_weight: float = 0.02,
    box_weight: float = 0.05,
    box_px: float = 4.0,
) -> list[BodyFit]:
    """Robust fits of pose and door angle from each of the starts ``poses`` (P, 4) and ``thetas``
    (P,) at once, over the points of all ``views``: Levenberg-Marquardt on Cauchy-weighted
    point-to-face distances, the scale annealed through ``scales`` over ``iters`` steps (a step
    that does not lower the objective is taken back; ``iters=0`` just scores the starts).

    ``points``: use only the first this many of each view's points. ``z_prior``: the support's
    height, a pull of ``z_weight`` × the number of points (the bottom is often hidden or cut off).
    Each of a view's own box edges (``BoxView.edges``) pulls the model's silhouette to it with the
    weight of ``box_weight`` × the view's points (Cauchy, ``box_px`` pixels): a box holds other
    things than the appliance, its edges say where the appliance ends.

    ``BodyFit.cost``, what fits are ranked by, is the mean truncated squared residual at the last
    scale plus the box term, rays seen through the model (``see_through``, each as an outlier)
    and ``DOOR_PRIOR`` × the door angle.
    """
    poses = np.array(poses, float).reshape(-1, 4)
    thetas = np.array(thetas, float).reshape(-1)
    P = len(poses)
    cap = 4.0
    data = [(v.points[:points] if points else v.points, v) for v in views]
    n_all = sum(len(w) for w, _ in data)
    scale_px = [float(np.median((w - v.cam) @ v.view.T_cw[:3, 2])) / v.view.K[0, 0] for w, v in data]

    def normal_equations(poses: np.ndarray, thetas: np.ndarray, sc: float) -> tuple[np.ndarray, ...]:
        """The robust objective (P,) and its Gauss-Newton A (P, 5, 5) and b (P, 5)."""
        obj = np.zeros(P)
        A = np.zeros((P, 5, 5))
        b = np.zeros((P, 5))
        for (w, v), mpp in zip(data, scale_px):
            r, J = model_residuals(model, w, v.cam, poses, thetas)
            inside = np.abs(r) < cap * sc
            q = np.where(inside, r / sc, cap)
            obj += 0.5 * sc**2 * np.log1p(q * q).sum(1)
            wt = np.where(inside, 1.0 / (1.0 + q * q), 0.0)
            r = np.where(inside, r, 0.0)
            Jw = J * wt[..., None]
            A += np.einsum("pni,pnj->pij", Jw, J)
            b -= np.einsum("pni,pn->pi", Jw, r)
            if box_weight and v.view.edges().any():
                e, Jb = _box_terms(model, poses, thetas, v.view)
                ok = np.isfinite(e)
                e = np.where(ok, e, 0.0)
                w0 = box_weight * len(w) * mpp**2
                obj += w0 * 0.5 * box_px**2 * np.log1p(np.where(ok, e / box_px, cap) ** 2).sum(1)
                wb = np.where(ok, w0 / (1.0 + (e / box_px) ** 2), 0.0)
                A += np.einsum("pei,pe,pej->pij", Jb, wb, Jb)
                b -= np.einsum("pei,pe,pe->pi", Jb, wb, e)
        if z_prior is not None:
            lam = z_weight * n_all
            obj += 0.5 * lam * (poses[:, 2] - z_prior) ** 2
            A[:, 2, 2] += lam
            b[:, 2] -= lam * (poses[:, 2] - z_prior)
        return obj, A, b

    # Levenberg-Marquardt: a step that does not lower the objective is taken back and damped more
    mu = np.full(P, 1e-3)
    prev = None
    sc_prev = None
    small = False
    for it in range(iters + 1):
        if small and it >= iters // 2:
            it = iters  # converged: check the last step and stop
        sc = scales[min(it * len(scales) // iters, len(scales) - 1)] if iters else scales[-1]
        obj, A, b = normal_equations(poses, thetas, sc)
        if prev is not None and sc == sc_prev:
            p_poses, p_thetas, p_obj, p_A, p_b = prev
            worse = obj > p_obj
            poses = np.where(worse[:, None], p_poses, poses)
            thetas = np.where(worse, p_thetas, thetas)
            obj = np.where(worse, p_obj, obj)
            A = np.where(worse[:, None, None], p_A, A)
            b = np.where(worse[:, None], p_b, b)
            mu = np.where(worse, mu * 8.0, np.maximum(mu / 3.0, 1e-6))
        if it == iters:
            break
        prev, sc_prev = (poses, thetas, obj, A, b), sc
        diag = np.einsum("pii->pi", A)
        Ad = A + (mu[:, None] * diag + 1e-9 * max(n_all, 1))[:, :, None] * np.eye(5)
        step = np.linalg.solve(Ad, b[..., None])[..., 0]
        step = np.clip(step, [-0.05, -0.05, -0.03, -0.1, -0.3], [0.05, 0.05, 0.03, 0.1, 0.3])
        poses = poses + step[:, :4]
        thetas = np.clip(thetas + step[:, 4], -0.05, model.open_limit)
        small = bool(np.abs(step[:, :3]).max() < 2e-4 and np.abs(step[:, 3:]).max() < 5e-4)
    sc = scales[-1]
    cost = np.zeros(P)
    inl = np.zeros(P)
    support = np.zeros(P)
    A = np.zeros((P, 5, 5))
    for (w, v), mpp in zip(data, scale_px):
        r, J = model_residuals(model, w, v.cam, poses, thetas)
        ra = np.where(np.isfinite(r), np.abs(r), 1e3)
        cost += np.minimum((ra / sc) ** 2, cap**2).sum(1)
        frac = (ra < sc).mean(1)
        inl += frac * len(w)
        support += frac * v.count
        wt = np.where(ra < cap * sc, 1.0 / (1.0 + (ra / sc) ** 2), 0.0) * (v.count / len(w))
        A += np.einsum("pni,pn,pnj->pij", J, wt, J)
        if box_weight and v.view.edges().any():
            sil = silhouette_boxes(model, poses, thetas, v.view)[:, v.view.edges()]
            e = np.nan_to_num(sil - np.asarray(v.view.box)[v.view.edges()], nan=1e3)
            cost += box_weight * len(w) * np.minimum((e * mpp / sc) ** 2, cap**2).sum(1)
        if v.seen is not None and len(v.seen):  # seeing through the model counts as an outlier
            cost += SEE_THROUGH_WEIGHT * cap**2 * len(w) * see_through(model, v.seen, v.cam, poses, thetas)
    cost += DOOR_PRIOR * np.maximum(thetas, 0.0) * n_all
    cov = np.linalg.pinv(A + np.eye(5) * 1e-9) * sc**2
    info = 1.0 / (cov[:, 0, 0] + cov[:, 1, 1] + LEVER**2 * cov[:, 3, 3] + 1e-12)
    poses[:, 3] = np.arctan2(np.sin(poses[:, 3]), np.cos(poses[:, 3]))
    return [
        BodyFit(poses[i], float(thetas[i]), cost[i] / n_all, inl[i] / n_all, support[i], float(info[i]))
        for i in range(P)
    ]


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


def grid_normals(pw: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of a grid of world points from their neighbours, and where they are defined
    (all four neighbours valid and no depth edge between them)."""
    ok = np.zeros_like(valid)
    nrm = np.zeros(pw.shape)
    if min(valid.shape) < 3:
        return nrm, ok
    inner = valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    dx = np.where(valid[1:-1, 2:, None] & valid[1:-1, :-2, None], pw[1:-1, 2:] - pw[1:-1, :-2], 0.0)
    dy = np.where(valid[2:, 1:-1, None] & valid[:-2, 1:-1, None], pw[2:, 1:-1] - pw[:-2, 1:-1], 0.0)
    inner &= ((dx * dx).sum(2) < 0.05**2) & ((dy * dy).sum(2) < 0.05**2)
    n = np.cross(dx, dy)
    nn = np.linalg.norm(n, axis=2)
    inner &= nn > 1e-12
    nrm[1:-1, 1:-1] = n / np.maximum(nn, 1e-12)[..., None]
    ok[1:-1, 1:-1] = inner
    return nrm, ok


def vertical_orientations(normals: np.ndarray, max_peaks: int = 3, min_frac: float = 0.04) -> list[float]:
    """Orientations (mod π/2) of the vertical surfaces with these (N, 3) normals, strongest first
    (peaks of a 1° histogram at least ``min_frac`` of the strongest, 8° apart). A door swung
    open can hide most of the body: its few surfaces still make a peak of their own."""
    n = normals[np.abs(normals[:, 2]) < 0.3]
    if not len(n):
        return []
    quarter = np.pi / 2
    ang = np.mod(np.arctan2(n[:, 1], n[:, 0]), quarter)
    hist, edges = np.histogram(ang, bins=90, range=(0.0, quarter))
    smooth = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
    peaks: list[float] = []
    for i in np.argsort(smooth)[::-1]:
        if smooth[i] < min_frac * smooth.max() or len(peaks) == max_peaks:
            break
        a = (edges[i] + edges[i + 1]) / 2
        if any(abs((a - b + quarter / 2) % quarter - quarter / 2) < np.radians(8) for b in peaks):
            continue
        off = (ang - a + quarter / 2) % quarter - quarter / 2
        near = np.abs(off) < np.radians(2)
        peaks.append(float(a + off[near].mean()) if near.any() else float(a))
    return peaks


def _peaks_1d(values: np.ndarray, bin_size: float, max_peaks: int, min_frac: float = 0.25) -> list[float]:
    """The densest places of ``values`` (histogram peaks at least ``min_frac`` of the highest)."""
    if not len(values):
        return []
    lo = float(values.min())
    nb = max(1, int(np.ceil((float(values.max()) - lo) / bin_size)) + 1)
    hist = np.bincount(((values - lo) / bin_size).astype(int), minlength=nb).astype(float)
    smooth = hist + 0.5 * (np.concatenate([[0.0], hist[:-1]]) + np.concatenate([hist[1:], [0.0]]))
    out: list[float] = []
    for i in np.argsort(smooth)[::-1]:
        if smooth[i] < min_frac * smooth.max() or len(out) == max_peaks:
            break
        c = lo + (i + 0.5) * bin_size
        if any(abs(c - o) < 2.5 * bin_size for o in out):
            continue
        near = np.abs(values - c) < bin_size
        out.append(float(np.median(values[near])) if near.any() else c)
    return out


def body_view(
    cls: str,
    depth: np.ndarray,
    K: np.ndarray,
    T_cw: np.ndarray,
    box: tuple[float, float, float, float],
    mask: np.ndarray | None = None,
    *,
    exclude: tuple[tuple[float, float, float, float], ...] = (),
    occluders: tuple[tuple[float, float, float, float], ...] = (),
    support: float | None = None,
    stride: int = 3,
    sample: int = 400,
) -> tuple[BodyView, np.ndarray, np.ndarray] | None:
    """The depth points of an appliance's detection (a random sample of ``sample``), and all of
    them with their normals ((M, 3) each, normals zero where undefined), in the same order.

    With a mask, its pixels. Without, the box's pixels less those of ``exclude`` (the other
    detections of the frame: a neighbouring appliance, an object in front, this one's handle) and
    less what lies further than the appliance's reach behind its nearest points. ``support``: the
    height the appliance stands on; the support and what lies below it, or high above the
    appliance, are left out. ``occluders``: the other detections' boxes; an edge of the box one of
    them straddles does not say where the appliance ends. None if fewer than 30 points remain.
    """
    g = APPLIANCES[cls]
    pw, valid, us, vs = grid_points(depth, K, T_cw, box, stride)
    seen = pw[valid]
    if mask is not None:
        valid &= mask[vs, us]
    else:
        for ox1, oy1, ox2, oy2 in exclude:
            valid &= ~((us >= ox1) & (us < ox2) & (vs >= oy1) & (vs < oy2))
        if valid.sum() < 30:
            return None
        cam_d = (pw - T_cw[:3, 3]) @ T_cw[:3, 2]
        near = float(np.percentile(cam_d[valid], 10))
        valid &= cam_d < near + g.depth + g.width / 2 + 0.1
    if support is not None:
        valid &= (pw[..., 2] > support + 0.003) & (pw[..., 2] < support + g.height + 0.05)
    n = int(valid.sum())
    if n < 30:
        return None
    nrm, nok = grid_normals(pw, valid)
    pts, nrm = pw[valid], np.where(nok[..., None], nrm, 0.0)[valid]
    order = np.random.default_rng(0).permutation(n)  # a fixed shuffle: any prefix is a sample
    others = tuple(tuple(float(c) for c in o) for o in occluders)
    view = BoxView(tuple(float(c) for c in box), K, T_cw, depth.shape, others)  # type: ignore[arg-type]
    seen = seen[np.random.default_rng(1).permutation(len(seen))[:SEEN_SAMPLE]]
    return BodyView(pts[order[:sample]], T_cw[:3, 3].copy(), view, n, seen), pts[order], nrm[order]


def _starts(cls: str, bv: BodyView, normals: np.ndarray, pts: np.ndarray, z0: float) -> list[tuple[np.ndarray, float]]:
    """Candidate poses and door angles for a body fit (see ``fit_appliance_body``)."""
    g = APPLIANCES[cls]
    model = appliance_model(cls)
    cam = bv.cam
    defined = np.abs(normals).sum(1) > 0
    peaks = vertical_orientations(normals[defined])
    to_app = np.median(pts[:, :2], 0) - cam[:2]
    to_app /= max(float(np.linalg.norm(to_app)), 1e-9)
    out: list[tuple[np.ndarray, float]] = []
    for ph in peaks:
        for k in range(4):
            yaw = float(np.arctan2(np.sin(ph + k * np.pi / 2), np.cos(ph + k * np.pi / 2)))
            a = np.array([np.cos(yaw), np.sin(yaw)])
            if a @ to_app < np.cos(np.radians(80)):  # the camera must be in front of the front
                continue
            b = np.array([-a[1], a[0]])
            u, v = pts[:, :2] @ b, pts[:, :2] @ a
            # either end of the points may be the appliance's side (the other cut off or occluded)
            u_lo, u_hi = np.percentile(u, [2, 98])
            sides = {round(float(u_lo) + g.width / 2, 3), round(float(u_hi) - g.width / 2, 3)}
            # the front: a door's thickness behind the nearest points or a depth before the farthest,
            # or a door, front or cavity back wall where surfaces facing this way are densest
            v_lo, v_hi = np.percentile(v, [2, 98])
            fronts = {round(float(v_lo) + g.door_thickness, 3), round(float(v_hi) - g.depth, 3)}
            facing = defined & (np.abs(normals[:, :2] @ a) > np.cos(np.radians(12)))
            for d in _peaks_1d(v[facing], 0.01, 3):
                fronts |= {round(d + g.door_thickness, 3), round(d - g.depth + g.wall, 3)}
            for v0 in sorted(fronts):
                for u0 in sorted(sides):
                    xy = a * v0 + b * u0
                    out.append((np.array([xy[0], xy[1], z0, yaw]), 0.0))
            # where the box says it stands, for the door closed, half open and open
            xy = a * float(np.median(v)) + b * float(np.median(u))
            for theta in (0.0, model.open_limit / 2, model.open_limit * 0.9):
                p0 = place_in_box(model, np.array([xy[0], xy[1], z0, yaw]), theta, bv.view)
                if p0 is not None:
                    out.append((p0, theta))
    return out


def fit_appliance_body(
    cls: str,
    depth: np.ndarray,
    K: np.ndarray,
    T_cw: np.ndarray,
    box: tuple[float, float, float, float],
    mask: np.ndarray | None = None,
    *,
    exclude: tuple[tuple[float, float, float, float], ...] = (),
    occluders: tuple[tuple[float, float, float, float], ...] = (),
    support: float | None = None,
    stride: int = 3,
    coarse_points: int = 60,
    fine_points: int = 400,
) -> tuple[list[BodyFit], BodyView] | None:
    """The pose of appliance ``cls`` from the depth points of one detection (see ``body_view``):
    the (up to) two best fits, best first, and the view.

    Starts: each orientation of the vertical surfaces seen (turned by quarter turns so that the
    front faces the camera); along it, the front where the points' extent or the densest
    surfaces facing that way put it (a closed door, the front, the cavity's back wall), with either
    end of the points as a side; and where the box's edges put it with the door closed, half open
    or open. The ``MAX_STARTS`` best as they stand get a short robust fit on a few points; the
    three best of those the door angle (and, for a side-hinged door, the turn about the hinge)
    that explains their points best; then the best are refined on more points. ``support``: the
    height the appliance stands on (a prior for z). None if there are too few points.
    """
    got = body_view(
        cls,
        depth,
        K,
        T_cw,
        box,
        mask,
        exclude=exclude,
        occluders=occluders,
        support=support,
        stride=stride,
        sample=fine_points,
    )
    if got is None:
        return None
    bv, pts, normals = got  # the starts come from all the points; the fits from the sample
    z0 = support if support is not None else float(np.percentile(pts[:, 2], 2))
    starts = _starts(cls, bv, normals, pts, z0)
    if not starts:
        return None
    return fit_body_views(cls, [bv], starts, support=support, coarse_points=coarse_points), bv


def fit_body_views(
    cls: str,
    views: list[BodyView],
    starts: list[tuple[np.ndarray, float]],
    *,
    support: float | None = None,
    coarse_points: int = 60,
) -> list[BodyFit]:
    """The (up to) two best fits of the model to ``views`` from ``starts``, best first (see
    ``fit_appliance_body``)."""
    model = appliance_model(cls)
    poses = np.array([p for p, _ in starts])
    thetas = np.array([t for _, t in starts])
    if len(starts) > MAX_STARTS:  # the most promising as they stand
        first = refine_bodies(model, views, poses, thetas, iters=0, points=coarse_points)
        keep = np.argsort([f.cost for f in first])[:MAX_STARTS]
        poses, thetas = poses[keep], thetas[keep]
    coarse = refine_bodies(model, views, poses, thetas, iters=5, points=coarse_points, z_prior=support)
    best = sorted(coarse, key=lambda f: f.cost)[:3]
    # for the two best, the door angle that explains their views best: with the body where it
    # is, or (a side-hinged door) with the door where it is and the body turned about the hinge,
    # which a door that hides the body leaves open
    cand_p, cand_t, owner = [], [], []
    for i, f in enumerate(best):
        for pose, th in _door_variants(model, f.pose, f.door):
            cand_p.append(pose)
            cand_t.append(th)
            owner.append(i)
    # scored as they stand, at a scale that forgives the grid's steps
    grid = refine_bodies(
        model, views, np.array(cand_p), np.array(cand_t), iters=0, points=coarse_points, scales=(0.015,)
    )
    picks = [min((g for g, o in zip(grid, owner) if o == i), key=lambda f: f.cost) for i in range(len(best))]
    mid = refine_bodies(
        model,
        views,
        np.array([f.pose for f in picks]),
        np.array([f.door for f in picks]),
        iters=6,
        points=2 * coarse_points,
        z_prior=support,
    )
    two = sorted(mid, key=lambda f: f.cost)
    if len(two) > 1 and _same_fit(two[0], two[1]):
        two = two[:1]
    fine = refine_bodies(
        model,
        views,
        np.array([f.pose for f in two]),
        np.array([f.door for f in two]),
        scales=(0.01, 0.005, 0.003),
        iters=8,
        points=FINE_POINTS,
        z_prior=support,
        box_weight=FINE_BOX_WEIGHT,
    )
    return sorted(fine, key=lambda f: f.cost)


def _same_fit(a: BodyFit, b: BodyFit) -> bool:
    d = a.pose - b.pose
    return bool(
        np.abs(d[:3]).max() < 0.01
        and abs(np.arctan2(np.sin(d[3]), np.cos(d[3]))) < 0.01
        and abs(a.door - b.door) < 0.05
    )


def _door_variants(model: ApplianceModel, pose: np.ndarray, door: float) -> list[tuple[np.ndarray, float]]:
    """Hypotheses near (pose, door): the door at 9 angles with the body fixed; for a side-hinged
    door also the body turned about the hinge by −0.6…0.6 rad (0.1 steps) with the door fixed in
    the world."""
    out = [(pose, float(th)) for th in np.linspace(0.0, model.open_limit, 9)]
    if model.vertical_hinge:
        c, s = np.cos(pose[3]), np.sin(pose[3])
        hinge = pose[:2] + np.array([[c, -s], [s, c]]) @ model.hinge[:2]
        for d in np.linspace(-0.6, 0.6, 13):
            th = door + d
            if d == 0 or not 0.0 <= th <= model.open_limit:
                continue
            yaw = pose[3] + d
            c, s = np.cos(yaw), np.sin(yaw)
            xy = hinge - np.array([[c, -s], [s, c]]) @ model.hinge[:2]
            out.append((np.array([xy[0], xy[1], pose[2], yaw]), float(th)))
    return out


def fuse_body_views(
    cls: str, views: list[BodyView], candidates: list[BodyFit], *, support: float | None = None
) -> BodyFit:
    """One fit to the views of an appliance from several frames: each candidate (the views' own
    best fits) is refined on all of them for a few steps, the best then on more points. A fit
    that one view allows and the others contradict loses; the views constrain each other."""
    model = appliance_model(cls)
    poses = np.array([c.pose for c in candidates])
    thetas = np.array([c.door for c in candidates])
    kw = {"z_prior": support, "box_weight": FINE_BOX_WEIGHT}
    first = refine_bodies(model, views, poses, thetas, iters=0, points=100, **kw)  # type: ignore[arg-type]
    keep = np.argsort([f.cost for f in first])[:2]
    short = refine_bodies(model, views, poses[keep], thetas[keep], scales=(0.01, 0.005), iters=4, points=100, **kw)  # type: ignore[arg-type]
    best = min(short, key=lambda f: f.cost)
    (fit,) = refine_bodies(
        model,
        views,
        best.pose[None],
        np.array([best.door]),
        scales=(0.005, 0.003),
        iters=6,
        points=FINE_POINTS,
        **kw,  # type: ignore[arg-type]
    )
    # the refined fit, unless one of the candidates as they stood explains the views better
    start = refine_bodies(model, views, poses[keep[:1]], thetas[keep[:1]], iters=0, points=FINE_POINTS, **kw)[0]  # type: ignore[arg-type]
    return fit if fit.cost <= start.cost else start


def door_for(cls: str, views: list[BodyView], pose: np.ndarray) -> tuple[float, float]:
    """The door angle that lets ``pose`` explain ``views`` best, and how well it does then (as
    ``BodyFit.cost``): a 9-step search, then a few Gauss-Newton steps of the angle alone."""
    model = appliance_model(cls)
    pose = np.asarray(pose, float)
    doors = np.linspace(0.0, model.open_limit, 9)
    kw = {"iters": 0, "box_weight": FINE_BOX_WEIGHT}
    coarse = refine_bodies(model, views, np.repeat(pose[None], len(doors), 0), doors, **kw)  # type: ignore[arg-type]
    i = int(np.argmin([f.cost for f in coarse]))
    door = float(doors[i])
    for _ in range(3):
        num = den = 0.0
        for v in views:
            r, J = model_residuals(model, v.points, v.cam, pose[None], np.array([door]))
            ok = np.abs(r[0]) < 0.02
            num += float((J[0, ok, 4] * r[0, ok]).sum())
            den += float((J[0, ok, 4] ** 2).sum())
        if den <= 0:
            break
        door = float(np.clip(door - num / den, -0.05, model.open_limit))
    (f,) = refine_bodies(model, views, pose[None], np.array([door]), **kw)  # type: ignore[arg-type]
    return (door, f.cost) if f.cost <= coarse[i].cost else (float(doors[i]), coarse[i].cost)


def pose_cost(cls: str, views: list[BodyView], pose: np.ndarray) -> float:
    """How well ``pose`` explains ``views`` (as ``BodyFit.cost``), the door at its best angle."""
    return door_for(cls, views, pose)[1]


def place_in_box(model: ApplianceModel, pose: np.ndarray, theta: float, view: BoxView) -> np.ndarray | None:
    """``pose`` moved on the floor plan (x, y) until the model's silhouette fills the box's edges
    that lie inside the image (a few robust Gauss-Newton steps); None if it cannot be seen."""
    if view.edges().sum() < 2:
        return None
    pose = np.array(pose, float)
    th = np.array([theta])
    for _ in range(6):
        e, J = _box_terms(model, pose[None], th, view)
        if not np.isfinite(e).all():
            return None
        e, J = e[0], J[0][:, :2]
        wt = 1.0 / (1.0 + (e / 20.0) ** 2)
        A = (J * wt[:, None]).T @ J + 1e-3 * np.eye(2)
        step = np.clip(np.linalg.solve(A, -(J * wt[:, None]).T @ e), -0.15, 0.15)
        pose[:2] += step
        if np.abs(step).max() < 1e-3:
            break
    return pose
