"""The detector's post-processing stage: decoded points to grasps in the original image.

Each decoding (network-input pixels) is mapped back through the inverse of its image's affine
(:meth:`sgdn.decoding.GraspDecoder.to_original`), then its opening is read
(``detect.opening``: :mod:`sgdn.detect.opening`). With ``detect.candidates`` > 1 and a depth
map, every peak is tried in every direction whose angle class is more probable than
``detect.direction_floor`` (at least the most probable one), and the grasps whose fingertips
land on nothing above the table (:func:`sgdn.detect.opening.fingers_clear`, the gripper opening
``detect.clearance_px`` wider a side) come first, each group by confidence, then by the
direction's probability. A direction the network gives 5 % can be the one that fits: in the
one-way trials (a wall beside the object) the likely direction's fingertips land on the wall
in most scenes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgdn.config import DetectConfig
from sgdn.data.crops import TableForeground, table_foreground
from sgdn.decoding import GraspDecoder, GraspDecoding
from sgdn.detect.opening import clear_fingers, clear_object, fingers_clear
from sgdn.detect.results import Detection, DetectRequest
from sgdn.geometry import TriangleGrasp


def decoded_count(request: DetectRequest, settings: DetectConfig) -> int:
    """How many grasps to decode for ``request``: its ``top_k``, or ``settings.candidates``
    peaks when there are more of them and a depth map to check them against."""
    if settings.candidates > request.top_k and request.depth is not None:
        return settings.candidates
    return request.top_k


def candidate_directions(
    decoding: GraspDecoding, affine: np.ndarray, floor: float
) -> tuple[float, ...]:
    """A candidate peak's directions to check (original image), most probable first: every
    class more probable than ``floor``, at least the most probable one."""
    ranked = zip(decoding.ranked_angles, decoding.ranked_scores, strict=True)
    kept = [a for a, p in ranked if p > floor] or decoding.ranked_angles[:1]
    return GraspDecoder.angles_in_original(decoding, kept, affine)


def in_original(
    found: list[GraspDecoding], affine: np.ndarray, decoder: GraspDecoder, floor: float | None
) -> tuple[list[TriangleGrasp], list[tuple[float, ...]]]:
    """The grasps of ``found`` in the original image and each one's likely directions; with a
    direction ``floor`` (candidates to check), one grasp per direction above it."""
    mapped = [decoder.to_original(d, affine) for d in found]
    if floor is None:
        return [grasp for grasp, _ in mapped], [a for _, a in mapped]
    pairs = [
        (replace(g, theta=t), a)
        for d, (g, a) in zip(found, mapped, strict=True)
        for t in (g.theta, *candidate_directions(d, affine, floor)[1:])
    ]
    return [g for g, _ in pairs], [a for _, a in pairs]


def clear_first(grasps, angles, request: DetectRequest, foreground, clearance_px: float):
    """The ``request.top_k`` best of ``grasps`` (and ``angles``), those whose fingertips are
    clear in the request's depth first, each group in its given order."""
    shape = request.rgb.shape[:2]
    free = fingers_clear(grasps, request.depth, shape, foreground, clearance_px)
    order = sorted(range(len(grasps)), key=lambda i: not free[i])[: request.top_k]
    return [grasps[i] for i in order], [angles[i] for i in order]


def read_openings(grasps, depth, shape, foreground, opening: str) -> list[TriangleGrasp]:
    """``grasps`` with their openings read as ``opening`` says (:data:`sgdn.config.OPENINGS`:
    ``network`` as decoded, ``depth`` / ``fingers`` widened on ``depth``)."""
    if opening == "network":
        return list(grasps)
    clear = clear_object if opening == "depth" else clear_fingers
    return clear(grasps, depth, shape, foreground)


def postprocess(
    request: DetectRequest,
    found: list[GraspDecoding],
    affine: np.ndarray,
    decoder: GraspDecoder,
    settings: DetectConfig,
    foreground: TableForeground | None = None,
) -> Detection:
    """The :class:`Detection` of one request from its decodings (``foreground``: its depth's
    table foreground where the crop found it already)."""
    checked = decoded_count(request, settings) > request.top_k  # candidates to check on depth
    floor = settings.direction_floor if checked else None
    grasps, angles = in_original(found, affine, decoder, floor)
    shape = request.rgb.shape[:2]
    if checked and foreground is None and np.shape(request.depth)[:2] == shape:
        foreground = table_foreground(request.depth)  # once, for the openings and the check
    grasps = read_openings(grasps, request.depth, shape, foreground, settings.opening)
    if checked:
        grasps, angles = clear_first(grasps, angles, request, foreground, settings.clearance_px)
    return Detection(grasps, angles, shape, affine)
