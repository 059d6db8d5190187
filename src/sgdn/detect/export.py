"""Deployment formats: ONNX and TorchScript, with named inputs/outputs and a dynamic batch.

The exported graph is the network alone: input ``images`` float32 ``[B, 3, S, S]`` RGB in
``[0, 1]`` (ImageNet normalisation is inside), outputs ``confidence`` ``[B, 2, S, S]``
logits, ``angle`` ``[B, k, S, S]`` logits and ``width`` ``[B, 1, S, S]`` (pixels / 150), the
fields of :class:`sgdn.model.GraspOutputs`. ``B`` is dynamic; ``S`` is the checkpoint's
``model.input_size``. Decode the outputs as :mod:`sgdn.decoding` does.

ONNX files carry the experiment config (metadata ``sgdn_config``, JSON) so that
:meth:`sgdn.detect.detector.GraspDetector.from_checkpoint` runs them with ONNX Runtime and the
same crop, decoding and gripper base as the checkpoint. :func:`quantize_int8` makes an int8
model by ONNX Runtime's static quantisation (QDQ, per-channel weights) calibrated on images of
a dataset seen through the model's evaluation crop.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from sgdn.detect.onnx_runtime import CONFIG_KEY, INPUT_NAMES, OUTPUT_NAMES, QUANTIZED_KEY
from sgdn.extras import require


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
    """Write ``model`` as ONNX (``images`` -> ``confidence, angle, width``, dynamic batch), one
    self-contained file, atomically: the exporter writes into a hidden folder beside ``path``
    (with its weights as a ``.data`` file there), which is then read back whole.

    ``dynamo=True`` uses ``torch.export`` (the current exporter); ``False`` the TorchScript-based
    legacy exporter.
    """
    require("export", "onnxscript" if dynamo else "onnx")
    onnx = require("export", "onnx")
    from sgdn.io import atomic_write, partial_folder

    path = Path(path)
    wrapped = TupleOutputs(model).eval()
    example = torch.rand(2, 3, input_size, input_size, device=next(model.parameters()).device)
    with partial_folder(path) as folder, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        staged = str(folder / "model.onnx")
        if dynamo:
            torch.onnx.export(
                wrapped, (example,), staged, input_names=INPUT_NAMES,
                output_names=OUTPUT_NAMES, opset_version=opset, dynamo=True,
                dynamic_shapes={"images": {0: torch.export.Dim("batch")}},
            )  # fmt: skip
        else:
            axes = {name: {0: "batch"} for name in INPUT_NAMES + OUTPUT_NAMES}
            torch.onnx.export(
                wrapped, (example,), staged, input_names=INPUT_NAMES,
                output_names=OUTPUT_NAMES, opset_version=opset, dynamic_axes=axes, dynamo=False,
            )  # fmt: skip
        whole = onnx.load(staged)  # the external weights too
        atomic_write(path, lambda f: f.write(whole.SerializeToString()))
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

    onnxruntime = require("export", "onnxruntime")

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


def write_metadata(path: str | Path, metadata: dict[str, str]) -> Path:
    """Add ``metadata`` (string keys and values) to an ONNX file's ``metadata_props``."""
    onnx = require("export", "onnx")

    from sgdn.io import atomic_write

    model = onnx.load(str(path))
    existing = {p.key: p for p in model.metadata_props}
    for key, value in metadata.items():
        entry = existing.get(key) or model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    return atomic_write(path, lambda f: f.write(model.SerializeToString()))


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``metadata_props`` of an ONNX file (without loading its weights into a session)."""
    onnxruntime = require("export", "onnxruntime")

    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return dict(session.get_modelmeta().custom_metadata_map)


FLOAT_HEADS = ("all", "last")  # what of the heads an int8 model keeps float (quantize_int8)


def head_nodes(model, last_conv_only: bool = False) -> list[str]:
    """The names of the ONNX nodes of the three heads: those that lead to the outputs without
    passing the decoder's ``Concat`` (its 304 maps). Empty when no ``Concat`` bounds them.
    ``last_conv_only``: only each head's last convolution and what follows it (the upsampling)."""
    producer = {name: node for node in model.graph.node for name in node.output}
    graph_inputs = {i.name for i in model.graph.input}
    found: set[str] = set()
    stack = [o.name for o in model.graph.output]
    while stack:
        name = stack.pop()
        if name in graph_inputs:
            return []  # reached the image: no decoder boundary
        node = producer.get(name)
        if node is None or node.name in found or node.op_type == "Concat":
            continue
        found.add(node.name)
        if not (last_conv_only and node.op_type == "Conv"):
            stack.extend(node.input)
    return sorted(found)


def quantize_int8(
    source: str | Path,
    out: str | Path,
    calibration,
    num_images: int = 200,
    float_heads: str = "all",
) -> Path:
    """An int8 copy of the float ONNX model ``source`` at ``out``, calibrated on ``calibration``
    (an iterable of float32 ``[1, 3, S, S]`` network inputs, the first ``num_images`` used).

    The backbone and decoder run in int8; ``float_heads="all"`` keeps the three heads
    (:func:`head_nodes`) float: on the demo model the best grasp then agrees with fp32's (5 px,
    10 degrees) on 96.5 % of the test scenes instead of 83.0 %, at the same speed.
    ``"last"`` keeps only each head's last convolution and upsampling float: the paper
    configuration's heavy first head convolutions (304 -> 256 maps at a quarter of the input)
    then run int8 too (320 px, 2 threads: 131 against 198 ms), agreement 95.0 % on the demo
    model (README "Precision on the CPU").

    Activations are uint8 and weights int8 (U8S8), the pairing ONNX Runtime's x86 kernels fuse
    into ``QLinearConv``: with int8 activations (S8S8) most convolutions stayed float between
    ``DequantizeLinear`` nodes (``cpu_small`` at 320 px, 2 threads: 77.7 ms against 36.0 ms)."""
    import tempfile

    onnx = require("export", "onnx")
    require("export", "onnxruntime")
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.batches = iter(calibration)
            self.count = 0

        def get_next(self):
            if self.count >= num_images:
                return None
            batch = next(self.batches, None)
            if batch is None:
                return None
            self.count += 1
            return {INPUT_NAMES[0]: np.ascontiguousarray(batch, np.float32)}

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # beside out, not in /tmp: the final rename must not cross filesystems
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as tmp:
        prepared = Path(tmp) / "prepared.onnx"
        quant_pre_process(str(source), str(prepared))
        partial = Path(tmp) / "int8.onnx"
        quantize_static(
            str(prepared), str(partial), Reader(), quant_format=QuantFormat.QDQ,
            per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
            nodes_to_exclude=head_nodes(onnx.load(str(prepared)), float_heads == "last"),
        )  # fmt: skip
        metadata = read_metadata(source)
        write_metadata(partial, {**metadata, QUANTIZED_KEY: "int8"})
        partial.replace(out)
    return out


def calibration_inputs(cfg, model, dataset, count: int = 200, seed: int = 0):
    """Up to ``count`` network inputs ``float32 [1, 3, S, S]`` of ``dataset``'s images (a seeded
    sample), through the model's evaluation crop, as the detector will feed them."""
    from sgdn.detect.detector import GraspDetector

    detector = GraspDetector.from_config(cfg, model, device="cpu", dtype="fp32")
    order = np.random.default_rng(seed).permutation(len(dataset))[:count]
    for index in order:
        batch, _ = detector.preprocess([dataset[int(index)].image])
        yield batch.numpy()


def export_checkpoint(
    checkpoint: str | Path,
    fmt: str,
    out: str | Path,
    opset: int = 18,
    dynamo: bool = True,
    check: bool = True,
    quantize: str | None = None,
    calibration=None,
    num_calibration: int = 200,
    float_heads: str = "all",
) -> dict:
    """Export a checkpoint (``fmt`` ``"onnx"`` or ``"torchscript"``) with its config in the ONNX
    metadata; ``quantize="int8"`` quantises the ONNX model on ``num_calibration`` images of the
    dataset ``calibration``, with ``float_heads`` (:data:`FLOAT_HEADS`) of the heads kept float.
    Returns what was written and checked."""
    import json

    from sgdn.checkpoint import load_model
    from sgdn.config import config_to_dict
    from sgdn.io import check_writable, current_umask, partial_folder

    if quantize not in (None, "int8"):
        raise ValueError(f"--quantize must be int8, got {quantize!r}")
    if quantize and (fmt != "onnx" or calibration is None):
        raise ValueError("--quantize int8 needs --format onnx and --calibration SPEC (its images)")
    if float_heads not in FLOAT_HEADS:
        raise ValueError(
            f"--float-heads must be one of {', '.join(FLOAT_HEADS)}, got {float_heads!r}"
        )
    check_opset(opset, dynamo and fmt == "onnx")
    check_writable(out)  # before the export, not after it
    model, cfg = load_model(checkpoint, device="cpu")
    size = cfg.model.input_size
    report = {"path": str(out), "format": fmt, "input_size": size, "dtype": quantize or "fp32"}
    if fmt == "torchscript":
        export_torchscript(model, size, out)
        return report
    with partial_folder(out) as folder:  # the target is replaced only by a finished file
        float_path = folder / "fp32.onnx"
        export_onnx(model, size, float_path, opset=opset, dynamo=dynamo)
        write_metadata(float_path, {CONFIG_KEY: json.dumps(config_to_dict(cfg))})
        if check:
            report["max_abs_difference_fp32"] = check_onnx(float_path, model, size)
        finished = float_path
        if quantize:
            inputs = calibration_inputs(cfg, model, calibration, num_calibration)
            finished = quantize_int8(float_path, folder / "int8.onnx", inputs, num_calibration,
                                     float_heads)  # fmt: skip
            report["calibration_images"] = min(num_calibration, len(calibration))
            report["float_heads"] = float_heads
        os.chmod(finished, 0o666 & ~current_umask())
        os.replace(finished, out)
    return report


ONNX_OPSETS = {True: (18, 23), False: (11, 20)}
"""The opsets each ONNX exporter writes, ``{dynamo: (lowest, highest)}``: ``torch.export``'s
from 18 (lower ones it writes as 18 after a failed conversion), the legacy exporter's up to 20
(11: the first with the decoder's bilinear upsampling)."""


def check_opset(opset: int, dynamo: bool) -> None:
    """Refuse, before any work, an opset the chosen exporter cannot write."""
    low, high = ONNX_OPSETS[dynamo]
    if not low <= opset <= high:
        exporter = "the default exporter" if dynamo else "--legacy-onnx"
        other = " (--legacy-onnx writes 11 to 20)" if dynamo and opset < low else ""
        raise ValueError(f"--opset {opset}: {exporter} writes opsets {low} to {high}{other}")
