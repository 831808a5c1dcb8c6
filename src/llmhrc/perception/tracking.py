"""Keeping labels across frames and scans: every rule about which detection is which known object.

Within one scan, ``LabelTracker`` keeps Algorithm 1's labels stable frame to frame; between scans
(before each sub-task), ``carry_labels`` / ``merge_scan`` give each re-detected object its old label.
One radius (``TRACK_RADIUS``) says how far an object may seem to move and keep its label.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from llmhrc.core.catalog import APPLIANCES, CONTAINERS, Kind, kind_of
from llmhrc.core.labelling import label_left_to_right
from llmhrc.perception.appliance_fit import pose_cost
from llmhrc.perception.appliance_model import door_corners
from llmhrc.perception.pipeline import (
    Percept,
    align_part_list,
    align_parts,
    anchor,
    fuse_appliance,
    model_parts,
    refresh_parts,
)
from llmhrc.perception.polygons import clip_polygon, convex_hull, polygon_area

TRACK_RADIUS = 0.10  # metres: a re-detection this close to a known object is that object, and keeps its label
# metres from the camera beyond which a later scan's detection only confirms a known object near where it
# was: far along the table, a few pixels of the orange bowl read as an apple (the scan after the robot
# opened the microwave from its side). Over two evaluation runs (YOLO), 6 of the 38 graspables and
# containers detected beyond 2.25 m were not that object, against 2 of 533 between 1.1 and 2.25 m
FAR_RANGE = 2.25
MAX_FOUNDING_COST = 3.0  # a cut-off appliance view fitted worse than this founds no track
SAME_APPLIANCE_MARGIN = 1.0  # see LabelTracker._explained_by (units of BodyFit.cost)
SAME_PART_SPOT = 0.03  # metres: two parts this close are one part, read twice
FOOTPRINT_SHARE = 0.3  # an appliance shape covering this share of another's: one of the two is wrong


def _footprints(p: Percept) -> list[np.ndarray]:
    """An appliance's footprints on the floor plan: its body's, and its door's where it was fitted."""
    g = APPLIANCES[p.cls]
    c, s = np.cos(p.yaw), np.sin(p.yaw)
    local = np.array([[0.0, -g.width / 2], [g.depth, -g.width / 2], [g.depth, g.width / 2], [0.0, g.width / 2]])
    out = [local @ np.array([[c, s], [-s, c]]) + p.position[:2]]  # counter-clockwise
    if p.body is not None:
        out.append(convex_hull(door_corners(p.cls, p.body.fits[0].pose, p.body.fits[0].door)[:, :2]))
    return out


def overlapping(a: Percept, b: Percept) -> bool:
    """Whether two appliances stand in one another: a shape of one (body, or door as fitted)
    covers more than ``FOOTPRINT_SHARE`` of the other's on the floor plan. Neighbours touch at
    most (a door swung against the next appliance grazes it); a misdetection stands inside."""
    for x in _footprints(a):
        for y in _footprints(b):
            small = min(polygon_area(x), polygon_area(y))
            if small > 0 and polygon_area(clip_polygon(x, y)) > FOOTPRINT_SHARE * small:
                return True
    return False


@dataclass
class _Track:
    label: str
    cls: str
    percept: Percept
    seen: int = 0
    modelled: bool = False  # a part placed where its appliance's fitted model puts it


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
                    mine[0].modelled = True
                    self.tracks = [t for t in self.tracks if t not in mine[1:]]
                else:
                    self.tracks.append(_Track(part.cls, part.cls, part, 0, modelled=True))

    def drop_duplicate_parts(self) -> None:
        """A kitchen has one handle and one knob of each appliance. Where no fitted model placed a part
        (its appliance's pose was not pinned down), of several tracks of it the one seen in more frames
        stays (then the surer); and a part where another part stands that is better supported (placed
        by a model, seen more) is that one misread (the microwave's knob read as the oven's) and goes."""
        parts = [t for t in self.tracks if kind_of(t.cls) in (Kind.HANDLE, Kind.KNOB)]
        keep: list[_Track] = []
        for t in sorted(parts, key=lambda t: (t.modelled, t.seen, t.percept.score), reverse=True):
            if any(k.cls == t.cls for k in keep):
                continue
            if any(np.linalg.norm(k.percept.position - t.percept.position) < SAME_PART_SPOT for k in keep):
                continue
            keep.append(t)
        self.tracks = [t for t in self.tracks if t not in parts or any(t is k for k in keep)]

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
        """Algorithm 1 over everything tracked so far: call after the first head scan (and again after
        a second look's views). Unfitted and overlapping appliances are resolved (``drop_unfitted``,
        ``drop_overlapping``), the appliances' parts placed from their fitted models (``place_parts``)
        and parts read twice dropped (``drop_duplicate_parts``) first."""
        self.drop_unfitted()
        self.drop_overlapping()
        self.place_parts()
        self.drop_duplicate_parts()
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
        percepts = align_part_list(percepts)
        if not self.tracks:
            labelled = label_left_to_right(percepts, lambda p: p.cls, lambda p: p.position, base)
            self.tracks = [_Track(lbl, p.cls, p, 1) for lbl, p in labelled]
            return {t.label: t.percept for t in self.tracks}
        pairs = sorted(
            (
                (float(np.linalg.norm((anchor(p) - anchor(t.percept))[:2])), i, j)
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
            if kind_of(p.cls) is Kind.CONTAINER and same:
                # a container cut off at the frame's border is placed from the part it shows: it does
                # not found a second one of its class, and a whole view takes its place
                cut = [t for t in same if t.percept.truncated]
                if p.truncated:
                    continue
                if cut:
                    track = min(cut, key=lambda t: float(np.linalg.norm(t.percept.position[:2] - p.position[:2])))
                    track.percept, track.seen = p, track.seen + 1
                    continue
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
        for t, p in zip(self.tracks, align_part_list([t.percept for t in self.tracks])):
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


def merge_scan(known: dict[str, Percept], fresh: dict[str, Percept]) -> dict[str, Percept]:
    """What a ``ScanPerceiver`` knows after a scan: ``fresh`` under the labels of ``known``
    (``carry_labels``), the parts of the appliances it kept placed anew (``refresh_parts``),
    handles and knobs facing the way their appliance does."""
    out = refresh_parts(carry_labels(known, fresh), fresh, known) if known else dict(fresh)
    return align_parts(out)


def _kept(old: Percept, new: Percept, *, near: bool = False) -> Percept:
    """What a label carries on: the fresh percept, except for an appliance (a fixture: it does not
    move), which keeps the better of its two pose estimates (``better_fixture``), and for a
    re-detection ``near`` the old place whose view cuts it off at the image's border while the old
    one did not (a cut-off box's centre is not the object's: a storage box with something in it
    may be seen only at the border of one frame)."""
    if kind_of(new.cls) is Kind.APPLIANCE:
        return better_fixture(old, new)
    if near and new.truncated and not old.truncated:
        return old
    return new


def _label_radius(cls: str) -> float:
    """How near a re-detection must be to keep an object's label: a container's own radius (its
    estimate from a view at the border of a frame is off by about that much)."""
    if kind_of(cls) is Kind.CONTAINER:
        return max(TRACK_RADIUS, CONTAINERS[cls].radius_x, CONTAINERS[cls].radius_y)
    return TRACK_RADIUS


def _new_fixture(p: Percept, known: dict[str, Percept]) -> bool:
    """Whether an appliance of a class not known yet, first seen in a later scan, is one: not
    where a known appliance stands."""
    return not any(overlapping(p, q) for q in known.values() if kind_of(q.cls) is Kind.APPLIANCE)


def carry_labels(known: dict[str, Percept], fresh: dict[str, Percept]) -> dict[str, Percept]:
    """``fresh`` under the labels of ``known`` (see ``ScanPerceiver``)."""
    out: dict[str, Percept] = {}
    for cls in {p.cls for p in (*known.values(), *fresh.values())}:
        old = [(n, p) for n, p in known.items() if p.cls == cls]
        new = [p for p in fresh.values() if p.cls == cls]
        pairs = sorted(
            (float(np.linalg.norm((p.position - q.position)[:2])), i, j)
            for i, p in enumerate(new)
            for j, (_, q) in enumerate(old)
        )
        used_new: set[int] = set()
        used_old: set[int] = set()
        for dist, i, j in pairs:
            if dist <= _label_radius(cls) and i not in used_new and j not in used_old:
                used_new.add(i)
                used_old.add(j)
                out[old[j][0]] = _kept(old[j][1], new[i], near=True)
        # a far detection no known object explains is left out: not a moved object, nor a new one
        rest_new = [i for i in range(len(new)) if i not in used_new and new[i].range_m <= FAR_RANGE]
        if kind_of(cls) is Kind.CONTAINER and old:  # nor a container only seen cut off (see update)
            rest_new = [i for i in rest_new if not new[i].truncated]
        rest_old = [j for j in range(len(old)) if j not in used_old]
        # the one that moved (a container is not: the basic library cannot pick one up, so one
        # seen far from where it was is another, or a misdetection)
        if len(rest_new) == 1 and len(rest_old) == 1 and kind_of(cls) is not Kind.CONTAINER:
            out[old[rest_old[0]][0]] = _kept(old[rest_old[0]][1], new[rest_new[0]])
            rest_new, rest_old = [], []
        for j in rest_old:  # not seen this time: where it was last seen
            out[old[j][0]] = old[j][1]
        if kind_of(cls) is Kind.APPLIANCE:  # the first scan swept the whole table: a second
            # microwave mid-command is a misdetection (an open door seen from its side)
            rest_new = [] if old else [i for i in rest_new if _new_fixture(new[i], known)]
        taken = set(out) | set(known)
        for i in rest_new:
            if not old and len(rest_new) == 1:
                label = cls  # a single object keeps its class name
            else:
                label = next(f"{cls}{k}" for k in range(2 if cls in taken else 1, 1000) if f"{cls}{k}" not in taken)
            out[label] = new[i]
            taken.add(label)
    return out
