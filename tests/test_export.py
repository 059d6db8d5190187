"""ONNX (checked with onnxruntime) and TorchScript export of a tiny random-weight model."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn.checkpoint import load_model
from sgdn.cli import main
from sgdn.detect.export import export_onnx

SIZE = 64


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", 12, seed=1, size=SIZE)


def reference(checkpoint, images):
    model, _ = load_model(checkpoint)
    with torch.no_grad():
        out = model(images)
    return out.confidence.numpy(), out.angle.numpy(), out.width.numpy()


def test_onnx_named_dynamic_batch_matches_pytorch(checkpoint, tmp_path):
    import onnxruntime

    out = tmp_path / "model.onnx"
    assert (
        main(["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(out)])
        == 0
    )
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["images"]
    assert [o.name for o in session.get_outputs()] == ["confidence", "angle", "width"]
    for batch in (1, 5):
        images = torch.rand(batch, 3, SIZE, SIZE)
        got = session.run(None, {"images": images.numpy()})
        for g, r in zip(got, reference(checkpoint, images), strict=True):
            assert g.shape == r.shape and g.shape[0] == batch
            np.testing.assert_allclose(g, r, atol=1e-4)


def test_legacy_onnx_exporter(checkpoint, tmp_path):
    import onnxruntime

    model, _ = load_model(checkpoint)
    path = export_onnx(model, SIZE, tmp_path / "legacy.onnx", dynamo=False)
    images = torch.rand(4, 3, SIZE, SIZE)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (confidence, *_) = session.run(None, {"images": images.numpy()})
    np.testing.assert_allclose(confidence, reference(checkpoint, images)[0], atol=1e-4)


@pytest.mark.filterwarnings("ignore::FutureWarning")  # torch.jit is deprecated, still supported
def test_torchscript_matches_pytorch_at_another_batch(checkpoint, tmp_path):
    out = tmp_path / "model.ts.pt"
    assert (
        main(
            [
                "export",
                "--checkpoint",
                str(checkpoint),
                "--format",
                "torchscript",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    scripted = torch.jit.load(str(out))
    images = torch.rand(3, 3, SIZE, SIZE)
    with torch.no_grad():
        got = scripted(images)
    for g, r in zip(got, reference(checkpoint, images), strict=True):
        np.testing.assert_allclose(g.numpy(), r, atol=1e-5)
