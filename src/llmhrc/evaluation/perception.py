"""``llmhrc perception eval``: mAP on the held-out rendered split, 3-D error against the sim's truth, timing."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from llmhrc.core.catalog import APPLIANCES, Kind, kind_of
from llmhrc.perception.detection import Detector
from llmhrc.perception.metrics import MAP50, MAP50_95, iou, mean_ap
from llmhrc.perception.pipeline import place
from llmhrc.robot.sim import dataset, hsr_model
from llmhrc.robot.sim.camera import HeadCamera
from llmhrc.robot.sim.truth import object_center
from llmhrc.robot.sim.world import World

MARKER_CLASSES = (Kind.GRASPABLE, Kind.HANDLE, Kind.KNOB)


def read_split(root: Path, split: str) -> list[tuple[Path, list[tuple[str, tuple[float, float, float, float]]]]]:
    """Images of a YOLO-format split with their boxes in pixels."""
    from PIL import Image

    out = []
    for img in sorted((root / "images" / split).glob("*.jpg")):
        w, h = Image.open(img).size
        boxes = []
        label = root / "labels" / split / f"{img.stem}.txt"
        for line in label.read_text().splitlines() if label.exists() else []:
            c, cx, cy, bw, bh = line.split()
            cx, cy, bw, bh = float(cx) * w, float(cy) * h, float(bw) * w, float(bh) * h
            boxes.append((dataset.CLASSES[int(c)], (cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2)))
        out.append((img, boxes))
    return out


def detection_map(detector: Detector, root: Path, split: str = "test") -> dict[str, object]:
    """mAP50 and mAP50-95 of ``detector`` (needs ``detect_rgb``) on a rendered split; also its time per image."""
    from PIL import Image

    preds: dict[str, list] = {}
    gts: dict[str, dict[int, list]] = {}
    times = []
    items = read_split(root, split)
    for i, (img, boxes) in enumerate(items):
        rgb = np.asarray(Image.open(img).convert("RGB"))
        t = time.perf_counter()
        dets = detector.detect_rgb(rgb)  # type: ignore[attr-defined]
        times.append(time.perf_counter() - t)
        for d in dets:
            preds.setdefault(d.cls, []).append((i, d.score, d.box))
        for cls, b in boxes:
            gts.setdefault(cls, {}).setdefault(i, []).append(b)
    m50, per50 = mean_ap(preds, gts, MAP50)
    m5095, _ = mean_ap(preds, gts, MAP50_95)
    return {
        "images": len(items),
        "mAP50": round(m50, 4),
        "mAP50_95": round(m5095, 4),
        "AP50_per_class": {k: round(v, 4) for k, v in sorted(per50.items())},
        "ms_per_image_median": round(1000 * statistics.median(times), 2) if times else None,
    }


def marker_points(world: World, cam_pos: np.ndarray) -> dict[str, tuple[str, np.ndarray]]:
    """The paper's AR-marker ground truth: where the ray from the camera to each object's centre
    first meets that object's surface (instance → (class, point)); occluded ones are left out."""
    m, d = world.model, world.data
    centres: dict[str, tuple[str, np.ndarray]] = {}
    for name, p in world.spec.objects.items():
        if kind_of(p.cls) in MARKER_CLASSES:
            centres[name] = (p.cls, object_center(world, name))
    for a in world.spec.appliances:
        centres[f"{a}_handle"] = (f"{a}_handle", world.site_pos(f"{a}_handle"))
        if APPLIANCES[a].has_knob:
            centres[f"{a}_knob"] = (f"{a}_knob", world.site_pos(f"{a}_knob"))
    out = {}
    geomid = np.zeros(1, np.int32)
    groups = np.ones(6, np.uint8)
    groups[hsr_model.ROBOT_GEOM_GROUP] = 0
    for name, (cls, c) in centres.items():
        v = c - cam_pos
        dist = mujoco.mj_ray(m, d, cam_pos, v / np.linalg.norm(v), groups, 1, -1, geomid)
        if dist < 0 or geomid[0] < 0:
            continue
        hit = world.instance_of_geom.get(int(geomid[0]))
        if hit is None or hit[0] != name:
            continue  # something else is in front
        out[name] = (cls, cam_pos + v / np.linalg.norm(v) * dist)
    return out


def position_errors(
    detectors: dict[str, Detector], scenes: int, views: int = 3, progress: Callable[[], None] | None = None
) -> dict[str, object]:
    """Median distance between each detector's surface point and the AR-marker truth, on fresh held-out scenes."""
    errs: dict[str, dict[str, list[float]]] = {k: {} for k in detectors}
    base = dataset.SPLIT_SEEDS["test"] + 50_000
    for s in range(scenes):
        world = World(dataset.varied_spec(base + s))
        world.step(150)
        cam = HeadCamera(world.model, instances=world.instance_of_geom)
        rng = np.random.default_rng(base + s)
        try:
            for _ in range(views):
                dataset.place_camera(world, rng)
                frame = cam.frame(world.data, segmentation=True)
                truth = marker_points(world, frame.T_cw[:3, 3])
                gt_boxes = {
                    b.instance: (b.cls, (b.x1, b.y1, b.x2, b.y2))
                    for b in dataset.boxes_from_segmentation(world, cam.geom_segmentation(world.data))
                    if b.instance in truth
                }
                for key, det in detectors.items():
                    for dt in det.detect(frame):
                        if kind_of(dt.cls) not in MARKER_CLASSES:
                            continue
                        match = _match(dt, gt_boxes, truth)
                        if match is None:
                            continue
                        p = place(dt, frame)
                        if p is None or p.truncated:
                            continue  # a box cut off by the image border has no centre to compare
                        errs[key].setdefault(dt.cls, []).append(float(np.linalg.norm(p.surface - truth[match][1])))
        finally:
            cam.close()
        if progress:
            progress()

    def med(v: list[float]) -> float | None:
        return round(1000 * statistics.median(v), 2) if v else None

    out = {}
    for key, by_cls in errs.items():
        allv = [e for v in by_cls.values() for e in v]
        movable = [e for c, v in by_cls.items() if kind_of(c) is Kind.GRASPABLE for e in v]
        parts = [e for c, v in by_cls.items() if kind_of(c) is not Kind.GRASPABLE for e in v]
        out[key] = {
            "objects": len(allv),
            "median_mm": med(allv),
            "p90_mm": round(1000 * float(np.percentile(allv, 90)), 2) if allv else None,
            # the paper's AR markers sat on the objects; handles and knobs are reported apart
            "median_mm_movable_objects": med(movable),
            "median_mm_handles_and_knobs": med(parts),
            "median_mm_per_class": {c: med(v) for c, v in sorted(by_cls.items())},
        }
    return out


def _match(det: object, gt_boxes: dict, truth: dict) -> str | None:
    best, name = 0.5, None
    for n, (cls, b) in gt_boxes.items():
        if cls == det.cls:  # type: ignore[attr-defined]
            o = iou(det.box, b)  # type: ignore[attr-defined]
            if o > best:
                best, name = o, n
    return name
