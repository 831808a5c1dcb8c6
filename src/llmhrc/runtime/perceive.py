"""Perception on a robot: a head scan, detection and placement per frame, Algorithm 1 labels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from llmhrc.core import Scene
from llmhrc.perception.detection import Detector
from llmhrc.perception.pipeline import LabelTracker, Percept, perceive_frame, to_scene
from llmhrc.robot.base import CameraFrame

# where a head scan looks, relative to the robot: along the table front, a little above its top
SCAN_OFFSETS = (1.1, 0.55, 0.0, -0.55, -1.1)
SCAN_DISTANCE = 1.0
SCAN_HEIGHT = 0.82


@dataclass
class ScanResult:
    labelled: dict[str, Percept]
    frames: list[CameraFrame]
    detections_per_frame: list[list[Percept]]

    @property
    def scene(self) -> Scene:
        return to_scene(self.labelled)


def scan_scene(
    robot: object, detector: Detector, tracker: LabelTracker | None = None, offsets: tuple[float, ...] = SCAN_OFFSETS
) -> ScanResult:
    """Sweep the head along the table, perceive each frame, then label left to right (Algorithm 1)."""
    tracker = tracker or LabelTracker()
    needs_seg = detector.name == "segmentation"
    frames, per = [], []
    x, y, yaw = robot.base_pose()  # type: ignore[attr-defined]
    fwd, left = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    for off in offsets:
        p = np.array([x, y]) + fwd * SCAN_DISTANCE + left * off
        robot.look_at((float(p[0]), float(p[1]), SCAN_HEIGHT))  # type: ignore[attr-defined]
        frame = robot.camera_frame(segmentation=needs_seg)  # type: ignore[attr-defined]
        ps = perceive_frame(detector, frame)
        tracker.update(ps, robot.base_pose())  # type: ignore[attr-defined]
        frames.append(frame)
        per.append(ps)
    labelled = tracker.relabel(robot.base_pose())  # type: ignore[attr-defined]
    return ScanResult(labelled, frames, per)


def annotate(result: ScanResult) -> np.ndarray:
    """The scan's frames side by side (2 rows) with boxes and Algorithm 1 labels drawn."""
    from PIL import Image, ImageDraw

    label_of = {id(p): n for n, p in result.labelled.items()}
    tiles = []
    for frame, ps in zip(result.frames, result.detections_per_frame):
        im = Image.fromarray(frame.rgb)
        d = ImageDraw.Draw(im)
        for p in ps:
            name = label_of.get(id(p), p.cls)
            d.rectangle(p.box, outline=(255, 40, 40), width=2)
            d.text((p.box[0] + 2, max(0, p.box[1] - 11)), f"{name} {p.score:.2f}", fill=(255, 255, 0))
        tiles.append(np.asarray(im))
    while len(tiles) % 2:
        tiles.append(np.zeros_like(tiles[0]))
    half = len(tiles) // 2
    return np.concatenate([np.concatenate(tiles[:half], 1), np.concatenate(tiles[half:], 1)], 0)
