"""YOLO (v8-style head) exported to ONNX, run with onnxruntime: no torch at run time."""

from __future__ import annotations

import ast
import copy
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from llmhrc.core.camera import CameraFrame
from llmhrc.core.catalog import all_classes
from llmhrc.perception.detection import Detection, Detector, WeightsError
from llmhrc.perception.geometry import project


def _nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> list[int]:
    order = np.argsort(-scores)
    keep: list[int] = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        w = np.clip(np.minimum(boxes[i, 2], boxes[rest, 2]) - np.maximum(boxes[i, 0], boxes[rest, 0]), 0, None)
        h = np.clip(np.minimum(boxes[i, 3], boxes[rest, 3]) - np.maximum(boxes[i, 1], boxes[rest, 1]), 0, None)
        inter = w * h
        order = rest[inter / (area[i] + area[rest] - inter + 1e-9) <= iou]
    return keep


def _merge(dets: list[Detection], iou: float, inside: float = 0.8) -> list[Detection]:
    """Class-wise NMS over detections from several crops; a box mostly inside a better one goes too."""
    out: list[Detection] = []
    for d in sorted(dets, key=lambda d: -d.score):
        b = np.asarray(d.box)
        area = max(float((b[2] - b[0]) * (b[3] - b[1])), 1e-9)
        keep = True
        for k in out:
            if k.cls != d.cls:
                continue
            o = np.asarray(k.box)
            iw = max(0.0, min(b[2], o[2]) - max(b[0], o[0]))
            ih = max(0.0, min(b[3], o[3]) - max(b[1], o[1]))
            inter = iw * ih
            other = float((o[2] - o[0]) * (o[3] - o[1]))
            if inter / (area + other - inter + 1e-9) > iou or inter / min(area, other + 1e-9) > inside:
                keep = False
                break
        if keep:
            out.append(d)
    return out


def letterbox(rgb: np.ndarray, imgsz: int) -> tuple[np.ndarray, float, tuple[int, int]]:
    """``rgb`` scaled to fit an ``imgsz`` square, padded grey as YOLO was trained: (image, scale, pad)."""
    from PIL import Image

    h, w = rgb.shape[:2]
    s = imgsz / max(h, w)
    nw, nh = round(w * s), round(h * s)
    img = np.asarray(Image.fromarray(rgb).resize((nw, nh), Image.BILINEAR))
    canvas = np.full((imgsz, imgsz, 3), 114, np.uint8)
    px, py = (imgsz - nw) // 2, (imgsz - nh) // 2
    canvas[py : py + nh, px : px + nw] = img
    return canvas, s, (px, py)


def tile_origins(w: int, h: int) -> list[tuple[int, int]]:
    """Top-left corners of the 3 x 3 half-size crops of a ``w`` x ``h`` frame, overlapping by half."""
    th, tw = h // 2, w // 2
    return [(x0, y0) for y0 in (0, th // 2, th) for x0 in (0, tw // 2, tw)]


class YoloOnnxDetector(Detector):
    """A YOLO model in ONNX format.

    Args:
        weights: the ``.onnx`` file (``LLMHRC_YOLO_WEIGHTS`` or the shipped kitchen model).
        conf: minimum class score.
        iou: non-maximum suppression overlap, per class.
        threads: onnxruntime intra-op threads.
        tiles: also run on 3 × 3 overlapping half-size crops of the frame and merge: objects far
            across the table (a plate 1.5 m to the side is ~40 × 13 px) are seen at twice the
            model's resolution. Ten inferences a frame instead of one.
    """

    name = "yolo"

    def __init__(
        self, weights: Path, conf: float = 0.35, iou: float = 0.5, threads: int | None = None, tiles: bool = False
    ) -> None:
        import onnxruntime as ort

        self.weights = Path(weights)
        if not self.weights.is_file():
            raise WeightsError(
                f"YOLO weights {self.weights} not found: train them with `llmhrc perception train`, "
                "point LLMHRC_YOLO_WEIGHTS at an ONNX file, or use --detector segmentation in simulation"
            )
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads or min(2, os.cpu_count() or 1)
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.weights), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise WeightsError(f"cannot load YOLO weights {self.weights}: {e}. Is it an ONNX export?") from e
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        shape = inp.shape
        self.imgsz = int(shape[2]) if isinstance(shape[2], int) else 320
        meta = self.session.get_modelmeta().custom_metadata_map
        try:
            names = ast.literal_eval(meta["names"])  # a dict literal written by the exporter
            self.classes = [names[i] for i in sorted(names)]
        except (KeyError, ValueError, SyntaxError):
            self.classes = all_classes()
        self.conf, self.iou = conf, iou
        self.tiles = tiles
        self.tile_at: tuple[np.ndarray, ...] = ()  # without ``tiles``: tile only where these points are

    def for_rescan(self, where: Sequence[np.ndarray] = ()) -> YoloOnnxDetector:
        """The whole frame, and of the tiles only those that take in ``where`` (world points): the
        tiles find far, small objects, which the first scan did, and a rescan that misses one keeps
        it where it was; what the sub-task works on is still seen at the tiles' resolution."""
        if not self.tiles:
            return self
        out = copy.copy(self)  # the same onnxruntime session
        out.tiles, out.tile_at = False, tuple(np.asarray(p, float)[:3] for p in where)
        return out

    def detect_rgb(self, rgb: np.ndarray, tiles: Sequence[tuple[int, int]] | None = None) -> list[Detection]:
        """Detections in ``rgb``: the whole frame, and the crops at ``tiles`` (their top-left corners
        among ``tile_origins``; None: all of them, if the detector tiles)."""
        dets = self._detect_once(rgb)
        h, w = rgb.shape[:2]
        if tiles is None:
            tiles = tile_origins(w, h) if self.tiles else ()
        if not tiles:
            return dets
        th, tw = h // 2, w // 2
        for x0, y0 in tiles:
            for d in self._detect_once(rgb[y0 : y0 + th, x0 : x0 + tw]):
                x1, y1, x2, y2 = d.box
                # a box cut by an inner edge of the crop is part of something the frame sees whole
                cut = (x1 <= 1 and x0 > 0) or (y1 <= 1 and y0 > 0)
                cut |= (x2 >= tw - 1 and x0 + tw < w) or (y2 >= th - 1 and y0 + th < h)
                if not cut:
                    dets.append(Detection(d.cls, (x1 + x0, y1 + y0, x2 + x0, y2 + y0), d.score))
        return _merge(dets, self.iou)

    def _tiles_at(self, frame: CameraFrame) -> list[tuple[int, int]]:
        """The tiles whose middle half takes in one of ``tile_at`` as ``frame`` sees it (a point near
        a crop's edge is in the middle of its neighbour: the crops overlap by half)."""
        h, w = frame.rgb.shape[:2]
        th, tw = h // 2, w // 2
        origins = tile_origins(w, h)
        out: list[tuple[int, int]] = []
        for u, v, z in zip(*project(np.array(self.tile_at), frame.K, frame.T_cw)):
            if z <= 0.05 or not (0 <= u < w and 0 <= v < h):
                continue  # behind the camera, or out of the frame
            best = min(origins, key=lambda o: (u - o[0] - tw / 2) ** 2 + (v - o[1] - th / 2) ** 2)
            if best not in out:
                out.append(best)
        return out

    def _detect_once(self, rgb: np.ndarray) -> list[Detection]:
        img, s, (px, py) = letterbox(rgb, self.imgsz)
        x = (img.astype(np.float32) / 255.0).transpose(2, 0, 1)[None]
        out = self.session.run(None, {self.input_name: x})[0][0]  # (4 + nc, N)
        boxes_c, scores_all = out[:4].T, out[4:].T
        cls = scores_all.argmax(1)
        score = scores_all[np.arange(len(cls)), cls]
        keep = score >= self.conf
        boxes_c, cls, score = boxes_c[keep], cls[keep], score[keep]
        if not len(score):
            return []
        xyxy = np.column_stack(
            [
                boxes_c[:, 0] - boxes_c[:, 2] / 2,
                boxes_c[:, 1] - boxes_c[:, 3] / 2,
                boxes_c[:, 0] + boxes_c[:, 2] / 2,
                boxes_c[:, 1] + boxes_c[:, 3] / 2,
            ]
        )
        h, w = rgb.shape[:2]
        dets = []
        for c in np.unique(cls):
            idx = np.nonzero(cls == c)[0]
            for i in (idx[j] for j in _nms(xyxy[idx], score[idx], self.iou)):
                b = (xyxy[i] - [px, py, px, py]) / s
                b = np.clip(b, 0, [w, h, w, h])
                dets.append(Detection(self.classes[int(c)], tuple(float(v) for v in b), float(score[i])))  # type: ignore[arg-type]
        return sorted(dets, key=lambda d: -d.score)

    def detect(self, frame: CameraFrame) -> list[Detection]:
        return self.detect_rgb(frame.rgb, None if self.tiles or not self.tile_at else self._tiles_at(frame))
