"""The Python API: images in, triangle grasps (and 7D poses) in original pixels out.

>>> detector = GraspDetector.from_checkpoint("demo_out/checkpoint.pt")  # doctest: +SKIP
>>> result = detector.detect("scene.png", top_k=5)  # doctest: +SKIP
>>> result.best  # TriangleGrasp in the image's own pixels, or None  # doctest: +SKIP

Images are ``uint8 [H, W, 3]`` RGB numpy arrays or paths of image files (read with OpenCV and
converted from BGR). Each image is cropped and resized to the network input with the
evaluation transform (a label-free crop, :func:`sgdn.data.crops.eval_affine`), decoded by
a :class:`sgdn.decoding.GraspDecoder` and mapped back with the inverse affine, so every grasp is
in the original image's pixel coordinates (``x`` = column, ``y`` = row, ``theta`` radians
counter-clockwise on screen towards the single finger, ``width`` pixels, ``base`` = the
gripper's ``d`` in original pixels, the value the model was validated with).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgdn.checkpoint import load_model
from sgdn.data.crops import TableForeground, eval_affine, table_foreground
from sgdn.data.warp import warp_image
from sgdn.decoding import GraspDecoder, GraspDecoding, decode_maps
from sgdn.detect.inputs import ImageInput, load_rgb, parse_intrinsics
from sgdn.detect.onnx_runtime import CONFIG_KEY, OnnxNetwork
from sgdn.detect.opening import (
    DEFAULT_OPENING,
    OPENINGS,
    clear_fingers,
    clear_object,
    fingers_clear,
)
from sgdn.detect.tta import averaged_network, check_angle_bins
from sgdn.geometry import TriangleGrasp
from sgdn.gripper import Gripper
from sgdn.pose import GripperPose, grasp_to_pose
from sgdn.runtime import PRECISIONS, autocast, resolve_device, resolve_dtype

# --- results --------------------------------------------------------------------------------


@dataclass
class Detection:
    """Detections of one image, in its original pixel coordinates.

    * ``grasps``: best first (one for ``top_k=1``, up to ``top_k`` peaks otherwise); empty when
      no pixel exceeds the confidence threshold ("no grasp");
    * ``angles``: per grasp, every likely direction at its point (radians, best first);
    * ``poses``: per grasp, its :class:`~sgdn.pose.GripperPose`, or None where it could not be
      computed (``pose_errors`` says why); None when no depth/intrinsics were given;
    * ``affine``: the 2x3 map from original to network-input pixels;
    * ``maps``: when requested, ``{"confidence", "angle", "width"}`` float arrays at the
      network input (grasp probability, most probable angle in radians, width in pixels).
    """

    grasps: list[TriangleGrasp]
    angles: list[tuple[float, ...]]
    image_size: tuple[int, int]  # (height, width)
    affine: np.ndarray
    poses: list[GripperPose | None] | None = None
    pose_errors: list[str | None] | None = None
    maps: dict[str, np.ndarray] | None = None

    @property
    def best(self) -> TriangleGrasp | None:
        """The most confident grasp, or None when there is none."""
        return self.grasps[0] if self.grasps else None

    def as_dict(self) -> dict:
        """JSON-friendly form (grasps as PRED.json records, poses as :meth:`GripperPose.as_dict`)."""
        out: dict[str, Any] = {
            "image_size": {"height": self.image_size[0], "width": self.image_size[1]},
            "grasps": [g.as_dict() for g in self.grasps],
            "angles": [list(a) for a in self.angles],
            "affine": np.asarray(self.affine, np.float64).tolist(),
        }
        if self.poses is not None:
            out["poses"] = [p.as_dict() if p is not None else None for p in self.poses]
            out["pose_errors"] = self.pose_errors
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Detection:
        """Inverse of :meth:`as_dict` (and of the service's answer, which has its keys)."""
        size = data["image_size"]
        grasps = [TriangleGrasp.from_dict(g) for g in data["grasps"]]
        poses = None
        if data.get("poses") is not None:
            poses = [
                None if p is None else GripperPose.from_dict(p, g)
                for p, g in zip(data["poses"], grasps, strict=True)
            ]
        return cls(
            grasps=grasps,
            angles=[tuple(a) for a in data.get("angles", [[] for _ in grasps])],
            image_size=(int(size["height"]), int(size["width"])),
            affine=np.asarray(data["affine"], np.float64),
            poses=poses,
            pose_errors=data.get("pose_errors"),
        )


DIRECTION_FLOOR = 0.05
"""The default :attr:`GraspDetector.direction_floor`: when candidates are checked, a peak's
directions are the angle classes more probable than this (README "Simulated grasp trials",
one-way scenes, a demo checkpoint: 67 % at 0.05 and at 0, 65 % at 0.2, 42 % at 0.5, the likely
directions alone)."""


def eval_scale(cfg: Any) -> float:
    """The evaluation resize of an experiment, the one its validation used
    (``data.augment.scale``: 1.0 for the paper's 320 px crops of Cornell)."""
    return float(cfg.data.augment.scale)


@dataclass
class DetectRequest:
    """One image to detect in, with its own settings (see :meth:`GraspDetector.detect`).

    ``rgb`` is ``uint8 [H, W, 3]``; ``depth`` ``float [H, W]`` metres and ``intrinsics``
    ``(fx, fy, cx, cy)`` give 7D poses; ``confidence_threshold`` None keeps the model's.
    """

    rgb: np.ndarray
    depth: np.ndarray | None = None
    intrinsics: Any = None
    top_k: int = 1
    confidence_threshold: float | None = None
    camera_to_world: np.ndarray | None = None
    top_down: bool = False
    return_maps: bool = False


class GraspDetector:
    """A trained SGDN model wrapped for inference on images of any size.

    ``model`` maps float ``[B, 3, S, S]`` RGB in ``[0, 1]`` to ``GraspOutputs``; ``input_size``
    is ``S``; ``crop`` is the label-free evaluation crop (``"center"`` or ``"object"``) and
    ``scale`` the resize applied before it (:func:`sgdn.data.crops.eval_affine`: an
    ``S x S`` window of ``S / scale`` original pixels). ``decoder`` (a
    :class:`~sgdn.decoding.GraspDecoder`: confidence threshold, peak distance, triangle base in
    original pixels) turns the maps into grasps; ``confidence_threshold``, ``min_distance`` and
    ``base_px`` build one when it is not given. ``dtype`` is the precision
    (:data:`sgdn.runtime.DTYPES`; ``"auto"``: bf16 where the hardware computes it natively, else
    fp32): on a CPU bf16 runs bf16 weights in channels-last, on a GPU autocast; an ONNX model
    (:class:`~sgdn.detect.onnx_runtime.OnnxNetwork`) runs in the precision of its file (fp32 or int8).
    ``channels_last`` sets the memory format (default: with bf16 weights). ``compile`` runs the
    network through ``torch.compile`` (inductor): faster per call, but the first call compiles
    for minutes on a CPU, so it pays off only in a long-running process (``sgdn serve
    --compile``), never in a one-shot command. ``gripper``
    (:class:`~sgdn.gripper.Gripper`, metres) makes grasps with a 7D pose carry the physical
    base at their depth, and refuses poses that need more than its stroke (:mod:`sgdn.pose`: which
    ``d`` wins). ``opening`` says where a grasp's width comes from: ``"fingers"`` (default) the
    width head's, widened where an image's depth shows the object under the grasp to be wider
    along the closing line and then until no fingertip lands on it
    (:func:`sgdn.detect.opening.clear_fingers`; no depth, no change), ``"depth"`` the closing
    line only (:func:`sgdn.detect.opening.clear_object`), ``"network"`` the width head's
    alone. ``candidates`` > 1 (default 1: the paper's most confident point): for an image with
    depth, that many grasp-probability peaks are decoded, each with every direction whose
    angle class is more probable than ``direction_floor`` (:data:`DIRECTION_FLOOR`; at least
    the most probable one; 0.5: the likely ones alone), and the grasps whose fingertips land
    on nothing above the table (:func:`sgdn.detect.opening.fingers_clear`, the gripper opening
    ``clearance_px`` wider a side than the grasp) come first, each group by confidence, then
    by the direction's probability; ``top_k`` of them are kept, each with its point's likely
    directions as ``angles``. A direction the network gives 5 % can be the one that fits: in
    the one-way trials (a wall beside the object) the likely direction's fingertips land on
    the wall in most scenes. ``tta`` (:data:`sgdn.detect.tta.TTA_MODES`, default ``"none"``)
    averages the maps of turned and mirrored copies of each input: ``"rot4"`` costs four
    network passes, ``"d4"`` eight (README "Real photos" has what they measured).

    Use :meth:`from_checkpoint` or :meth:`from_config` for a trained model: they take every
    setting from the model's config, as its validation did.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        input_size: int,
        crop: str = "center",
        scale: float = 1.0,
        device: str | torch.device = "cpu",
        decoder: GraspDecoder | None = None,
        long_side: int | None = None,
        config: Any = None,
        dtype: str = "auto",
        channels_last: bool | None = None,
        gripper: Gripper | None = None,
        compile: bool = False,
        opening: str = DEFAULT_OPENING,
        candidates: int = 1,
        clearance_px: float = 0.0,
        direction_floor: float = DIRECTION_FLOOR,
        tta: str = "none",
        **decoder_settings: Any,
    ):
        if opening not in OPENINGS:
            raise ValueError(f"opening must be one of {OPENINGS}, got {opening!r}")
        if not (isinstance(candidates, int) and candidates >= 1):
            raise ValueError(f"candidates must be an integer >= 1, got {candidates!r}")
        if not (math.isfinite(clearance_px) and clearance_px >= 0):
            raise ValueError(f"clearance_px must be >= 0 pixels, got {clearance_px!r}")
        if not 0 <= direction_floor < 1:
            raise ValueError(f"direction_floor must be in [0, 1), got {direction_floor!r}")
        self._averaged = averaged_network(self._forward, tta)  # refuses an unknown mode
        if config is not None:
            check_angle_bins(tta, config.model.num_angle_bins)
        self._tta = tta
        self.direction_floor = float(direction_floor)
        self.opening = opening
        self.candidates = candidates
        self.clearance_px = float(clearance_px)
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.backend = "onnxruntime" if isinstance(model, OnnxNetwork) else "torch"
        self.input_size = int(input_size)
        self.crop = crop
        self.scale = float(scale)
        self.long_side = long_side
        if decoder is not None and decoder_settings:
            raise ValueError(f"pass a decoder or {sorted(decoder_settings)}, not both")
        self.decoder = decoder or GraspDecoder(**decoder_settings)
        self.config = config
        self.dtype = self._check_dtype(dtype)
        # bf16 on a CPU: bf16 weights and channels-last (oneDNN's fast path); on a GPU autocast
        self._weights_dtype = None
        if self.backend == "torch" and self.device.type == "cpu" and self.dtype != "fp32":
            self._weights_dtype = PRECISIONS[self.dtype]
            self.model = self.model.to(self._weights_dtype)
        if channels_last is None:
            channels_last = self._weights_dtype is not None
        self.channels_last = bool(channels_last) and self.backend == "torch"
        if self.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.gripper = gripper
        self.compiled = bool(compile) and self.backend == "torch"
        if self.compiled:  # inductor: compiles on the first call (a minute or more on a CPU)
            self.model = torch.compile(self.model)

    def _check_dtype(self, dtype: str) -> str:
        """The precision to run: ``dtype`` resolved (``"auto"``), checked against the backend."""
        if self.backend == "onnxruntime":  # the file decides: fp32, or int8 when quantised
            stored = self.model.dtype
            if dtype not in ("auto", stored):
                raise ValueError(
                    f"{self.model.path} is a {stored} ONNX model; it cannot run {dtype}"
                )
            return stored
        dtype = resolve_dtype(dtype, self.device)
        if dtype == "int8":
            raise ValueError(
                "int8 runs a quantised ONNX model: sgdn export --checkpoint CKPT --format onnx "
                "--quantize int8 --calibration SPEC --out model.onnx, then use model.onnx as the "
                "checkpoint"
            )
        return dtype

    @property
    def tta(self) -> str:
        """The test-time copies averaged (:data:`sgdn.detect.tta.TTA_MODES`), fixed at build."""
        return self._tta

    @property
    def precision(self) -> str:
        """The precision the network runs in (``fp32``, ``bf16``, ``fp16`` or ``int8``)."""
        return self.dtype

    @classmethod
    def from_config(
        cls,
        cfg: Any,
        model: torch.nn.Module | None = None,
        device: str | torch.device = "cpu",
        **overrides: Any,
    ) -> GraspDetector:
        """The detector of an experiment config: its model (random weights when ``model`` is
        None), input size, evaluation crop and scale (``data.augment.scale``), and its
        :meth:`GraspDecoder.from_config` (threshold, triangle base). ``overrides`` replace any of
        them: ``crop``, ``scale``, ``dtype``, ``channels_last``, ``gripper``, ``opening``,
        ``candidates``, ``clearance_px``, ``direction_floor``, ``tta``, ``confidence_threshold``,
        ``min_distance``, ``base_px``, ``sigma``, ``min_opening_px``, ``point_score``.
        """
        decoder_keys = (
            "confidence_threshold",
            "min_distance",
            "base_px",
            "sigma",
            "min_opening_px",
            "point_score",
        )
        decoder = GraspDecoder.from_config(
            cfg, **{k: overrides.pop(k) for k in decoder_keys if k in overrides}
        )
        if model is None:
            from dataclasses import replace

            from sgdn.model import build_model

            model = build_model(replace(cfg.model, pretrained=None, backbone_weights=None))
        settings = {
            "crop": cfg.data.eval_crop,
            "scale": eval_scale(cfg),
            "long_side": cfg.data.augment.long_side,
            **overrides,
        }
        return cls(
            model, cfg.model.input_size, device=resolve_device(str(device)), decoder=decoder,
            config=cfg, **settings,
        )  # fmt: skip

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str | torch.device = "cpu", **overrides: Any
    ) -> GraspDetector:
        """Load a checkpoint written by ``sgdn train`` / ``sgdn demo`` (weights_only), or an ONNX
        file written by ``sgdn export`` (run by ONNX Runtime on the CPU, fp32 or int8), and
        build :meth:`from_config` of its stored config (``overrides`` as there)."""
        if Path(path).suffix.lower() == ".onnx":
            cpu = torch.device("cpu") if str(device) == "auto" else resolve_device(str(device))
            return cls._from_onnx(Path(path), cpu, overrides)
        device = resolve_device(str(device))
        model, cfg = load_model(path, device=device)
        return cls.from_config(cfg, model, device=device, **overrides)

    @classmethod
    def _from_onnx(cls, path: Path, device: torch.device, overrides: dict) -> GraspDetector:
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
        cfg = config_from_dict(json.loads(network.metadata[CONFIG_KEY]))
        return cls.from_config(cfg, network, device=device, **overrides)

    @classmethod
    def from_pretrained(
        cls, name: str, device: str | torch.device = "cpu", **overrides: Any
    ) -> GraspDetector:
        """A model that ships with sgdn, by name (:func:`sgdn.pretrained.available`; its file
        is checked against its sha256 first); ``overrides`` as in :meth:`from_config`.

        >>> detector = GraspDetector.from_pretrained("tabletop-small")  # doctest: +SKIP
        """
        from sgdn.pretrained import model_path

        return cls.from_checkpoint(model_path(name), device=device, **overrides)

    @property
    def confidence_threshold(self) -> float:
        return self.decoder.confidence_threshold

    @property
    def min_distance(self) -> int:
        return self.decoder.min_distance

    @property
    def base_px(self) -> float:
        """The triangle base ``d`` of every detected grasp, in original-image pixels."""
        return self.decoder.base_px

    @property
    def num_angle_bins(self) -> int | None:
        cfg = self.config
        return cfg.model.num_angle_bins if cfg is not None else None

    # -- stages ------------------------------------------------------------------------------

    def preprocess(
        self,
        images: Sequence[np.ndarray],
        depths: Sequence[np.ndarray | None] | None = None,
        foregrounds: Sequence[TableForeground | None] | None = None,
    ) -> tuple[torch.Tensor, list[np.ndarray]]:
        """Crop/resize RGB uint8 images to a float batch ``[B, 3, S, S]`` in [0, 1] on the device,
        and the affines (original -> input pixels). ``depths`` (metres, one per image or None)
        help the ``"object"`` crop find the table plane; ``foregrounds`` are their
        :func:`~sgdn.data.crops.table_foreground` where the caller has found them already."""
        affines, warped = [], []
        depths = [None] * len(images) if depths is None else list(depths)
        foregrounds = [None] * len(images) if foregrounds is None else list(foregrounds)
        for image, depth, found in zip(images, depths, foregrounds, strict=True):
            affine = np.asarray(
                eval_affine(
                    image, self.input_size, self.crop, self.scale, depth=depth,
                    long_side=self.long_side, foreground=found,
                ),
                np.float64,
            )  # fmt: skip
            affines.append(affine)
            warped.append(warp_image(image, affine, self.input_size))
        batch = torch.from_numpy(np.stack(warped)).to(self.device).permute(0, 3, 1, 2)
        return batch.float().div_(255.0), affines

    @torch.inference_mode()
    def network(self, batch: torch.Tensor) -> Any:
        """The model's ``GraspOutputs`` for an input batch (autocast for bf16 / fp16), averaged
        over the turned and mirrored copies of :attr:`tta` (:mod:`sgdn.detect.tta`)."""
        return self._averaged(batch)

    def _forward(self, batch: torch.Tensor) -> Any:
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        if self._weights_dtype is not None:
            return self.model(batch.to(self._weights_dtype))
        if self.backend == "onnxruntime":
            return self.model(batch)
        with autocast(self.device, PRECISIONS[self.dtype]):
            return self.model(batch)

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
    ) -> Detection | list[Detection]:
        """Detect grasps in one image (array or path) or a batch (list, or ``[B, H, W, 3]``).

        Returns one :class:`Detection` for one image, a list for a batch. ``depth`` (``float
        [H, W]`` metres, one per image) helps the ``"object"`` crop find the table; with
        ``intrinsics`` too (``(fx, fy, cx, cy)`` of the original image), every grasp also gets
        a 7D pose (:func:`sgdn.pose.grasp_to_pose`).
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
        depths = self._depth_list(depth, len(images), single)
        intr = parse_intrinsics(intrinsics) if intrinsics is not None else None
        requests = [
            DetectRequest(
                image, d, intr if d is not None else None, top_k, None, camera_to_world,
                top_down, return_maps,
            )
            for image, d in zip(images, depths, strict=True)
        ]  # fmt: skip
        results = self.detect_requests(requests)
        return results[0] if single else results

    def detect_requests(self, requests: Sequence[DetectRequest]) -> list[Detection]:
        """One network pass for several requests, each decoded with its own settings (the
        service batches concurrent requests this way); images are ``uint8 [H, W, 3]`` RGB."""
        if not requests:
            return []
        foregrounds = [self._foreground(r) for r in requests]  # the crop's, reused for openings
        batch, affines = self.preprocess(
            [r.rgb for r in requests], [r.depth for r in requests], foregrounds
        )
        outputs = self.network(batch)
        found: list[list[GraspDecoding]] = [[] for _ in requests]
        groups: dict[tuple, list[int]] = {}  # one decode (one device transfer) per setting
        for index, request in enumerate(requests):
            groups.setdefault((self._decoded(request), request.confidence_threshold), []).append(
                index
            )
        for (top_k, threshold), indices in groups.items():
            decoder = self._decoder(threshold)
            subset = outputs
            if len(indices) < len(requests):  # a copy only when settings differ in the batch
                picked = torch.tensor(indices, device=batch.device)
                subset = type(outputs)(*(t.index_select(0, picked) for t in outputs))
            for index, decodings in zip(indices, decoder.decode(subset, top_k), strict=True):
                found[index] = decodings
        return [
            self._result(request, outputs, index, affines[index], found[index], foregrounds[index])
            for index, request in enumerate(requests)
        ]

    def _foreground(self, request: DetectRequest) -> TableForeground | None:
        """The table foreground of a request's depth, when the ``object`` crop needs it and the
        depth has the image's size; openings cleared from depth reuse it. Otherwise None: the
        openings then find it themselves, only where there are grasps to widen (found once in
        :meth:`_result` when candidates are checked too)."""
        depth = request.depth
        if depth is None or self.crop != "object":
            return None
        if np.shape(depth)[:2] != request.rgb.shape[:2]:
            return None
        return table_foreground(depth)

    def _decoder(self, threshold: float | None) -> GraspDecoder:
        if threshold is None:
            return self.decoder
        return replace(self.decoder, confidence_threshold=float(threshold))

    def _decoded(self, request: DetectRequest) -> int:
        """How many grasps to decode for ``request``: its ``top_k``, or :attr:`candidates`
        peaks when there are more of them and a depth map to check them against."""
        if self.candidates > request.top_k and request.depth is not None:
            return self.candidates
        return request.top_k

    def _directions(self, decoding: GraspDecoding, affine) -> tuple[float, ...]:
        """A candidate peak's directions to check (original image), most probable first: every
        class above :attr:`direction_floor`, at least the most probable one."""
        ranked = zip(decoding.ranked_angles, decoding.ranked_scores, strict=True)
        kept = [a for a, p in ranked if p > self.direction_floor] or decoding.ranked_angles[:1]
        return GraspDecoder.angles_in_original(decoding, kept, affine)

    def _result(self, request, outputs, index: int, affine, found, foreground=None) -> Detection:
        decoder = self._decoder(request.confidence_threshold)
        mapped = [decoder.to_original(d, affine) for d in found]
        grasps, angles = [grasp for grasp, _ in mapped], [a for _, a in mapped]
        checked = self._decoded(request) > request.top_k  # candidates to check on the depth
        if checked:  # every possible direction of every peak, most probable first
            pairs = [
                (replace(g, theta=t), a)
                for d, (g, a) in zip(found, mapped, strict=True)
                for t in (g.theta, *self._directions(d, affine)[1:])
            ]
            grasps, angles = [g for g, _ in pairs], [a for _, a in pairs]
        shape = request.rgb.shape[:2]
        if checked and foreground is None and np.shape(request.depth)[:2] == shape:
            foreground = table_foreground(request.depth)  # once, for the openings and the check
        if self.opening != "network":
            clear = clear_object if self.opening == "depth" else clear_fingers
            grasps = clear(grasps, request.depth, shape, foreground)
        if checked:  # the clear ones first, each group by confidence
            free = fingers_clear(grasps, request.depth, shape, foreground, self.clearance_px)
            order = sorted(range(len(grasps)), key=lambda i: not free[i])[: request.top_k]
            grasps, angles = [grasps[i] for i in order], [angles[i] for i in order]
        result = Detection(grasps, angles, shape, affine)
        if request.intrinsics is not None and request.depth is not None:
            intrinsics = parse_intrinsics(request.intrinsics)
            self._add_poses(
                result, np.asarray(request.depth), intrinsics, request.camera_to_world,
                request.top_down,
            )  # fmt: skip
        if request.return_maps:
            result.maps = decode_maps(outputs, index)
        return result

    # -- helpers -----------------------------------------------------------------------------

    @staticmethod
    def _depth_list(depth: Any, count: int, single: bool) -> list[np.ndarray | None]:
        if depth is None:
            return [None] * count
        if single:
            return [np.asarray(depth)]
        if isinstance(depth, np.ndarray) and depth.ndim == 3:
            depth = list(depth)
        if not isinstance(depth, list | tuple) or len(depth) != count:
            raise ValueError(f"a batch of {count} images needs a list of {count} depth maps")
        return [None if d is None else np.asarray(d) for d in depth]

    def _add_poses(self, result, depth, intrinsics, camera_to_world, top_down) -> None:
        """7D poses of ``result``'s grasps; with :attr:`gripper` each grasp with a pose takes
        the gripper's physical base."""
        if depth.shape[:2] != tuple(result.image_size):
            raise ValueError(
                f"depth map shape {depth.shape} does not match the image {tuple(result.image_size)}"
            )
        poses, errors = [], []
        for index, grasp in enumerate(result.grasps):
            try:
                pose = grasp_to_pose(
                    grasp, depth, intrinsics, camera_to_world, top_down, gripper=self.gripper
                )
            except ValueError as error:  # per grasp: missing depth, opening beyond the stroke
                poses.append(None)
                errors.append(str(error))
                continue
            poses.append(pose)
            errors.append(None)
            result.grasps[index] = pose.grasp
        result.poses, result.pose_errors = poses, errors
