"""The Python API: images in, triangle grasps (and 7D poses) in original pixels out.

>>> detector = GraspDetector.from_pretrained("tabletop-small", sigma=2.0)  # doctest: +SKIP
>>> result = detector.detect("scene.png", top_k=5)  # doctest: +SKIP
>>> result.best  # TriangleGrasp in the image's own pixels, or None  # doctest: +SKIP

Images are ``uint8 [H, W, 3]`` RGB numpy arrays or paths of image files (read with OpenCV and
converted from BGR). Every setting comes from the model's config: its ``detect`` section
(:class:`sgdn.config.DetectConfig`) and what the network needs (``model.input_size``,
``data.augment.scale`` / ``long_side``, ``data.gripper_base_px``). A :class:`GraspDetector`
runs the stages in order:

1. pre-process (:mod:`sgdn.detect.preprocess`): the label-free evaluation crop and resize;
2. network (:mod:`sgdn.detect.network`): precision, memory format, compile, test-time copies;
3. decode (:class:`sgdn.decoding.GraspDecoder`): grasp points in network-input pixels;
4. post-process (:mod:`sgdn.detect.postprocess`): back to the original image, openings,
   candidates whose fingertips are clear first;
5. pose (:mod:`sgdn.detect.poses`): 7D poses where depth and intrinsics are given.

Every grasp is in the original image's pixel coordinates (``x`` = column, ``y`` = row,
``theta`` radians counter-clockwise on screen towards the single finger, ``width`` pixels,
``base`` = the gripper's ``d`` in original pixels, the value the model was validated with).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from copy import copy as shallow_copy
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgdn.checkpoint import load_model
from sgdn.config import DETECT_FIELDS, DetectConfig, ExperimentConfig, override_detect
from sgdn.decoding import GraspDecoder, GraspDecoding, decode_maps
from sgdn.detect.inputs import ImageInput, load_rgb, parse_intrinsics
from sgdn.detect.network import NetworkStage
from sgdn.detect.onnx_runtime import CONFIG_KEY, OnnxNetwork
from sgdn.detect.poses import add_poses
from sgdn.detect.postprocess import decoded_count, postprocess
from sgdn.detect.preprocess import (
    InputCrop,
    depth_list,
    eval_scale,
    network_inputs,
    request_foreground,
)
from sgdn.detect.results import Detection, DetectRequest
from sgdn.detect.tta import check_angle_bins
from sgdn.gripper import Gripper
from sgdn.runtime import resolve_device

__all__ = ["DIRECTION_FLOOR", "Detection", "DetectRequest", "GraspDetector", "eval_scale"]

DIRECTION_FLOOR = DetectConfig.direction_floor
"""The default ``detect.direction_floor`` (:class:`sgdn.config.DetectConfig` says why)."""
BUILD_OPTIONS = ("gripper", "compile", "channels_last")
"""Keywords of :meth:`GraspDetector.from_config` beside the DetectConfig field names."""


class GraspDetector:
    """A trained SGDN model wrapped for inference on images of any size.

    ``model`` maps float ``[B, 3, S, S]`` RGB in ``[0, 1]`` to ``GraspOutputs``; ``config``
    is the :class:`~sgdn.config.ExperimentConfig` it was trained with (``S`` =
    ``model.input_size``; ``detect``: every inference setting). ``gripper``
    (:class:`~sgdn.gripper.Gripper`, metres) makes grasps with a 7D pose carry the physical
    base at their depth, and refuses poses that need more than its stroke. ``compile`` and
    ``channels_last``: see :mod:`sgdn.detect.network`.

    Use :meth:`from_checkpoint`, :meth:`from_pretrained` or :meth:`from_config`: their
    keywords override ``detect`` fields by name.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        config: ExperimentConfig,
        device: str | torch.device = "cpu",
        gripper: Gripper | None = None,
        compile: bool = False,
        channels_last: bool | None = None,
    ):
        if not isinstance(config, ExperimentConfig):
            raise TypeError(
                f"config must be the model's ExperimentConfig (its detect section holds the "
                f"settings), got {type(config).__name__}; for a checkpoint use from_checkpoint"
            )
        settings = config.detect
        check_angle_bins(settings.tta, config.model.num_angle_bins)
        self.config = config
        self.device = device if isinstance(device, torch.device) else resolve_device(device)
        self._network = NetworkStage(
            model, self.device, settings.dtype, settings.tta, channels_last, compile
        )
        self.input_crop = InputCrop.from_config(config)
        self.decoder = GraspDecoder.from_config(config)
        self.gripper = gripper

    # -- building ----------------------------------------------------------------------------

    @classmethod
    def from_config(
        cls,
        cfg: ExperimentConfig,
        model: torch.nn.Module | None = None,
        device: str | torch.device = "cpu",
        **options: Any,
    ) -> GraspDetector:
        """The detector of an experiment config and its model (random weights when ``model``
        is None). ``options``: :class:`~sgdn.config.DetectConfig` field names (replacing the
        config's ``detect`` values) and ``gripper``, ``compile``, ``channels_last``; any other
        name is refused with the list of valid ones."""
        build = {k: options.pop(k) for k in BUILD_OPTIONS if k in options}
        unknown = sorted(set(options) - set(DETECT_FIELDS))
        if unknown:
            raise ValueError(
                f"unknown detector option(s) {unknown}; valid: the DetectConfig fields "
                f"{list(DETECT_FIELDS)} and {list(BUILD_OPTIONS)}"
            )
        cfg = replace(cfg, detect=override_detect(cfg.detect, options))
        if model is None:
            from sgdn.model import build_model

            model = build_model(replace(cfg.model, pretrained=None, backbone_weights=None))
        return cls(model, cfg, resolve_device(str(device)), **build)

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str | torch.device = "cpu", **options: Any
    ) -> GraspDetector:
        """Load a checkpoint written by ``sgdn train`` / ``sgdn demo`` (weights_only), or an ONNX
        file written by ``sgdn export`` (run by ONNX Runtime on the CPU, fp32 or int8), and
        build :meth:`from_config` of its stored config (``options`` as there)."""
        if Path(path).suffix.lower() == ".onnx":
            cpu = torch.device("cpu") if str(device) == "auto" else resolve_device(str(device))
            return cls._from_onnx(Path(path), cpu, options)
        device = resolve_device(str(device))
        model, cfg = load_model(path, device=device)
        return cls.from_config(cfg, model, device=device, **options)

    @classmethod
    def _from_onnx(cls, path: Path, device: torch.device, options: dict) -> GraspDetector:
        import json

        from sgdn.config import config_from_dict

        if device.type != "cpu":
            raise ValueError(
                f"{path}: ONNX models run on the CPU here (ONNX Runtime), not {device}"
            )
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model {path} does not exist")
        network = OnnxNetwork(path)
        if CONFIG_KEY not in network.metadata:
            raise ValueError(f"{path}: no sgdn config in its metadata (export it with sgdn export)")
        try:
            cfg = config_from_dict(json.loads(network.metadata[CONFIG_KEY]))
        except (TypeError, ValueError) as error:
            raise ValueError(f"{path}: its sgdn config metadata is unusable ({error})") from None
        return cls.from_config(cfg, network, device=device, **options)

    @classmethod
    def from_pretrained(
        cls, name: str, device: str | torch.device = "cpu", **options: Any
    ) -> GraspDetector:
        """A model that ships with sgdn, by name (:func:`sgdn.pretrained.available`; its file
        is checked against its sha256 first); ``options`` as in :meth:`from_config`.

        >>> detector = GraspDetector.from_pretrained("tabletop-small")  # doctest: +SKIP
        """
        from sgdn.pretrained import model_path

        return cls.from_checkpoint(model_path(name), device=device, **options)

    def with_settings(self, **overrides: Any) -> GraspDetector:
        """A copy sharing this network, with ``detect`` fields replaced (not ``tta`` nor
        ``dtype``: they shape the network stage; build a new detector for those)."""
        fixed = sorted({"tta", "dtype"} & set(overrides))
        if fixed:
            raise ValueError(f"{fixed} are fixed when the network is built: use from_checkpoint")
        copy = shallow_copy(self)
        copy.config = replace(self.config, detect=override_detect(self.settings, overrides))
        copy.input_crop = InputCrop.from_config(copy.config)
        copy.decoder = GraspDecoder.from_config(copy.config)
        return copy

    # -- what other code reads ---------------------------------------------------------------

    @property
    def settings(self) -> DetectConfig:
        """Every inference setting (the config's ``detect`` section, overrides applied)."""
        return self.config.detect

    def describe(self) -> dict:
        """The detection settings as plain values (:class:`~sgdn.config.DetectConfig`'s fields,
        the precision resolved), e.g. for reports and the service's ``GET /v1/model``."""
        return {**dataclasses.asdict(self.settings), "dtype": self.dtype}

    model = property(lambda self: self._network.model)
    backend = property(lambda self: self._network.backend)
    dtype = property(lambda self: self._network.dtype, doc="The precision the network runs.")
    precision = dtype
    tta = property(lambda self: self._network.tta)
    channels_last = property(lambda self: self._network.channels_last)
    compiled = property(lambda self: self._network.compiled)
    input_size = property(lambda self: self.input_crop.size)
    crop = property(lambda self: self.input_crop.crop)
    scale = property(lambda self: self.input_crop.scale)
    long_side = property(lambda self: self.input_crop.long_side)
    opening = property(lambda self: self.settings.opening)
    candidates = property(lambda self: self.settings.candidates)
    clearance_px = property(lambda self: self.settings.clearance_px)
    direction_floor = property(lambda self: self.settings.direction_floor)
    confidence_threshold = property(lambda self: self.decoder.confidence_threshold)
    min_distance = property(lambda self: self.decoder.min_distance)
    base_px = property(
        lambda self: self.decoder.base_px,
        doc="The triangle base ``d`` of every detected grasp, in original-image pixels.",
    )
    num_angle_bins = property(lambda self: self.config.model.num_angle_bins)

    # -- stages ------------------------------------------------------------------------------

    def preprocess(
        self,
        images: Sequence[np.ndarray],
        depths: Sequence[np.ndarray | None] | None = None,
        foregrounds: Sequence[Any] | None = None,
        pixel_scales: Sequence[float | None] | None = None,
    ) -> tuple[torch.Tensor, list[np.ndarray]]:
        """Crop/resize RGB uint8 images to a float batch ``[B, 3, S, S]`` in [0, 1] on the
        device, and the affines (original -> input pixels): :func:`~sgdn.detect.preprocess.
        network_inputs`."""
        crop = self.input_crop
        return network_inputs(images, crop, self.device, depths, foregrounds, pixel_scales)

    def network(self, batch: torch.Tensor) -> Any:
        """The model's ``GraspOutputs`` for an input batch (:class:`~sgdn.detect.network.
        NetworkStage`: precision, test-time copies)."""
        return self._network(batch)

    def decode(self, outputs: Any, top_k: int = 1) -> list[list[GraspDecoding]]:
        """Decodings per image in network-input pixels (best grasp, or up to ``top_k`` peaks)."""
        return self.decoder.decode(outputs, top_k)

    # -- the API -----------------------------------------------------------------------------

    def detect(
        self,
        rgb: ImageInput | Sequence[ImageInput],
        depth: np.ndarray | Sequence[np.ndarray | None] | None = None,
        intrinsics: Any = None,
        top_k: int = 1,
        camera_to_world: np.ndarray | None = None,
        top_down: bool = False,
        return_maps: bool = False,
        pixel_scale: float | Sequence[float | None] | None = None,
    ) -> Detection | list[Detection]:
        """Detect grasps in one image (array or path) or a batch (list, or ``[B, H, W, 3]``).

        Returns one :class:`Detection` for one image, a list for a batch. ``depth`` (``float
        [H, W]`` metres, one per image) helps the ``"object"`` crop find the table; with
        ``intrinsics`` too (``(fx, fy, cx, cy)`` of the original image), every grasp also gets
        a 7D pose (:func:`sgdn.pose.grasp_to_pose`). ``pixel_scale`` (one number, or one per
        image): objects at that many times their size in a 640 x 480 Cornell photo, so the
        image is brought to that size in place of ``data.augment.long_side``.
        """
        single = isinstance(rgb, str | Path) or (isinstance(rgb, np.ndarray) and rgb.ndim == 3)
        if single:
            items = [rgb]
        elif isinstance(rgb, np.ndarray) and rgb.ndim == 4:
            items = list(rgb)
        elif isinstance(rgb, list | tuple):
            items = list(rgb)
        else:
            load_rgb(rgb)  # raises the explanatory error
            raise TypeError(f"unsupported image input {type(rgb).__name__}")
        images = [load_rgb(item) for item in items]
        if not images:
            return []
        if intrinsics is not None and depth is None:
            raise ValueError("7D poses need both depth and intrinsics (got only the intrinsics)")
        depths = depth_list(depth, len(images), single)
        intr = parse_intrinsics(intrinsics) if intrinsics is not None else None
        scales = (
            pixel_scale if isinstance(pixel_scale, list | tuple) else [pixel_scale] * len(images)
        )
        if len(scales) != len(images):
            raise ValueError(f"a batch of {len(images)} images needs {len(images)} pixel scales")
        requests = [
            DetectRequest(
                image, d, intr if d is not None else None, top_k, None, camera_to_world,
                top_down, return_maps, s,
            )
            for image, d, s in zip(images, depths, scales, strict=True)
        ]  # fmt: skip
        results = self.detect_requests(requests)
        return results[0] if single else results

    def detect_requests(self, requests: Sequence[DetectRequest]) -> list[Detection]:
        """One network pass for several requests, each decoded with its own settings (the
        service batches concurrent requests this way); images are ``uint8 [H, W, 3]`` RGB."""
        if not requests:
            return []
        for request in requests:
            request.check()
        crop = self.input_crop.crop
        foregrounds = [request_foreground(r, crop) for r in requests]  # reused for openings
        batch, affines = self.preprocess(
            [r.rgb for r in requests], [r.depth for r in requests], foregrounds,
            [r.pixel_scale for r in requests],
        )  # fmt: skip
        outputs = self.network(batch)
        found = self._decode_requests(requests, outputs)
        return [
            self._result(request, outputs, index, affines[index], found[index], foregrounds[index])
            for index, request in enumerate(requests)
        ]

    def _decode_requests(self, requests, outputs) -> list[list[GraspDecoding]]:
        """Each request's decodings: one decode (one device transfer) per distinct setting."""
        found: list[list[GraspDecoding]] = [[] for _ in requests]
        groups: dict[tuple, list[int]] = {}
        for index, request in enumerate(requests):
            key = (decoded_count(request, self.settings), request.confidence_threshold)
            groups.setdefault(key, []).append(index)
        for (top_k, threshold), indices in groups.items():
            subset = outputs
            if len(indices) < len(requests):  # a copy only when settings differ in the batch
                picked = torch.tensor(indices, device=outputs.confidence.device)
                subset = type(outputs)(*(t.index_select(0, picked) for t in outputs))
            decodings = self._decoder(threshold).decode(subset, top_k)
            for index, decoded in zip(indices, decodings, strict=True):
                found[index] = decoded
        return found

    def _decoder(self, threshold: float | None) -> GraspDecoder:
        if threshold is None:
            return self.decoder
        return replace(self.decoder, confidence_threshold=float(threshold))

    def _result(self, request, outputs, index: int, affine, found, foreground=None) -> Detection:
        decoder = self._decoder(request.confidence_threshold)
        result = postprocess(request, found, affine, decoder, self.settings, foreground)
        if request.intrinsics is not None and request.depth is not None:
            intrinsics = parse_intrinsics(request.intrinsics)
            add_poses(
                result, np.asarray(request.depth), intrinsics, request.camera_to_world,
                request.top_down, self.gripper,
            )  # fmt: skip
        if request.return_maps:
            result.maps = decode_maps(outputs, index)
        return result
