"""Named models that ship inside the package: ``GraspDetector.from_pretrained(NAME)``.

>>> from sgdn import pretrained
>>> "tabletop-small" in pretrained.available()
True

Each model is a file ``NAME.pt`` in this folder (an sgdn checkpoint whose weights are stored
as float16, loaded into a float32 model; no optimizer state) and its model card ``NAME.md``
(data, recipe, the command that reproduces it, measured accuracy with every setting). The
table :data:`REGISTRY` (``registry.json``) gives each name its file, size, sha256 and a
one-line summary; the sha256 is checked every time a model is loaded, so a damaged or replaced
file is refused with a message naming it. Nothing is downloaded.

Writing one: :func:`export_pretrained` turns a training checkpoint into such a file and prints
its sha256 for the table (``benchmarks/ship_model.py`` does both).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import torch

from sgdn.io import sha256_of

FOLDER = Path(str(resources.files(__name__)))
MAX_BYTES = 25 * 1024 * 1024  # a shipped model stays below this


@dataclass(frozen=True)
class PretrainedModel:
    """One entry of :data:`REGISTRY`."""

    name: str
    file: str  # in this package folder
    sha256: str
    bytes: int
    summary: str

    @property
    def path(self) -> Path:
        return FOLDER / self.file

    @property
    def card_path(self) -> Path:
        return FOLDER / f"{self.name}.md"


def _read_registry() -> dict[str, PretrainedModel]:
    text = (FOLDER / "registry.json").read_text(encoding="utf-8")
    return {name: PretrainedModel(name=name, **entry) for name, entry in json.loads(text).items()}


REGISTRY: dict[str, PretrainedModel] = _read_registry()


def available() -> list[str]:
    """The names of the shipped models."""
    return sorted(REGISTRY)


def entry(name: str) -> PretrainedModel:
    """The registry entry of ``name``; an unknown name raises an error listing the known ones."""
    if name not in REGISTRY:
        raise ValueError(f"unknown pretrained model {name!r}; known models: {available()}")
    return REGISTRY[name]


def model_path(name: str) -> Path:
    """The checked file of model ``name``: it must exist and match its registered sha256."""
    model = entry(name)
    if not model.path.is_file():
        raise FileNotFoundError(
            f"pretrained model {name}: its file {model.path} is missing (reinstall sgdn)"
        )
    found = sha256_of(model.path)
    if found != model.sha256:
        raise ValueError(
            f"pretrained model {name}: {model.path} has sha256 {found}, expected "
            f"{model.sha256} (a damaged or replaced file: reinstall sgdn)"
        )
    return model.path


def weights_file(value: str | Path) -> Path:
    """The checkpoint file ``model.init_weights`` names: a path, or the checked file of the
    shipped model of that name (``--init-weights tabletop-small``: fine-tune it on one's own
    photos) when no file of that name exists; neither is an error naming both."""
    path = Path(value)
    if path.exists():
        return path
    if str(value) in REGISTRY:
        return model_path(str(value))
    raise FileNotFoundError(
        f"model.init_weights {value}: no such checkpoint file, nor a shipped model "
        f"(known models: {available()})"
    )


def card(name: str) -> str:
    """The model card of ``name`` (Markdown)."""
    return entry(name).card_path.read_text(encoding="utf-8")


def export_pretrained(checkpoint: str | Path, out: str | Path, detect: dict | None = None) -> dict:
    """Write the weights and config of a training checkpoint as a shippable model file:
    float tensors as float16, no optimizer, scheduler or RNG state. ``detect`` replaces keys of
    the stored config's ``detect`` section (:class:`sgdn.config.DetectConfig`: e.g. ``sigma``,
    ``min_opening_px``), checked as a config. Returns ``{"bytes", "sha256"}`` of the file (for
    :data:`REGISTRY`); refuses files over :data:`MAX_BYTES`."""
    from sgdn.checkpoint import load_checkpoint
    from sgdn.config import config_from_dict, upgrade_config_dict
    from sgdn.io import atomic_torch_save

    state = load_checkpoint(checkpoint)
    if detect:
        config = upgrade_config_dict(state["config"])
        config["detect"] = {**config.get("detect", {}), **detect}
        config_from_dict(config)  # refuse unknown keys and bad values before writing
        state = {**state, "config": config}
    weights = {
        k: v.half() if torch.is_tensor(v) and v.is_floating_point() else v
        for k, v in state["model"].items()
    }
    small = {
        "model": weights,
        "optimizer": None,
        "scheduler": None,
        "epoch": state["epoch"],
        "config": state["config"],
        "sgdn_version": state.get("sgdn_version", ""),
        "extra": {"storage": "float16", "source": Path(checkpoint).name},
    }
    path = atomic_torch_save(out, small)
    size = path.stat().st_size
    if size > MAX_BYTES:
        path.unlink()
        raise ValueError(f"{out}: {size / 2**20:.1f} MiB is over the {MAX_BYTES >> 20} MiB limit")
    return {"bytes": size, "sha256": sha256_of(path)}
