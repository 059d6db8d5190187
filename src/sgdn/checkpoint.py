"""Checkpoints: a dict of state dicts plus the config and the package version.

Written by training (:mod:`sgdn.train`), read by training (resume) and inference
(:mod:`sgdn.detect`), so it lives below both.

Layout (every value loads with ``torch.load(..., weights_only=True)``)::

    {"model": state_dict, "optimizer": state_dict | None, "scheduler": state_dict | None,
     "epoch": int (epochs completed), "config": plain dict (sgdn.config.config_to_dict),
     "sgdn_version": str, "rng": {"torch", "cuda", "numpy", "python"}, "extra": dict}

Files are written atomically (:func:`sgdn.io.atomic_torch_save`): a crash leaves the previous
checkpoint, never a half-written one. Never a pickled module: the model is rebuilt from the
config by :func:`sgdn.model.build_model`.
"""

from __future__ import annotations

import dataclasses
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from sgdn.config import ExperimentConfig, config_from_dict, config_to_dict
from sgdn.io import atomic_torch_save
from sgdn.model import build_model


def unwrap_model(model: nn.Module) -> nn.Module:
    """The plain module inside DDP (``.module``) and ``torch.compile`` (``._orig_mod``)."""
    while True:
        if isinstance(model, nn.parallel.DistributedDataParallel):
            model = model.module
        elif hasattr(model, "_orig_mod"):
            model = model._orig_mod
        else:
            return model


def rng_state() -> dict[str, Any]:
    """The torch, CUDA, numpy and Python RNG states as ``weights_only``-safe values."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": {
            "keys": torch.from_numpy(np.asarray(keys, np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    npy = state["numpy"]
    keys = npy["keys"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", keys, npy["pos"], npy["has_gauss"], npy["cached"]))
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def save_checkpoint(
    path: str | Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer | None,
    scheduler: Any,
    epoch: int,
    cfg: ExperimentConfig,
    extra: dict | None = None,
) -> Path:
    """Write a checkpoint atomically; ``epoch`` is the number of epochs completed.

    Refuses (``FloatingPointError``) a model with non-finite weights: a diverged run must not
    leave a checkpoint that later detects nothing.
    """
    from sgdn import __version__

    weights = unwrap_model(model).state_dict()
    check_finite_weights(weights, f"not writing {path}")
    state = {
        "model": weights,
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "epoch": int(epoch),
        "config": config_to_dict(cfg),
        "sgdn_version": __version__,
        "rng": rng_state(),
        "extra": dict(extra or {}),
    }
    return atomic_torch_save(path, state)


def check_finite_weights(weights: dict[str, torch.Tensor], where: str) -> None:
    """Raise ``FloatingPointError`` naming the tensors of a state dict that hold NaN or inf."""
    bad = [
        name for name, t in weights.items()
        if torch.is_tensor(t) and t.is_floating_point() and not torch.isfinite(t).all()
    ]  # fmt: skip
    if bad:
        raise FloatingPointError(
            f"{where}: {len(bad)} of {len(weights)} weight tensors are not finite (e.g. "
            f"{bad[:3]}); the run diverged: lower train.lr and train again"
        )


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint with ``weights_only=True``; clear errors for missing/foreign files."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder; expected a checkpoint file (.pt)")
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: the checkpoint file is empty (an interrupted copy?)")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # unpickling errors come in many types; name the file
        reason = str(error) or type(error).__name__
        raise ValueError(f"{path}: not a readable sgdn checkpoint ({reason})") from error
    missing = [
        k for k in ("model", "config", "epoch") if not isinstance(state, dict) or k not in state
    ]
    if missing:
        raise ValueError(f"{path}: not an sgdn checkpoint (missing {missing})")
    return state


def checkpoint_config(state: dict) -> ExperimentConfig:
    """The experiment config a checkpoint carries.

    Checkpoints written before the triangle base was stored in the config
    (``data.gripper_base_px`` None) carry the base their validation used as
    ``extra["detector"]["base"]``, in network-input pixels; it is converted back to original
    pixels, so every reader of an old checkpoint sees the value its validation used.
    """
    cfg = config_from_dict(state["config"])
    legacy = (state.get("extra") or {}).get("detector") or {}
    if cfg.data.gripper_base_px is None and legacy.get("base") is not None:
        base_px = float(legacy["base"]) / cfg.data.augment.scale
        cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, gripper_base_px=base_px))
    return cfg


def load_model(
    path: str | Path, device: str | torch.device = "cpu"
) -> tuple[nn.Module, ExperimentConfig]:
    """The trained :class:`~sgdn.model.SGDN` of a checkpoint (eval mode) and its config.

    The model is rebuilt from the stored config (no weight download: the stored weights
    replace any pretrained ones) and its state dict is loaded strictly.
    """
    state = load_checkpoint(path, map_location="cpu")
    try:
        cfg = checkpoint_config(state)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: the checkpoint's config is not valid ({error})") from None
    model_cfg = without_weight_sources(cfg.model)
    model = build_model(model_cfg)
    _load_weights(model, state, model_cfg, f"{path}")
    return model.to(device).eval(), cfg


def without_weight_sources(model_cfg):
    """``model_cfg`` building a randomly initialised network: no pretrained, backbone or
    init weights loaded, for when a checkpoint's weights replace them all."""
    return dataclasses.replace(model_cfg, pretrained=None, backbone_weights=None, init_weights=None)


def trained_on(path: str | Path) -> list[str]:
    """The dataset specs the checkpoint ``path`` trained on every image of: each part of its
    stored ``data.extra_train``, and of its ``data.spec`` when that was not split
    (``data.split: none``), as written when it trained (paths relative to wherever that was).
    A split spec's held-out part is not listed: which images that was depends on the split."""
    from sgdn.data.spec import split_specs

    data = checkpoint_config(load_checkpoint(path, map_location="cpu")).data
    whole = [data.extra_train, data.spec if data.split == "none" else None]
    return [part for spec in whole if spec for part in split_specs(spec)]


def _dataset_key(part: str) -> tuple[str, str]:
    """A dataset spec part as (format, what names its images): a folder by its name, as the
    same folder is written by other relative paths from elsewhere; in-memory synthetic scenes
    (``synth:N:SEED:...``) by their whole spec."""
    from sgdn.data.spec import parse_spec, split_pixel_scale

    fmt, path = parse_spec(split_pixel_scale(part)[0])
    if fmt == "synth" and not Path(path).is_dir():
        return fmt, path
    return fmt, Path(path.rstrip("/\\")).name


def validation_seen_by_start(cfg: ExperimentConfig, path: str | Path) -> list[str]:
    """The parts of ``cfg.data.spec`` that the run's start ``path`` (``model.init_weights``)
    was trained on too, when the run holds some of them out (``data.split`` not ``none``):
    its validation then scores images, and maybe objects, that its start has seen (e.g. a split
    of the samples started from ``tabletop-small``, which trained on every one of them), so it
    is no score on unseen objects. Matched by format and folder name."""
    if cfg.data.split == "none" or not cfg.data.spec:
        return []
    from sgdn.data.spec import split_specs

    try:
        seen = {_dataset_key(part) for part in trained_on(path)}
    except (KeyError, TypeError, ValueError):  # a config this sgdn cannot read: not checked
        return []
    return [part for part in split_specs(cfg.data.spec) if _dataset_key(part) in seen]


def load_init_weights(model: nn.Module, path: str | Path, model_cfg) -> nn.Module:
    """Start ``model`` (built from ``model_cfg``) from the network weights of the checkpoint
    ``path`` (``model.init_weights``); the first tensor that does not fit is named."""
    state = load_checkpoint(path, map_location="cpu")
    # e.g. a config's grasp-model start (configs/tabletop_small.yaml) and another network
    hint = " (to build another network, start it without these weights: model.init_weights=null)"
    return _load_weights(model, state, model_cfg, f"model.init_weights {path}", hint)


def _load_weights(
    model: nn.Module, state: dict, model_cfg, where: str, misfit_hint: str = ""
) -> nn.Module:
    """Load a checkpoint's state dict into ``model`` strictly, after checking that it is a
    state dict that fits ``model_cfg``'s network and holds finite values (errors name
    ``where``; a misfit's end with ``misfit_hint``)."""
    weights = state["model"]
    if not isinstance(weights, dict):
        raise ValueError(f"{where}: the checkpoint's model is not a state dict")
    _check_matches(model, weights, model_cfg, where, misfit_hint)
    check_finite_weights(weights, where)
    model.load_state_dict(weights)
    return model


def _check_matches(model: nn.Module, weights: dict, model_cfg, path, hint: str = "") -> None:
    """Name the first tensor where the stored weights and the stored config disagree (the
    message ends with ``hint``)."""
    expected = model.state_dict()
    says = (
        f"the config (model.backbone={model_cfg.backbone}, "
        f"model.num_angle_bins={model_cfg.num_angle_bins}) builds"
    )
    missing = [k for k in expected if k not in weights]
    unexpected = [k for k in weights if k not in expected]
    if missing or unexpected:
        raise ValueError(
            f"{path}: the weights do not fit the network {says}: {len(missing)} tensor(s) "
            f"missing (e.g. {missing[:2]}), {len(unexpected)} unexpected (e.g. {unexpected[:2]})"
            + hint
        )
    for name, tensor in expected.items():
        stored = weights[name]
        if not torch.is_tensor(stored) or tuple(stored.shape) != tuple(tensor.shape):
            shape = tuple(stored.shape) if torch.is_tensor(stored) else type(stored).__name__
            raise ValueError(
                f"{path}: tensor {name!r} is {shape} in the file but {says} {tuple(tensor.shape)}"
                + hint
            )
