"""Test-time averaging: the network's maps over turned and mirrored copies of each input.

Each copy of the ``[B, 3, S, S]`` input is mirrored (columns reversed) and/or turned by a
multiple of 90 degrees counter-clockwise on screen (``torch.rot90`` over rows and columns, as
``numpy.rot90``); its outputs are mapped back to the input's frame and the logits of every
copy averaged, field by field (as ``benchmarks/fold_ensemble.py`` averages models). Both are
exact on a square pixel grid, so nothing is resampled.

Mapping back an output (``GraspOutputs``: confidence ``[B, 2, S, S]``, angle ``[B, k, S, S]``,
width ``[B, 1, S, S]``; angle class ``i`` centred on ``i * 2*pi / k``, counter-clockwise on
screen):

* a turn by ``t`` quarter turns moves a grasp of direction ``theta`` to ``theta + t*pi/2``: the
  maps are turned back by ``-t`` and angle class ``i`` read from class ``i + t*k/4`` (``k``
  must be a multiple of 4);
* a mirror moves ``theta`` to ``pi - theta``: the maps are mirrored back and class ``i`` read
  from class ``k/2 - i`` (``k`` even).

Modes (:data:`TTA_MODES`): ``none`` (one pass), ``hflip`` (the input and its mirror: 2 passes),
``rot4`` (the four quarter turns: 4 passes), ``d4`` (the four turns of the input and of its
mirror: 8 passes). Every mode costs its passes in network time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import torch

from sgdn.config import TTA_MODES

Copy = tuple[int, bool]  # (quarter turns counter-clockwise, mirrored first)


def tta_copies(mode: str) -> list[Copy]:
    """The copies a mode averages, the identity first."""
    if mode not in TTA_MODES:
        raise ValueError(f"test-time averaging must be one of {TTA_MODES}, got {mode!r}")
    mirrors = (False, True) if mode in ("hflip", "d4") else (False,)
    turns = range(4) if mode in ("rot4", "d4") else range(1)
    return [(t, m) for m in mirrors for t in turns]


def check_angle_bins(mode: str, num_bins: int) -> None:
    """Refuse a mode whose copies do not map angle classes onto classes."""
    if mode in ("rot4", "d4") and num_bins % 4:
        raise ValueError(
            f"--tta {mode} turns the input by quarter turns: it needs a number of angle classes "
            f"that is a multiple of 4, the model has {num_bins}"
        )
    if mode == "hflip" and num_bins % 2:
        raise ValueError(
            f"--tta hflip mirrors the input: it needs an even number of angle classes, "
            f"the model has {num_bins}"
        )


def transform_input(batch: torch.Tensor, copy: Copy) -> torch.Tensor:
    """The copy of ``batch`` (``[..., H, W]``): mirrored first, then turned."""
    turns, mirrored = copy
    if mirrored:
        batch = batch.flip(-1)
    return torch.rot90(batch, turns, dims=(-2, -1)) if turns else batch


def _spatial_back(maps: torch.Tensor, copy: Copy) -> torch.Tensor:
    turns, mirrored = copy
    if turns:
        maps = torch.rot90(maps, -turns, dims=(-2, -1))
    return maps.flip(-1) if mirrored else maps


def angle_classes_back(num_bins: int, copy: Copy) -> torch.Tensor:
    """For each angle class ``i`` of the input's frame, the copy's class that predicts it."""
    turns, mirrored = copy
    index = torch.arange(num_bins)
    if mirrored:  # the mirrored input's class of each direction: pi - theta
        index = (num_bins // 2 - index) % num_bins
    return (index + turns * (num_bins // 4)) % num_bins  # then the turn's: theta + t*pi/2


def outputs_back(outputs: Any, copy: Copy) -> Any:
    """A copy's network outputs mapped back to the frame of the input it was made from."""
    angle = _spatial_back(outputs.angle, copy)
    classes = angle_classes_back(angle.shape[1], copy).to(angle.device)
    return type(outputs)(
        confidence=_spatial_back(outputs.confidence, copy),
        angle=angle.index_select(1, classes),
        width=_spatial_back(outputs.width, copy),
    )


PASS_IMAGES = 8
"""Copies go through the network together up to this many images a pass (one copy a pass for
batches of 8 or more). On 2 CPU cores (``tabletop-small``, 160 px) a pass of 32 images took a
third longer than four of 8, while four copies of one image took 16 % less together than
apart."""


def mean_outputs(outputs: Iterable[Any]) -> Any:
    """The field-by-field mean of several ``GraspOutputs`` (of copies, or of models), in fp32
    whatever precision they ran in; summed as they come, so an iterator holds one beside the
    sum."""
    total, count = None, 0
    for output in outputs:
        fields = [f.float() for f in output]
        total = fields if total is None else [t + f for t, f in zip(total, fields, strict=True)]
        count, kind = count + 1, type(output)
    if total is None:
        raise ValueError("no outputs to average")
    return kind(*(t / count for t in total))


def averaged_network(network: Callable[[torch.Tensor], Any], mode: str) -> Callable:
    """``network`` (batch -> ``GraspOutputs``) averaged over the copies of ``mode`` (passes of
    :data:`PASS_IMAGES` images; :func:`mean_outputs` in the input's frame)."""
    copies = tta_copies(mode)
    if len(copies) == 1:
        return network

    def averaged(batch: torch.Tensor) -> Any:
        if batch.shape[-1] != batch.shape[-2] and mode in ("rot4", "d4"):
            raise ValueError(
                f"--tta {mode} turns the input by quarter turns: it needs a square input, "
                f"got {batch.shape[-2]}x{batch.shape[-1]}"
            )
        size = batch.shape[0]
        together = max(1, PASS_IMAGES // max(size, 1))

        def copies_back():
            for start in range(0, len(copies), together):
                group = copies[start : start + together]
                outputs = network(torch.cat([transform_input(batch, c) for c in group]))
                check_angle_bins(mode, outputs.angle.shape[1])
                for i, copy in enumerate(group):
                    part = type(outputs)(*(t[i * size : (i + 1) * size] for t in outputs))
                    yield outputs_back(part, copy)

        return mean_outputs(copies_back())

    return averaged
