"""What a configured SGDN is: parameter count, feature-map and output shapes (``sgdn model-summary``)."""

from __future__ import annotations

import dataclasses

import torch

from sgdn.model import build_model, check_input_size, count_parameters

MAX_SUMMARY_SIZE = 2048
"""The largest probe input side: the paper model's maps at 2048 px already take gigabytes."""


def summarize(model_cfg, input_size: int = 320) -> dict:
    """``{"parameters", "feature_shape", "output_shapes": {confidence, angle, width}, ...}``;
    ``input_size`` at most :data:`MAX_SUMMARY_SIZE`."""
    if input_size > MAX_SUMMARY_SIZE:
        raise ValueError(
            f"--input-size {input_size} is over the limit of {MAX_SUMMARY_SIZE} (the output "
            "shapes scale with it: the summary at 320 says the same)"
        )
    check_input_size(input_size, input_size)
    # never download for a summary: random weights have the same shapes
    model_cfg = dataclasses.replace(model_cfg, pretrained=None, backbone_weights=None)
    model = build_model(model_cfg).eval()
    images = torch.rand(1, 3, input_size, input_size)
    with torch.no_grad():
        features = model.features((images - model.mean) / model.std)
        outputs = model.predictor(features)
    return {
        "backbone": model_cfg.backbone,
        "num_angle_bins": model_cfg.num_angle_bins,
        "input_shape": [1, 3, input_size, input_size],
        "parameters": count_parameters(model),
        "feature_shape": list(features.shape),
        "output_shapes": {name: list(getattr(outputs, name).shape) for name in outputs._fields},
    }
