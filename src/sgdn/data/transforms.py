"""The train and eval pipelines: ``transform(sample, rng) -> Sample`` (paper section V-A).

Transforms move image, depth, mask, label and rectangles together: each picks one affine
(:mod:`sgdn.data.affine`) and warps every field of the sample with it (:mod:`sgdn.data.warp`),
recording it in ``sample.affine`` (original pixel -> output pixel).

* :func:`build_train_transform` (:class:`sgdn.config.AugmentConfig`): crop centred on the mean
  of the labelled grasp pixels (or the image centre), random rotation in ``[0, 2*pi)`` about the
  crop centre, random zoom about it, optional horizontal flip and colour jitter.
* :func:`build_eval_transform` never augments; its crop is label-free unless asked
  (:func:`sgdn.data.crops.eval_affine`).

Inference does not use this module: :class:`sgdn.detect.detector.GraspDetector` calls
:func:`~sgdn.data.crops.eval_affine` and :func:`~sgdn.data.warp.warp_image` directly.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgdn.config import AugmentConfig
from sgdn.data.affine import similarity_affine
from sgdn.data.crops import EVAL_CROPS, eval_affine, image_scale, label_center
from sgdn.data.sample import Sample
from sgdn.data.warp import apply_affine
from sgdn.geometry import TWO_PI


def color_jitter(image: np.ndarray, strength: float, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, contrast and saturation factors in ``[1 - s, 1 + s]`` (uint8 RGB)."""
    if strength <= 0:
        return image
    img = image.astype(np.float32)
    brightness, contrast, saturation = rng.uniform(1 - strength, 1 + strength, size=3)
    gray = img @ np.array([0.299, 0.587, 0.114], np.float32)
    img = gray[..., None] + (img - gray[..., None]) * saturation
    img = (img - gray.mean()) * contrast + gray.mean()
    return np.clip(img * brightness, 0, 255).astype(np.uint8)


def blur_and_noise(
    image: np.ndarray, max_sigma: float, max_noise: float, rng: np.random.Generator
) -> np.ndarray:
    """A camera's defocus and sensor noise: for half the images a Gaussian blur of sigma in
    ``[0, max_sigma]`` pixels, then Gaussian noise of std in ``[0, max_noise]`` grey levels."""
    import cv2

    img = image
    if max_sigma > 0 and rng.random() < 0.5:
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.1, max_sigma)))
    if max_noise > 0:
        noise = rng.normal(0.0, float(rng.uniform(0, max_noise)), img.shape)
        img = np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
    return img


class TrainTransform:
    """``transform(sample, rng) -> Sample``: the random training augmentation of a config."""

    def __init__(self, cfg: AugmentConfig) -> None:
        self.cfg = cfg

    def affine(self, sample: Sample, rng: np.random.Generator) -> np.ndarray:
        cfg = self.cfg
        image = sample.image
        center = label_center(sample) if cfg.center == "label" else None
        if center is None:
            center = ((image.shape[1] - 1) / 2.0, (image.shape[0] - 1) / 2.0)
        if cfg.translate_px:
            center = tuple(np.asarray(center) + rng.uniform(-cfg.translate_px, cfg.translate_px, 2))
        angle = float(rng.uniform(0.0, TWO_PI)) if cfg.rotate else 0.0
        zoom = float(rng.uniform(*cfg.zoom_range))
        flip = bool(cfg.hflip and rng.random() < 0.5)
        out_center = ((cfg.crop_size - 1) / 2.0, (cfg.crop_size - 1) / 2.0)
        scale = image_scale(image.shape, cfg.scale, cfg.long_side, sample.pixel_scale)
        return similarity_affine(center, out_center, angle, zoom * scale, flip)

    def __call__(self, sample: Sample, rng: np.random.Generator | None = None) -> Sample:
        rng = np.random.default_rng() if rng is None else rng
        out = apply_affine(sample, self.affine(sample, rng), self.cfg.crop_size)
        if self.cfg.color_jitter:
            out = replace(out, image=color_jitter(out.image, self.cfg.color_jitter, rng))
        if self.cfg.blur or self.cfg.noise:
            out = replace(out, image=blur_and_noise(out.image, self.cfg.blur, self.cfg.noise, rng))
        return out


class EvalTransform:
    """``transform(sample, rng=None) -> Sample``: deterministic crop (see :func:`eval_affine`)."""

    def __init__(
        self, size: int, crop: str = "center", scale: float = 1.0, long_side: int | None = None
    ) -> None:
        if crop not in EVAL_CROPS:
            raise ValueError(f"eval crop must be one of {EVAL_CROPS}, got {crop!r}")
        self.size, self.crop, self.scale = int(size), crop, float(scale)
        self.long_side = long_side

    def __call__(self, sample: Sample, rng: np.random.Generator | None = None) -> Sample:
        affine = eval_affine(
            sample.image, self.size, self.crop, self.scale, sample=sample, depth=sample.depth,
            long_side=self.long_side, pixel_scale=sample.pixel_scale,
        )  # fmt: skip
        return apply_affine(sample, affine, self.size)


def build_train_transform(cfg: AugmentConfig) -> TrainTransform:
    """The training pipeline of ``cfg`` (random rotation, zoom, flip, jitter, blur, noise)."""
    return TrainTransform(cfg)


def build_eval_transform(
    size: int, crop: str = "center", scale: float = 1.0, long_side: int | None = None
) -> EvalTransform:
    """The evaluation pipeline: a ``size`` crop, never augmented (``crop`` in EVAL_CROPS);
    the ``"object"`` crop looks at the sample's depth where it has one."""
    return EvalTransform(size, crop, scale, long_side)
