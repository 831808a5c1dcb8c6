"""A trainable ultralytics checkpoint rebuilt from a shipped ONNX detector (the ``train-vision`` extra).

A run keeps only its ONNX export, whose convolutions have their batch norms folded in. To
fine-tune from it, a yolov8n is built from its config with the ONNX model's classes, each fused
weight and bias is loaded, and each batch norm is unfolded again so that the network computes
exactly what the ONNX model computes while its statistics stay those the layers really see:
on a few training images, a convolution's output ``W x`` has per-channel mean ``m`` and
deviation ``s``; the norm gets ``running_mean = m``, ``running_var = s² - eps``, ``weight = s``
and ``bias = b + m``, so ``bn(W x) = W x + b``. (Folding into a norm of unit statistics would be
exact too, but a norm in training mode normalises by the batch and would undo the weights' scale
in the first step.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from llmhrc.perception.detection import WeightsError

STAT_IMAGES = 48  # training images the unfolded norms' statistics are measured on


def onnx_initializers(path: Path) -> tuple[dict[str, np.ndarray], list[str], int]:
    """The ONNX model's weights by name, its class names and its input size."""
    import onnx
    from onnx import numpy_helper

    try:
        model = onnx.load(str(path))
    except Exception as e:  # onnx raises its own decode errors
        raise WeightsError(f"cannot read {path} as an ONNX model: {e}") from e
    weights = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    meta = {p.key: p.value for p in model.metadata_props}
    try:
        names = ast.literal_eval(meta["names"])
    except (KeyError, ValueError, SyntaxError) as e:
        raise WeightsError(f"{path} has no class names in its metadata: is it an ultralytics export?") from e
    dims = model.graph.input[0].type.tensor_type.shape.dim
    return weights, [names[i] for i in sorted(names)], int(dims[2].dim_value or 320)


def letterboxed(images: list[Path], imgsz: int):
    """A float batch (N, 3, imgsz, imgsz) of image files, letterboxed as the detector does."""
    import torch
    from PIL import Image

    from llmhrc.perception.detectors.yolo import letterbox

    batch = [letterbox(np.asarray(Image.open(p).convert("RGB")), imgsz)[0] for p in images]
    return torch.from_numpy(np.stack(batch)).permute(0, 3, 1, 2).float() / 255.0


def model_from_onnx(path: Path, images: list[Path], config: str = "yolov8n.yaml"):
    """An ultralytics ``DetectionModel`` computing what the ONNX model at ``path`` computes."""
    import torch
    from torch import nn
    from ultralytics.nn.modules import Conv
    from ultralytics.nn.tasks import DetectionModel

    weights, classes, imgsz = onnx_initializers(path)
    model = DetectionModel(config, nc=len(classes), verbose=False)
    model.names = dict(enumerate(classes))
    convs: dict[str, tuple[nn.Conv2d, nn.BatchNorm2d | None]] = {}
    inner: set[int] = set()
    for name, mod in model.named_modules():
        if isinstance(mod, Conv):
            convs[f"{name}.conv"] = (mod.conv, mod.bn)
            inner.add(id(mod.conv))
        elif isinstance(mod, nn.Conv2d) and id(mod) not in inner and not name.endswith(".dfl.conv"):
            convs[name] = (mod, None)  # the head's last layers; the DFL's fixed conv is left as built
    missing = [n for n in convs if f"{n}.weight" not in weights]
    if missing:
        raise WeightsError(f"{path} does not fit {config}: no weights for {', '.join(missing[:4])} …")
    biases: dict[str, torch.Tensor] = {}
    with torch.no_grad():
        for n, (conv, bn) in convs.items():
            w = torch.from_numpy(weights[f"{n}.weight"].copy())
            if w.shape != conv.weight.shape:
                raise WeightsError(f"{path}: {n} has shape {tuple(w.shape)}, {config} wants {tuple(conv.weight.shape)}")
            conv.weight.copy_(w)
            b = torch.from_numpy(weights[f"{n}.bias"].copy()) if f"{n}.bias" in weights else torch.zeros(w.shape[0])
            if bn is None:
                if conv.bias is not None:
                    conv.bias.copy_(b)
                continue
            biases[n] = b
            bn.weight.fill_(1.0)
            bn.bias.copy_(b)
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)
    _unfold_norms(model, convs, biases, letterboxed(images[:STAT_IMAGES], imgsz))
    return model, imgsz


def _unfold_norms(model, convs, biases, batch) -> None:
    import torch

    stats: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
    hooks = []
    for n, (conv, bn) in convs.items():
        if bn is None:
            continue

        def keep(_m, _inp, out, n=n):
            stats[n] = (out.mean(dim=(0, 2, 3)), out.var(dim=(0, 2, 3), unbiased=False))

        hooks.append(conv.register_forward_hook(keep))
    model.eval()
    with torch.no_grad():
        model(batch)
    for h in hooks:
        h.remove()
    with torch.no_grad():
        for n, (mean, var) in stats.items():
            bn = convs[n][1]
            var = var.clamp(min=10 * bn.eps)
            bn.running_mean.copy_(mean)
            bn.running_var.copy_(var - bn.eps)
            bn.weight.copy_(var.sqrt())
            bn.bias.copy_(biases[n] + mean)


def save_checkpoint(model, dest: Path) -> Path:
    """Write ``model`` as an ultralytics checkpoint that ``YOLO(dest).train`` fine-tunes."""
    import torch

    dest.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"model": model, "epoch": -1, "train_args": {}, "date": None, "version": None}, dest)
    return dest
