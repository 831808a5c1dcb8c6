"""An appliance's pose and door angle fitted to what the camera saw: depth points, silhouettes and
rays seen through, over one or several views."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from llmhrc.core.catalog import APPLIANCES
from llmhrc.perception.appliance_model import ApplianceModel, appliance_model, door_maps, model_residuals, to_local
from llmhrc.perception.geometry import grid_normals, grid_points, peaks_1d, vertical_orientations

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
DOOR_MEMO_SIZE = 64
_DOOR_MEMO: OrderedDict[tuple, tuple[tuple[BodyView, ...], tuple[float, float]]] = OrderedDict()
LEVER = 0.3  # metres: a yaw error counts as this lever's displacement (about an appliance's depth)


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
    M, _ = door_maps(model, thetas)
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
    o = to_local(cam[None], poses)[:, 0]  # (P, 3)
    e = to_local(seen, poses)  # (P, M, 3)
    M, _ = door_maps(model, thetas)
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
            for d in peaks_1d(v[facing], 0.01, 3):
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


def door_for(cls: str, views: Sequence[BodyView], pose: np.ndarray) -> tuple[float, float]:
    """The door angle that lets ``pose`` explain ``views`` best, and how well it does then (as
    ``BodyFit.cost``): a 9-step search, then a few Gauss-Newton steps of the angle alone.

    Remembered for the last ``DOOR_MEMO_SIZE`` (views, pose): a scan's merge asks it again of the
    same views and pose (``better_fixture``, then ``refresh_parts``), and a fixture kept from one scan
    to the next is asked again of its own views.
    """
    views = tuple(views)
    pose = np.asarray(pose, float)
    key = (cls, tuple(map(id, views)), pose.tobytes())
    hit = _DOOR_MEMO.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], views)):  # the very views (ids may be reused)
        return hit[1]
    out = _door_search(cls, list(views), pose)
    _DOOR_MEMO[key] = (views, out)  # holding the views keeps their ids from being reused meanwhile
    while len(_DOOR_MEMO) > DOOR_MEMO_SIZE:
        _DOOR_MEMO.popitem(last=False)
    return out


def _door_search(cls: str, views: list[BodyView], pose: np.ndarray) -> tuple[float, float]:
    model = appliance_model(cls)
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


def pose_cost(cls: str, views: Sequence[BodyView], pose: np.ndarray) -> float:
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
