"""PyPI's torchvision beside the CPU torch build: a pure-torch NMS for its missing C++ operator.

torchvision fails to import there (``operator torchvision::nms does not exist``); ultralytics (the
detector's training) and transformers (the planner's) both import it. Only training needs this.
"""

from __future__ import annotations


def register_torch_nms() -> None:
    """Define ``torchvision::nms`` in pure torch when torchvision's C++ ops are missing."""
    import torch

    try:
        torch.ops.torchvision.nms  # noqa: B018 - raises if the operator does not exist
        return
    except (AttributeError, RuntimeError):
        pass
    lib = torch.library.Library("torchvision", "DEF")
    # torchvision registers fake kernels for these two unconditionally at import
    lib.define("nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    lib.define("qnms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")

    def nms(dets: torch.Tensor, scores: torch.Tensor, iou_threshold: float) -> torch.Tensor:
        order = scores.argsort(descending=True)
        x1, y1, x2, y2 = dets.unbind(1)
        area = (x2 - x1).clamp(min=0) * (y2 - y1).clamp(min=0)
        keep = []
        while order.numel() > 0:
            i = order[0]
            keep.append(i)
            if order.numel() == 1:
                break
            rest = order[1:]
            w = (torch.minimum(x2[i], x2[rest]) - torch.maximum(x1[i], x1[rest])).clamp(min=0)
            h = (torch.minimum(y2[i], y2[rest]) - torch.maximum(y1[i], y1[rest])).clamp(min=0)
            inter = w * h
            iou = inter / (area[i] + area[rest] - inter + 1e-9)
            order = rest[iou <= iou_threshold]
        return torch.stack(keep) if keep else torch.zeros(0, dtype=torch.long)

    lib.impl("nms", nms, "CPU")
    register_torch_nms._lib = lib  # type: ignore[attr-defined]  # keep the library alive
    import torchvision.extension

    # torchvision.ops.nms checks for its C++ ops first; ours now stands in for the one YOLO uses
    torchvision.extension._has_ops = lambda: True
