"""How a trained network's maps become grasps: :class:`DetectConfig`, the ``detect`` section.

One home for every inference setting: training validation, ``sgdn eval / predict / serve /
bench / sim`` and :class:`sgdn.detect.detector.GraspDetector` read them here. Checkpoints and
shipped models carry the section; each field is overridden by the command-line flag of the
same name with dashes (``--min-opening-px``) or by the keyword of the same name
(``GraspDetector.from_pretrained(name, sigma=2.0)``). No torch here: parsers import it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sgdn.config._checks import _check, _finite

POINT_SCORES = ("grasp", "grasp-x-direction")
"""What grasp points are ranked by (``detect.point_score``; :func:`sgdn.decoding.point_score_map`).
Here, not in :mod:`sgdn.decoding`, so that configs and command-line parsers need no torch."""
CROPS = ("center", "object", "label")
"""Evaluation crops (:func:`sgdn.data.crops.eval_affine`); ``label`` uses the ground truth, so
only validation and ``sgdn eval`` can ask for it."""
OPENINGS = ("depth", "fingers", "network")
"""Where a grasp's width comes from (:mod:`sgdn.detect.opening`)."""
TTA_MODES = ("none", "hflip", "rot4", "d4")
"""Test-time averaging over turned and mirrored copies (:mod:`sgdn.detect.tta`)."""
DTYPES = ("auto", "fp32", "bf16", "fp16", "int8")
"""Inference precisions (:func:`sgdn.runtime.resolve_dtype`)."""


@dataclass
class DetectConfig:
    """Decoding and post-processing of one model; defaults are the paper's decoding.

    Pixels are network-input pixels unless a name says otherwise.
    """

    # a grasp point's score must exceed it, else "no grasp" (validation and detection alike)
    confidence_threshold: float = 0.5
    # Gaussian sigma smoothing the grasp-probability map before points are picked: a point is
    # picked for a neighbourhood of confident pixels, not one stray pixel; 0: the raw map (paper)
    sigma: float = 0.0
    min_distance: int = 5  # multi-grasp peaks are at least this far apart (max-pool window)
    # every grasp opens at least this wide: the gripper opens wider than what it grasps, while a
    # width head trained on a few dozen photos can read a few pixels on a thin object; 0: paper
    min_opening_px: float = 0.0
    # what points are ranked by (POINT_SCORES): "grasp" the grasp probability (paper);
    # "grasp-x-direction" that times the best direction's probability (a sure direction wins)
    point_score: str = "grasp"
    crop: str = "center"  # label-free crop (CROPS): "object" centres on what the image shows
    # grasp width (OPENINGS): "fingers" widens the head's where depth shows the object wider
    # and until no fingertip lands on it (no depth: no change); "depth" the closing line only
    opening: str = "fingers"
    # with depth: this many peaks, in every direction above direction_floor, those whose
    # fingertips land on nothing above the table first; 1: the most confident point (paper)
    candidates: int = 1
    clearance_px: float = 0.0  # with candidates: the gripper opens this much wider a side
    # with candidates: a peak's directions are the classes more probable than this (simulated
    # one-way trials: 67 % at 0.05 and at 0, 65 % at 0.2, 42 % at 0.5, the likely ones alone)
    direction_floor: float = 0.05
    tta: str = "none"  # average the maps of turned / mirrored inputs (TTA_MODES): 2-8 passes
    # precision (DTYPES): "auto" bf16 where the hardware computes it natively, else fp32;
    # int8 runs a quantised ONNX file (sgdn export --quantize int8)
    dtype: str = "auto"

    def __post_init__(self) -> None:
        threshold = self.confidence_threshold
        _check(
            _finite(threshold) and 0 <= threshold < 1,
            f"detect.confidence_threshold must be in [0, 1), got {threshold}",
        )
        for name in ("sigma", "min_opening_px", "clearance_px"):
            value = getattr(self, name)
            _check(_finite(value) and value >= 0, f"detect.{name} must be >= 0 pixels, got {value}")
        _check(
            isinstance(self.min_distance, int) and self.min_distance >= 0,
            f"detect.min_distance must be an integer >= 0 pixels, got {self.min_distance!r}",
        )
        _check(
            isinstance(self.candidates, int) and self.candidates >= 1,
            f"detect.candidates must be an integer >= 1 (1: the best point), got "
            f"{self.candidates!r}",
        )
        floor = self.direction_floor
        _check(
            _finite(floor) and 0 <= floor < 1,
            f"detect.direction_floor must be in [0, 1), got {floor}",
        )
        for name, valid in (
            ("point_score", POINT_SCORES), ("crop", CROPS), ("opening", OPENINGS),
            ("tta", TTA_MODES), ("dtype", DTYPES),
        ):  # fmt: skip
            value = getattr(self, name)
            _check(value in valid, f"detect.{name} must be one of {list(valid)}, got {value!r}")


DETECT_FIELDS = tuple(f.name for f in dataclasses.fields(DetectConfig))
"""The names :meth:`DetectConfig` overrides may use (keywords and, with dashes, flags)."""


def override_detect(config: DetectConfig, overrides: dict) -> DetectConfig:
    """``config`` with ``overrides`` (DetectConfig field names) replaced and checked again; an
    unknown name is refused with the list of valid ones."""
    unknown = sorted(set(overrides) - set(DETECT_FIELDS))
    _check(
        not unknown,
        f"unknown detection setting(s) {unknown}; valid names (DetectConfig): {list(DETECT_FIELDS)}",
    )
    return dataclasses.replace(config, **overrides)
