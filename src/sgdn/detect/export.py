"""Deployment formats: ONNX and TorchScript, with named inputs/outputs and a dynamic batch.

The exported graph is the network alone: input ``images`` float32 ``[B, 3, S, S]`` RGB in
``[0, 1]`` (ImageNet normalisation is inside), outputs ``confidence`` ``[B, 2, S, S]``
logits, ``angle`` ``[B, k, S, S]`` logits and ``width`` ``[B, 1, S, S]`` (pixels / 150), the
fields of :class:`sgdn.model.GraspOutputs`. ``B`` is dynamic; ``S`` is the checkpoint's
``model.input_size``. Decode the outputs as :mod:`sgdn.decoding` does.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch
from torch import nn

INPUT_NAMES = ["images"]
OUTPUT_NAMES = ["confidence", "angle", "width"]


class TupleOutputs(nn.Module):
    """The model with its named outputs as a plain ``(confidence, angle, width)`` tuple, the
    form exporters take."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        outputs = self.model(images)
        return outputs.confidence, outputs.angle, outputs.width


def export_onnx(
    model: nn.Module, input_size: int, path: str | Path, opset: int = 18, dynamo: bool = True
) -> Path:
    """Write ``model`` as ONNX (``images`` -> ``confidence, angle, width``, dynamic batch).

    ``dynamo=True`` uses ``torch.export`` (the current exporter); ``False`` the TorchScript-based
    legacy exporter.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    wrapped = TupleOutputs(model).eval()
    example = torch.rand(2, 3, input_size, input_size, device=next(model.parameters()).device)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if dynamo:
            torch.onnx.export(
                wrapped, (example,), str(path), input_names=INPUT_NAMES,
                output_names=OUTPUT_NAMES, opset_version=opset, dynamo=True,
                dynamic_shapes={"images": {0: torch.export.Dim("batch")}},
            )  # fmt: skip
        else:
            axes = {name: {0: "batch"} for name in INPUT_NAMES + OUTPUT_NAMES}
            torch.onnx.export(
                wrapped, (example,), str(path), input_names=INPUT_NAMES,
                output_names=OUTPUT_NAMES, opset_version=opset, dynamic_axes=axes, dynamo=False,
            )  # fmt: skip
    wrapped.eval()
    return path


def export_torchscript(model: nn.Module, input_size: int, path: str | Path) -> Path:
    """Write ``model`` as a traced TorchScript module returning ``(confidence, angle, width)``.

    Load with ``torch.jit.load(path)``; any batch size works (the graph has no batch constant).
    """
    from sgdn.io import atomic_write

    wrapped = TupleOutputs(model).eval()
    example = torch.rand(2, 3, input_size, input_size, device=next(model.parameters()).device)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(wrapped, example)
        return atomic_write(path, lambda f: torch.jit.save(traced, f))


def check_onnx(path, model, input_size: int, atol: float = 1e-4) -> float:
    """Run the ONNX file with onnxruntime at batch 3 and return the max abs difference to
    PyTorch; raises ``ValueError`` above ``atol``."""
    import numpy as np
    import onnxruntime

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    images = torch.rand(3, 3, input_size, input_size)
    with torch.no_grad():
        reference = model.cpu().eval()(images)
    outputs = session.run(None, {"images": images.numpy()})
    diff = max(
        float(np.abs(out - ref.numpy()).max())
        for out, ref in zip(
            outputs, (reference.confidence, reference.angle, reference.width), strict=True
        )
    )
    if diff > atol:
        raise ValueError(f"{path}: onnxruntime differs from PyTorch by {diff:.3g} (> {atol})")
    return diff
