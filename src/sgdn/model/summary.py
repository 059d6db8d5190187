"""What a configured SGDN is: parameter count, feature-map and output shapes (``sgdn model-summary``)."""

from __future__ import annotations

import dataclasses

import torch

from sgdn.model import build_model, check_input_size, count_parameters


def summarize(model_cfg, input_size: int = 320) -> dict:
    """``{"parameters", "feature_shape", "output_shapes": {confidence, angle, width}, ...}``."""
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
