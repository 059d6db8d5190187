"""The detector's network stage: the model in its precision and memory format, compiled when
asked, averaged over test-time copies (:mod:`sgdn.detect.tta`).

``dtype`` (:data:`sgdn.config.DTYPES`; ``"auto"``: bf16 where the hardware computes it
natively, else fp32): on a CPU bf16 runs bf16 weights in channels-last (oneDNN's fast path), on
a GPU autocast; an ONNX model (:class:`~sgdn.detect.onnx_runtime.OnnxNetwork`) runs in the
precision of its file (fp32 or int8). ``channels_last`` sets the memory format (default: with
bf16 weights). ``compile`` runs the network through ``torch.compile`` (inductor): faster per
call, but the first call compiles for minutes on a CPU, so it pays off only in a long-running
process (``sgdn serve --compile``), never in a one-shot command.
"""

from __future__ import annotations

from typing import Any

import torch

from sgdn.detect.onnx_runtime import OnnxNetwork
from sgdn.detect.tta import averaged_network
from sgdn.runtime import PRECISIONS, autocast, resolve_dtype


class NetworkStage:
    """``model`` (float ``[B, 3, S, S]`` RGB in ``[0, 1]`` -> ``GraspOutputs``) as the detector
    runs it on ``device``; calling it gives the (averaged) outputs of a batch."""

    def __init__(
        self,
        model: torch.nn.Module,
        device: torch.device,
        dtype: str = "auto",
        tta: str = "none",
        channels_last: bool | None = None,
        compile: bool = False,
    ):
        self._averaged = averaged_network(self._forward, tta)  # refuses an unknown mode
        self.tta = tta
        self.device = device
        self.model = model.to(device).eval()
        self.backend = "onnxruntime" if isinstance(model, OnnxNetwork) else "torch"
        self.dtype = self._check_dtype(dtype)
        self._weights_dtype = None
        if self.backend == "torch" and device.type == "cpu" and self.dtype != "fp32":
            self._weights_dtype = PRECISIONS[self.dtype]
            self.model = self.model.to(self._weights_dtype)
        if channels_last is None:
            channels_last = self._weights_dtype is not None
        self.channels_last = bool(channels_last) and self.backend == "torch"
        if self.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.compiled = bool(compile) and self.backend == "torch"
        if self.compiled:  # inductor: compiles on the first call (a minute or more on a CPU)
            self.model = torch.compile(self.model)

    def _check_dtype(self, dtype: str) -> str:
        """The precision to run: ``dtype`` resolved (``"auto"``), checked against the backend."""
        if self.backend == "onnxruntime":  # the file decides: fp32, or int8 when quantised
            stored = self.model.dtype
            if dtype not in ("auto", stored):
                raise ValueError(
                    f"{self.model.path} is a {stored} ONNX model; it cannot run {dtype}"
                )
            return stored
        dtype = resolve_dtype(dtype, self.device)
        if dtype == "int8":
            raise ValueError(
                "int8 runs a quantised ONNX model: sgdn export --checkpoint CKPT --format onnx "
                "--quantize int8 --calibration SPEC --out model.onnx, then use model.onnx as the "
                "checkpoint"
            )
        return dtype

    @torch.inference_mode()
    def __call__(self, batch: torch.Tensor) -> Any:
        """The model's ``GraspOutputs`` for an input batch, averaged over :attr:`tta`'s copies;
        fp32 whatever precision the network ran in (one pass or several alike)."""
        outputs = self._averaged(batch)
        return type(outputs)(*(field.float() for field in outputs))

    def _forward(self, batch: torch.Tensor) -> Any:
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        if self._weights_dtype is not None:
            return self.model(batch.to(self._weights_dtype))
        if self.backend == "onnxruntime":
            return self.model(batch)
        with autocast(self.device, PRECISIONS[self.dtype]):
            return self.model(batch)
