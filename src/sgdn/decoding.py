"""From the network's maps to triangle grasps (paper section V-B and its multi-grasp figure).

The decode beside :mod:`sgdn.encoding`'s encode; shared by training validation
(:mod:`sgdn.train`) and inference (:mod:`sgdn.detect`), through one :class:`GraspDecoder`.

Input: a ``GraspOutputs``-like named structure (see :mod:`sgdn.model`) for a batch of ``B``
images of ``H x W`` network-input pixels:

* ``confidence``: logits ``float [B, 2, H, W]``; the grasp probability is the softmax's
  channel 1, i.e. ``sigmoid(logit_1 - logit_0)``;
* ``angle``: logits ``float [B, k, H, W]``, one sigmoid per class; class ``i`` is centred on
  ``i * 2*pi / k`` (:func:`sgdn.encoding.bin_to_angle`);
* ``width``: ``float [B, 1, H, W]``, the encoded width (pixels / 150,
  :func:`sgdn.encoding.decode_width`).

The functions below give grasps in **network-input pixel coordinates**: ``x`` = column,
``y`` = row (pixel centres at integer coordinates), ``theta`` radians counter-clockwise on
screen towards the single-finger apex, ``width`` in pixels, ``score`` = the point's score on
the map points are picked from (:func:`point_score_map`): the grasp probability at the point
(``point_score="grasp"``, the paper's), or that times the probability of the point's most
probable angle class (``"grasp-x-direction"``: of two equally confident points, the one whose
direction the network is sure of). With ``sigma > 0`` the grasp-probability map is first
smoothed by a Gaussian of ``sigma`` network-input pixels (:func:`smoothed_probability`): points
and scores are then those of the smoothed map, so a point is picked for a neighbourhood of
confident pixels rather than for one stray pixel (on held-out real objects a better grasp
point: README "Real photos").
:class:`GraspDecoder` maps them back to the original image through the inverse of the crop's
affine (:func:`sgdn.data.affine.map_grasp`) and gives them the gripper's base
``d`` in original-image pixels: the one value a model was validated with
(``data.gripper_base_px`` of its config, resolved when training starts).

All the work stays on the tensors' device (torch ops) until one small final transfer of at
most ``B x top_k`` values per field, so decoding costs a fraction of the network's time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sgdn.config import POINT_SCORES
from sgdn.data.affine import invert_affine, map_grasp
from sgdn.encoding import bin_to_angle, decode_width
from sgdn.geometry import DEFAULT_BASE_PX, TriangleGrasp

ANGLE_THRESHOLD = 0.5
"""A class counts as one of the point's valid directions when its probability exceeds this."""


@dataclass(frozen=True)
class GraspDecoding:
    """One decoded grasp point: the best triangle and every likely direction at that point.

    * ``grasp``: the triangle along the most probable angle class (score = grasp probability);
    * ``angles``: centre angles (radians, ``[0, 2*pi)``) of every class whose probability is
      above 0.5 at the point, most probable first (a point may have two valid directions);
      may be empty when no class reaches 0.5 (``grasp`` still uses the most probable one);
    * ``angle_scores``: their probabilities, same order;
    * ``row``, ``col``: the integer pixel of the point in the network input;
    * ``ranked_angles``: the centre angle of every class, most probable first (so the first is
      ``grasp.theta``), the unlikely ones too (a collision check may rule out the likely
      ones); ``ranked_scores``: their probabilities.
    """

    grasp: TriangleGrasp
    angles: tuple[float, ...]
    angle_scores: tuple[float, ...]
    row: int
    col: int
    ranked_angles: tuple[float, ...] = ()
    ranked_scores: tuple[float, ...] = ()

    def alternatives(self) -> list[TriangleGrasp]:
        """One triangle per likely direction (the best first), same point, width and score."""
        g = self.grasp
        angles = self.angles or (g.theta,)
        return [TriangleGrasp(g.x, g.y, a, g.width, g.base, g.score) for a in angles]


def _check_outputs(outputs: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    try:
        confidence, angle, width = outputs.confidence, outputs.angle, outputs.width
    except AttributeError:
        raise TypeError(
            "expected GraspOutputs (named fields confidence, angle, width), "
            f"got {type(outputs).__name__}"
        ) from None
    if confidence.dim() != 4 or confidence.shape[1] != 2:
        raise ValueError(f"confidence logits must be [B, 2, H, W], got {tuple(confidence.shape)}")
    b, _, h, w = confidence.shape
    if angle.dim() != 4 or angle.shape[0] != b or angle.shape[2:] != (h, w):
        raise ValueError(f"angle logits must be [{b}, k, {h}, {w}], got {tuple(angle.shape)}")
    if tuple(width.shape) != (b, 1, h, w):
        raise ValueError(f"width must be [{b}, 1, {h}, {w}], got {tuple(width.shape)}")
    return confidence, angle, width


def grasp_probability(confidence_logits: torch.Tensor) -> torch.Tensor:
    """Grasp probability ``[B, H, W]``: softmax channel 1 of ``[B, 2, H, W]`` logits."""
    logits = confidence_logits.float()
    return torch.sigmoid(logits[:, 1] - logits[:, 0])


def smoothed_probability(confidence_logits: torch.Tensor, sigma: float = 0.0) -> torch.Tensor:
    """Grasp probability ``[B, H, W]`` (:func:`grasp_probability`) smoothed by a normalised
    Gaussian of standard deviation ``sigma`` pixels, truncated at ``ceil(3 sigma)`` and applied
    as two 1-D convolutions on the tensor's device; borders are padded by replication, so a
    constant map stays constant. ``sigma = 0``: the probability unchanged."""
    prob = grasp_probability(confidence_logits)
    if sigma < 0:
        raise ValueError(f"smoothing sigma must be >= 0 pixels, got {sigma}")
    if sigma == 0:
        return prob
    radius = int(math.ceil(3 * sigma))
    steps = torch.arange(-radius, radius + 1, dtype=prob.dtype, device=prob.device)
    kernel = torch.exp(-(steps**2) / (2 * sigma**2))
    kernel = kernel / kernel.sum()
    x = F.pad(prob[:, None], (radius, radius, radius, radius), mode="replicate")
    x = F.conv2d(x, kernel.view(1, 1, 1, -1))
    return F.conv2d(x, kernel.view(1, 1, -1, 1))[:, 0]


def point_score_map(outputs: Any, sigma: float = 0.0, point_score: str = "grasp") -> torch.Tensor:
    """The map ``[B, H, W]`` grasp points are picked from and scored by, on the device.

    ``"grasp"``: the grasp probability smoothed by ``sigma`` pixels
    (:func:`smoothed_probability`); ``"grasp-x-direction"``: that times, at each pixel, the
    probability of its most probable angle class (a direction's sigmoid), so a point whose
    direction the network is unsure of ranks below an equally confident one whose direction it
    is sure of (on held-out real objects a better grasp point: README "Real photos").
    """
    if point_score not in POINT_SCORES:
        raise ValueError(f"point score must be one of {POINT_SCORES}, got {point_score!r}")
    confidence, angle, _ = _check_outputs(outputs)
    prob = smoothed_probability(confidence, sigma)
    if point_score == "grasp-x-direction":  # sigmoid is monotonic: the max logit's sigmoid
        prob = prob * torch.sigmoid(angle.amax(dim=1).float())
    return prob


def _gather_points(
    outputs: Any, flat_index: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Angle probabilities ``[B, N, k]``, best class ``[B, N]`` and width px ``[B, N]`` at
    flat pixel indices ``[B, N]`` (on the device)."""
    _, angle, width = _check_outputs(outputs)
    b, k = angle.shape[:2]
    n = flat_index.shape[1]
    angle_logits = angle.reshape(b, k, -1).gather(2, flat_index[:, None, :].expand(b, k, n))
    angle_probs = torch.sigmoid(angle_logits.float()).transpose(1, 2)
    width_px = decode_width(width.reshape(b, -1).gather(1, flat_index).float()).clamp(min=0.0)
    return angle_probs, angle_probs.argmax(dim=2), width_px


def _decodings(
    scores: torch.Tensor,
    flat_index: torch.Tensor,
    outputs: Any,
    threshold: float,
    base: float,
    image_width: int,
) -> list[list[GraspDecoding]]:
    """Build decodings for ``[B, N]`` candidate points; entries with score <= threshold drop."""
    angle_probs, _, width_px = _gather_points(outputs, flat_index)
    num_bins = angle_probs.shape[2]
    sorted_probs, sorted_bins = angle_probs.sort(dim=2, descending=True)  # on the device
    # One transfer of the small per-point values (float64 keeps pixel indices exact).
    packed = (
        torch.cat(
            [
                scores[..., None].double(),
                flat_index[..., None].double(),
                width_px[..., None].double(),
                sorted_bins.double(),
                sorted_probs.double(),
            ],
            dim=2,
        )
        .cpu()
        .numpy()
    )
    results: list[list[GraspDecoding]] = []
    for per_image in packed:
        found = []
        for values in per_image:
            score = float(values[0])
            if not score > threshold:
                continue
            row, col = divmod(int(values[1]), image_width)
            bins = values[3 : 3 + num_bins].astype(np.int64)
            probs = values[3 + num_bins :]
            likely = int(np.count_nonzero(probs > ANGLE_THRESHOLD))
            angles = bin_to_angle(bins[:likely], num_bins)
            theta = float(bin_to_angle(int(bins[0]), num_bins))
            grasp = TriangleGrasp(float(col), float(row), theta, float(values[2]), base, score)
            found.append(
                GraspDecoding(
                    grasp=grasp,
                    angles=tuple(float(a) for a in np.atleast_1d(angles)),
                    angle_scores=tuple(float(p) for p in probs[:likely]),
                    row=row,
                    col=col,
                    ranked_angles=tuple(bin_to_angle(bins, num_bins).tolist()),
                    ranked_scores=tuple(probs.tolist()),
                )
            )
        results.append(found)
    return results


def decode_best(
    outputs: Any,
    confidence_threshold: float = 0.5,
    base: float = DEFAULT_BASE_PX,
    sigma: float = 0.0,
    point_score: str = "grasp",
) -> list[GraspDecoding | None]:
    """The best grasp per image (paper section V-B), with every likely direction at its point.

    Candidates are pixels whose score (:func:`point_score_map`: the grasp probability smoothed
    by ``sigma`` pixels, times the best direction's probability with ``"grasp-x-direction"``)
    exceeds ``confidence_threshold``; the highest one is the grasp point (ties: the first in
    row-major order); its angle is the most probable class there, its width the decoded width.
    An image without candidate gives ``None``: an explicit "no grasp", never an exception and
    never a made-up grasp.
    """
    confidence, _, _ = _check_outputs(outputs)
    prob = point_score_map(outputs, sigma, point_score).flatten(1)
    score, index = prob.max(dim=1)
    decoded = _decodings(
        score[:, None], index[:, None], outputs, confidence_threshold, base, confidence.shape[3]
    )
    return [found[0] if found else None for found in decoded]


def best_grasps(
    outputs: Any, confidence_threshold: float = 0.5, base: float = DEFAULT_BASE_PX
) -> list[TriangleGrasp | None]:
    """The best :class:`TriangleGrasp` per batch image, or ``None`` where no pixel exceeds
    ``confidence_threshold``; network-input pixels. See :func:`decode_best`."""
    return [
        d.grasp if d is not None else None for d in decode_best(outputs, confidence_threshold, base)
    ]


def peak_points(
    outputs: Any,
    top_k: int,
    min_distance: int = 5,
    threshold: float = 0.5,
    sigma: float = 0.0,
    point_score: str = "grasp",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Peak scores and flat pixel indices ``[B, min(top_k, H*W)]`` on the device, by
    descending score; slots without a peak have score -1 (see :func:`peak_decodings`)."""
    if top_k < 1:
        raise ValueError(f"top_k must be >= 1, got {top_k}")
    if min_distance < 0:
        raise ValueError(f"min_distance must be >= 0 pixels, got {min_distance}")
    prob = point_score_map(outputs, sigma, point_score)
    window = 2 * int(min_distance) + 1
    pooled = F.max_pool2d(prob[:, None], window, stride=1, padding=int(min_distance))[:, 0]
    peaks = (prob == pooled) & (prob > threshold)
    masked = torch.where(peaks, prob, torch.full_like(prob, -1.0)).flatten(1)
    return masked.topk(min(int(top_k), masked.shape[1]), dim=1)


def peak_decodings(
    outputs: Any,
    top_k: int,
    min_distance: int = 5,
    threshold: float = 0.5,
    base: float = DEFAULT_BASE_PX,
    sigma: float = 0.0,
    point_score: str = "grasp",
) -> list[list[GraspDecoding]]:
    """Up to ``top_k`` grasps per image at local maxima of the point score
    (:func:`point_score_map`: the grasp probability smoothed by ``sigma`` pixels, module
    docstring, times the best direction's probability with ``"grasp-x-direction"``).

    A pixel is a peak when its score exceeds ``threshold`` and equals the maximum of its
    ``(2 * min_distance + 1)`` square window (max-pool peak picking, on the device); peaks are
    returned by descending score. Plateaus of exactly equal values may give several adjacent
    peaks. Images without a peak give an empty list.
    """
    score, index = peak_points(outputs, top_k, min_distance, threshold, sigma, point_score)
    width = outputs.confidence.shape[3]
    return _decodings(score, index, outputs, threshold, base, width)


def peak_grasps(
    outputs: Any,
    top_k: int,
    min_distance: int = 5,
    threshold: float = 0.5,
    base: float = DEFAULT_BASE_PX,
) -> list[list[TriangleGrasp]]:
    """Multi-grasp: :func:`peak_decodings` as plain triangles, best first, per image."""
    return [
        [d.grasp for d in found]
        for found in peak_decodings(outputs, top_k, min_distance, threshold, base)
    ]


def decode_maps(outputs: Any, index: int) -> dict[str, np.ndarray]:
    """``{"confidence", "angle", "width"}`` float maps ``[H, W]`` of batch image ``index`` at the
    network input: grasp probability, most probable angle (radians), width (pixels)."""
    confidence, angle, width = _check_outputs(outputs)
    prob = grasp_probability(confidence[index : index + 1])[0]
    best_angle = bin_to_angle(angle[index].argmax(dim=0), angle.shape[1])
    width_px = decode_width(width[index, 0].float()).clamp(min=0)
    return {
        "confidence": prob.cpu().numpy(),
        "angle": best_angle.cpu().numpy(),
        "width": width_px.cpu().numpy(),
    }


@dataclass(frozen=True)
class GraspDecoder:
    """Network maps to triangle grasps in original-image pixels, with one model's settings.

    * ``confidence_threshold``: a grasp pixel's probability must exceed it (else "no grasp");
    * ``min_distance``: multi-grasp peaks are at least this many network-input pixels apart;
    * ``base_px``: the triangle base ``d`` of every grasp, in **original-image** pixels (the
      rectangle metric's jaw): the gripper's, not the network's;
    * ``sigma``: the grasp-probability map is smoothed by a Gaussian of this many network-input
      pixels before points are picked (0: off; module docstring);
    * ``min_opening_px``: every grasp's width (opening) is at least this many network-input
      pixels, applied when a grasp is mapped back (0: the width head's as it is).
    * ``point_score``: what points are ranked by (:data:`POINT_SCORES`, :func:`point_score_map`):
      ``"grasp"`` the grasp probability (the paper's), ``"grasp-x-direction"`` that times the
      best direction's probability; the threshold applies to this score.

    Build it with :meth:`from_config` so that validation, ``sgdn eval``, ``sgdn predict``, the
    demo and the benchmarks decode a model the same way.
    """

    confidence_threshold: float = 0.5
    min_distance: int = 5
    base_px: float = DEFAULT_BASE_PX
    sigma: float = 0.0
    min_opening_px: float = 0.0
    point_score: str = "grasp"

    @classmethod
    def from_config(cls, cfg: Any, **overrides: Any) -> GraspDecoder:
        """The decoder of an experiment: ``detect.confidence_threshold``, ``detect.sigma``,
        ``detect.min_distance``, ``detect.min_opening_px``, ``detect.point_score`` and
        ``data.gripper_base_px`` (``None`` in configs written before it was resolved at the start
        of training: the paper's 40 px), unless given in ``overrides``."""
        detect, base = cfg.detect, cfg.data.gripper_base_px
        settings = {
            "confidence_threshold": detect.confidence_threshold,
            "min_distance": detect.min_distance,
            "sigma": float(detect.sigma),
            "base_px": DEFAULT_BASE_PX if base is None else float(base),
            "min_opening_px": float(detect.min_opening_px),
            "point_score": detect.point_score,
        }
        settings.update(overrides)
        return cls(**settings)

    def __post_init__(self) -> None:
        if not 0.0 <= self.confidence_threshold < 1.0:
            raise ValueError(
                f"confidence threshold must be in [0, 1), got {self.confidence_threshold}"
            )
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"smoothing sigma must be >= 0 pixels, got {self.sigma}")
        if not (math.isfinite(self.min_opening_px) and self.min_opening_px >= 0):
            raise ValueError(f"minimum opening must be >= 0 pixels, got {self.min_opening_px}")
        if self.point_score not in POINT_SCORES:
            raise ValueError(f"point score must be one of {POINT_SCORES}, got {self.point_score!r}")
        if self.min_distance < 0 or not self.base_px > 0:
            raise ValueError(
                f"need min_distance >= 0 and base_px > 0, got {self.min_distance}, {self.base_px}"
            )

    def decode(self, outputs: Any, top_k: int = 1) -> list[list[GraspDecoding]]:
        """Per image: the best grasp (``top_k=1``) or up to ``top_k`` peaks, network-input
        pixels, best first; an empty list is "no grasp"."""
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        threshold, sigma, ranked = self.confidence_threshold, self.sigma, self.point_score
        if top_k == 1:
            best = decode_best(outputs, threshold, sigma=sigma, point_score=ranked)
            return [[d] if d is not None else [] for d in best]
        return peak_decodings(
            outputs, top_k, self.min_distance, threshold, sigma=sigma, point_score=ranked
        )

    def to_original(
        self, decoding: GraspDecoding, affine: np.ndarray
    ) -> tuple[TriangleGrasp, tuple[float, ...]]:
        """The grasp and its likely directions in the original image, whose pixels ``affine``
        (``2 x 3``, original -> network input) mapped to the network input; its width is at
        least :attr:`min_opening_px` network-input pixels before it is mapped."""
        back = invert_affine(affine)
        g = decoding.grasp
        opened = replace(g, width=max(g.width, self.min_opening_px))
        grasp = replace(map_grasp(opened, back), base=self.base_px)
        return grasp, self.angles_in_original(decoding, decoding.angles, affine)

    @staticmethod
    def angles_in_original(
        decoding: GraspDecoding, angles: Sequence[float], affine: np.ndarray
    ) -> tuple[float, ...]:
        """Directions ``angles`` (network input, e.g. some of ``decoding.ranked_angles``) at
        ``decoding``'s point, in the original image (see :meth:`to_original`)."""
        back = invert_affine(affine)
        g = decoding.grasp
        return tuple(
            map_grasp(TriangleGrasp(g.x, g.y, a, max(g.width, 1.0)), back).theta for a in angles
        )

    def grasps(self, outputs: Any, affines: Any, top_k: int = 1) -> list[list[TriangleGrasp]]:
        """Grasps in original pixels per image, best first; ``affines[i]`` maps image ``i``'s
        original pixels to the network input (a ``[B, 2, 3]`` array or tensor)."""
        result = []
        for found, affine in zip(self.decode(outputs, top_k), affines, strict=True):
            affine = np.asarray(affine.double().cpu() if hasattr(affine, "cpu") else affine)
            result.append([self.to_original(d, affine)[0] for d in found])
        return result
