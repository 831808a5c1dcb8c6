"""Fine-tuning starts from the shipped ONNX detector: the rebuilt ultralytics model computes what
the ONNX model computes (needs the train-vision extra, which `make test` installs)."""

from pathlib import Path

import numpy as np
import pytest

from llmhrc.perception.detection import WeightsError
from llmhrc.perception.detectors import DEFAULT_WEIGHTS


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> list[Path]:
    from PIL import Image

    from llmhrc.robot.sim import dataset

    root = tmp_path_factory.mktemp("images")
    out = []
    for name, rgb, _boxes, _meta in dataset.samples("train", 6):
        out.append(root / f"{name}.jpg")
        Image.fromarray(rgb).save(out[-1], quality=92)
    return out


def test_the_model_rebuilt_from_the_shipped_onnx_gives_the_same_detections(images):
    pytest.importorskip("ultralytics")
    import onnxruntime as ort
    import torch

    from llmhrc.core.paths import data_home
    from llmhrc.perception.onnx_import import letterboxed, model_from_onnx
    from llmhrc.perception.training import offline_environment
    from llmhrc.torch_compat import register_torch_nms

    offline_environment(data_home() / "ultralytics")
    register_torch_nms()
    model, imgsz = model_from_onnx(DEFAULT_WEIGHTS, images[:4])
    assert imgsz == 320 and len(model.names) == 14
    x = letterboxed(images[4:], imgsz)
    model.eval()
    with torch.no_grad():
        ours = model(x)[0].numpy()
    session = ort.InferenceSession(str(DEFAULT_WEIGHTS), providers=["CPUExecutionProvider"])
    theirs = np.concatenate([session.run(None, {"images": x[i : i + 1].numpy()})[0] for i in range(len(x))])
    assert ours.shape == theirs.shape == (2, 18, 2100)
    assert np.abs(ours[:, :4] - theirs[:, :4]).max() < 0.05  # box coordinates, in pixels
    assert np.abs(ours[:, 4:] - theirs[:, 4:]).max() < 1e-4  # class scores
    # the norms are unfolded with the statistics the layers see, not left at one and zero
    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    spread = np.concatenate([(m.running_var + m.eps).sqrt().numpy() for m in bns])
    assert np.abs(spread - 1.0).max() > 0.3
    assert all(torch.allclose(m.weight, (m.running_var + m.eps).sqrt()) for m in bns)


def test_a_file_that_is_not_an_onnx_model_is_refused_with_the_reason(tmp_path, images):
    pytest.importorskip("ultralytics")
    from llmhrc.perception.onnx_import import model_from_onnx

    bad = tmp_path / "model.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(WeightsError, match=r"cannot read .* as an ONNX model"):
        model_from_onnx(bad, images)
