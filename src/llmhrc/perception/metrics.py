"""Detection metrics: COCO-style AP at IoU thresholds (numpy only)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Box = tuple[float, float, float, float]


def iou(a: Box, b: Box) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def average_precision(preds: Sequence[tuple[int, float, Box]], gts: dict[int, list[Box]], thr: float) -> float | None:
    """AP of one class: ``preds`` are (image, score, box); ``gts`` image → boxes. None if no ground truth."""
    n_gt = sum(len(v) for v in gts.values())
    if n_gt == 0:
        return None
    used = {k: np.zeros(len(v), bool) for k, v in gts.items()}
    tp = []
    for img, _, box in sorted(preds, key=lambda p: -p[1]):
        best, best_j = thr, -1
        for j, g in enumerate(gts.get(img, [])):
            o = iou(box, g)
            if o >= best and not used[img][j]:
                best, best_j = o, j
        if best_j >= 0:
            used[img][best_j] = True
        tp.append(best_j >= 0)
    if not tp:
        return 0.0
    tp_a = np.array(tp, float)
    ctp = np.cumsum(tp_a)
    recall = ctp / n_gt
    precision = ctp / np.arange(1, len(tp_a) + 1)
    # precision envelope, sampled at 101 recall points (COCO)
    for i in range(len(precision) - 2, -1, -1):
        precision[i] = max(precision[i], precision[i + 1])
    samples = np.linspace(0, 1, 101)
    idx = np.searchsorted(recall, samples, side="left")
    return float(np.mean([precision[i] if i < len(precision) else 0.0 for i in idx]))


def mean_ap(
    preds: dict[str, list[tuple[int, float, Box]]], gts: dict[str, dict[int, list[Box]]], thresholds: Sequence[float]
) -> tuple[float, dict[str, float]]:
    """mAP over classes (those with ground truth) and thresholds; and AP per class."""
    per_class = {}
    for cls, g in gts.items():
        aps = [average_precision(preds.get(cls, []), g, t) for t in thresholds]
        if aps[0] is not None:
            per_class[cls] = float(np.mean([a for a in aps if a is not None]))
    return (float(np.mean(list(per_class.values()))) if per_class else 0.0), per_class


MAP50 = (0.5,)
MAP50_95 = tuple(np.round(np.arange(0.5, 0.96, 0.05), 2))
