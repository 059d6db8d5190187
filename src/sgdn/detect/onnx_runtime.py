"""An exported SGDN run by ONNX Runtime with the PyTorch network's interface.

The file is one written by :func:`sgdn.detect.export.export_onnx`: input ``images`` float32
``[B, 3, S, S]``, outputs ``confidence``, ``angle``, ``width``, and the metadata
:data:`CONFIG_KEY` (the experiment config, JSON) and, for an int8 model, :data:`QUANTIZED_KEY`.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from sgdn.extras import require

INPUT_NAMES = ["images"]
OUTPUT_NAMES = ["confidence", "angle", "width"]
CONFIG_KEY = "sgdn_config"  # ONNX metadata: the experiment config as JSON
QUANTIZED_KEY = "sgdn_quantized"  # ONNX metadata: "int8" for a quantised model


class OnnxNetwork(nn.Module):
    """An exported SGDN run by ONNX Runtime on the CPU, with the PyTorch network's interface:
    ``forward(images [B, 3, S, S]) -> GraspOutputs`` (float32 tensors)."""

    def __init__(self, path: str | Path, threads: int | None = None) -> None:
        super().__init__()
        onnxruntime = require("export", "onnxruntime")

        options = onnxruntime.SessionOptions()
        if threads:
            options.intra_op_num_threads = int(threads)
        self.path = Path(path)
        with open(self.path, "rb"):  # unreadable: the OSError names the file
            pass
        try:
            self.session = onnxruntime.InferenceSession(
                str(self.path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as error:  # ONNX Runtime's own errors derive from Exception alone
            raise ValueError(
                f"{self.path}: not an ONNX model ONNX Runtime can load ({_first_line(error)}); "
                "give a file written by sgdn export, or a .pt checkpoint"
            ) from None
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)

    def forward(self, images: torch.Tensor):
        from sgdn.model import GraspOutputs

        feed = {INPUT_NAMES[0]: images.detach().float().cpu().contiguous().numpy()}
        outputs = self.session.run(OUTPUT_NAMES, feed)
        return GraspOutputs(*(torch.from_numpy(o) for o in outputs))

    @property
    def dtype(self) -> str:
        """``"int8"`` for a quantised file, else ``"fp32"``."""
        return self.metadata.get(QUANTIZED_KEY, "fp32")


def _first_line(error: Exception) -> str:
    """The first line of an error's message, at most 200 characters."""
    text = str(error).strip().splitlines()
    return (text[0] if text else type(error).__name__)[:200]
