"""An appliance as a rigid body with a hinged door: its faces and parts in its own frame, from the
catalogue's dimensions, and how far observed points lie from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from llmhrc.core.catalog import APPLIANCES, HANDLE_RADIUS, KNOB_BAR, KNOB_DISC_DEPTH, KNOB_DISC_RADIUS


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


def to_local(w: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the frames of poses (P, 4: x, y, z, yaw): (P, N, 3)."""
    c, s = np.cos(poses[:, 3])[:, None], np.sin(poses[:, 3])[:, None]
    d = w[None] - poses[:, None, :3]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)


def door_maps(model: ApplianceModel, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    M, _ = door_maps(model, np.array([door]))
    local = {f"{cls}_handle": model.hinge + M[0].T @ site}
    if g.has_knob:
        local[f"{cls}_knob"] = np.array([-KNOB_DISC_DEPTH - KNOB_BAR[0], g.panel_center_y, g.knob_height * g.height])
    c, s_ = np.cos(pose[3]), np.sin(pose[3])
    R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    return {k: R @ v + np.asarray(pose[:3]) for k, v in local.items()}


def door_corners(cls: str, pose: np.ndarray, door: float) -> np.ndarray:
    """World corners (8, 3) of an appliance's door slab at ``pose`` with the door at ``door``."""
    model = appliance_model(cls)
    M, _ = door_maps(model, np.array([door]))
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
    p = to_local(w, poses)
    cl = to_local(cam[None], poses)[:, 0]
    db, rb, gb = _nearest_face(p, model.body, cl, model.body_normal, model.body_centre)
    M, dM = door_maps(model, thetas)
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
