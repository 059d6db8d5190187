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

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgdn.checkpoint import load_model
from sgdn.data.crops import eval_affine
from sgdn.data.warp import warp_image
from sgdn.decoding import GraspDecoder, GraspDecoding, decode_maps
from sgdn.detect.inputs import ImageInput, load_rgb, parse_intrinsics
from sgdn.geometry import TriangleGrasp
from sgdn.pose import GripperPose, GripperSize, grasp_to_pose
from sgdn.runtime import PRECISIONS, autocast, resolve_device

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
        }
        if self.poses is not None:
            out["poses"] = [p.as_dict() if p is not None else None for p in self.poses]
            out["pose_errors"] = self.pose_errors
        return out


def eval_scale(cfg: Any) -> float:
    """The evaluation resize of an experiment, the one its validation used
    (``data.augment.scale``: 1.0 for the paper's 320 px crops of Cornell)."""
    return float(cfg.data.augment.scale)


class GraspDetector:
    """A trained SGDN model wrapped for inference on images of any size.

    ``model`` maps float ``[B, 3, S, S]`` RGB in ``[0, 1]`` to ``GraspOutputs``; ``input_size``
    is ``S``; ``crop`` is the label-free evaluation crop (``"center"`` or ``"object"``) and
    ``scale`` the resize applied before it (:func:`sgdn.data.crops.eval_affine`: an
    ``S x S`` window of ``S / scale`` original pixels). ``decoder`` (a
    :class:`~sgdn.decoding.GraspDecoder`: confidence threshold, peak distance, triangle base in
    original pixels) turns the maps into grasps; ``confidence_threshold``, ``min_distance`` and
    ``base_px`` build one when it is not given. ``precision`` (``fp32``, ``bf16``, ``fp16``)
    runs the network under autocast; ``channels_last`` sets the memory format. ``gripper``
    (:class:`~sgdn.pose.GripperSize`, metres) makes grasps with a 7D pose carry the physical
    base at their depth, and refuses poses that need more than its stroke (see there which
    ``d`` wins).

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
        precision: str = "fp32",
        channels_last: bool = False,
        gripper: GripperSize | None = None,
        **decoder_settings: Any,
    ):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.input_size = int(input_size)
        self.crop = crop
        self.scale = float(scale)
        self.long_side = long_side
        if decoder is not None and decoder_settings:
            raise ValueError(f"pass a decoder or {sorted(decoder_settings)}, not both")
        self.decoder = decoder or GraspDecoder(**decoder_settings)
        self.config = config
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
        self.precision = precision
        self.channels_last = bool(channels_last)
        if self.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.gripper = gripper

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
        them: ``crop``, ``scale``, ``precision``, ``channels_last``, ``gripper``,
        ``confidence_threshold``, ``min_distance``, ``base_px``.
        """
        decoder_keys = ("confidence_threshold", "min_distance", "base_px")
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
        """Load a checkpoint written by ``sgdn train`` / ``sgdn demo`` (weights_only) and build
        :meth:`from_config` of its stored config (``overrides`` as there)."""
        device = resolve_device(str(device))
        model, cfg = load_model(path, device=device)
        return cls.from_config(cfg, model, device=device, **overrides)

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
        self, images: Sequence[np.ndarray], depths: Sequence[np.ndarray | None] | None = None
    ) -> tuple[torch.Tensor, list[np.ndarray]]:
        """Crop/resize RGB uint8 images to a float batch ``[B, 3, S, S]`` in [0, 1] on the device,
        and the affines (original -> input pixels). ``depths`` (metres, one per image or None)
        help the ``"object"`` crop find the table plane."""
        affines, warped = [], []
        depths = [None] * len(images) if depths is None else list(depths)
        for image, depth in zip(images, depths, strict=True):
            affine = np.asarray(
                eval_affine(
                    image, self.input_size, self.crop, self.scale, depth=depth,
                    long_side=self.long_side,
                ),
                np.float64,
            )  # fmt: skip
            affines.append(affine)
            warped.append(warp_image(image, affine, self.input_size))
        batch = torch.from_numpy(np.stack(warped)).to(self.device).permute(0, 3, 1, 2)
        return batch.float().div_(255.0), affines

    @torch.inference_mode()
    def network(self, batch: torch.Tensor) -> Any:
        """The model's ``GraspOutputs`` for an input batch (autocast for bf16 / fp16)."""
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        with autocast(self.device, PRECISIONS[self.precision]):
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
        batch, affines = self.preprocess(images, depths)
        outputs = self.network(batch)
        decoded = self.decode(outputs, top_k)
        results = []
        for index, (image, affine, found) in enumerate(zip(images, affines, decoded, strict=True)):
            mapped = [self.decoder.to_original(d, affine) for d in found]
            grasps = [grasp for grasp, _ in mapped]
            angles = [angles for _, angles in mapped]
            result = Detection(grasps, angles, image.shape[:2], affine)
            if intr is not None and depths[index] is not None:
                self._add_poses(result, depths[index], intr, camera_to_world, top_down)
            if return_maps:
                result.maps = decode_maps(outputs, index)
            results.append(result)
        return results[0] if single else results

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
