"""The paper's Eq. 1 and 2: pixels and depth to camera and world coordinates; robust depth and
surface normals of a box's depth points."""

from __future__ import annotations

import numpy as np

MIN_DEPTH_POINTS = 8


def deproject(u: float, v: float, d: float, K: np.ndarray) -> np.ndarray:
    """Eq. 1: P_c = d · K⁻¹ · [u v 1]ᵀ (OpenCV camera frame, metres)."""
    return d * (np.linalg.inv(K) @ np.array([u, v, 1.0]))


def to_world(p_c: np.ndarray, T_cw: np.ndarray) -> np.ndarray:
    """Eq. 2: P_w = T_c^w · P_c."""
    return T_cw[:3, :3] @ p_c + T_cw[:3, 3]


def project(pts_w: np.ndarray, K: np.ndarray, T_cw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 1 and 2 backwards: world points (N, 3) to pixels ``u``, ``v`` and camera depth ``z`` (N,
    each; a point behind the camera has ``z`` ≤ 0 and pixels that mean nothing)."""
    T_wc = np.linalg.inv(T_cw)
    q = np.asarray(pts_w, float).reshape(-1, 3) @ T_wc[:3, :3].T + T_wc[:3, 3]
    z = np.maximum(q[:, 2], 1e-9)
    return K[0, 0] * q[:, 0] / z + K[0, 2], K[1, 1] * q[:, 1] / z + K[1, 2], q[:, 2]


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


def peaks_1d(values: np.ndarray, bin_size: float, max_peaks: int, min_frac: float = 0.25) -> list[float]:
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
