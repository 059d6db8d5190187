"""Reading state-dict files and loading them exactly, with errors that name the tensor."""

from __future__ import annotations

import hashlib
import io
import pickle
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn


def read_state_dict(path: str | Path, sha256_prefix: str | None = None) -> dict[str, torch.Tensor]:
    """The state dict in file ``path`` (a ``{"model": state_dict}`` wrapper is unwrapped).

    ``sha256_prefix``: leading hex digits the file's sha256 must have (None: no check).
    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the file for a
    corrupted or unreadable one.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"backbone weights file {path} does not exist")
    data = path.read_bytes()
    if sha256_prefix and not hashlib.sha256(data).hexdigest().startswith(sha256_prefix):
        raise ValueError(f"{path} is corrupted: its sha256 does not start with {sha256_prefix}")
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, EOFError, ValueError) as error:
        raise ValueError(f"{path} is not a readable PyTorch state dict ({error})") from error
    if isinstance(state, dict) and isinstance(state.get("model"), dict):
        state = state["model"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: expected a state dict (parameter name -> tensor)")
    return state


def load_exact(
    network: nn.Module,
    state: dict[str, torch.Tensor],
    source: str,
    unused_prefixes: tuple[str, ...] = (),
    file_names: Mapping[str, str] | None = None,
) -> None:
    """Fill every tensor of ``network`` from ``state``: same names, same shapes, none left over.

    Tensors of ``state`` under ``unused_prefixes`` may stay unused (a classifier's head).
    ``file_names``: the name in the file of each key of ``state``, when it was renamed (quoted
    in errors). Raises ``ValueError`` naming ``source`` and the first missing, misshapen or
    unused tensor.
    """

    def quoted(name: str) -> str:
        original = (file_names or {}).get(name)
        return f"{name} (in the file: {original})" if original and original != name else name

    target = network.state_dict()
    for name, tensor in target.items():
        if name not in state:
            raise ValueError(f"{source} does not match the network: it has no tensor {name}")
        if state[name].shape != tensor.shape:
            raise ValueError(
                f"{source} does not match the network: {quoted(name)} has shape "
                f"{list(state[name].shape)} in the file, {list(tensor.shape)} in the network"
            )
    unused = [k for k in state if k not in target and not k.startswith(unused_prefixes)]
    if unused:
        raise ValueError(
            f"{source} does not match the network: {len(unused)} of its tensors have no place "
            f"in it, the first {quoted(unused[0])}"
        )
    network.load_state_dict({name: state[name] for name in target}, strict=True)
