"""Drawing the ``"plain"`` style: a textured table under uneven light, flat-coloured objects
with a shadow, walls; depth in metres with the table at ``camera_height_m``."""

from __future__ import annotations

import numpy as np

from sgdn.data.synth.config import SynthConfig
from sgdn.data.synth.shapes import draw_parts


def table_image(cfg: SynthConfig, rng: np.random.Generator) -> np.ndarray:
    """The textured, unevenly lit table as ``float32 [H, W, 3]`` RGB in 0-255 (no objects)."""
    import cv2

    size = cfg.image_size
    base = rng.uniform(60, 200, 3).astype(np.float32)
    coarse = rng.normal(0, 18 * cfg.texture, (6, 6, 1)).astype(np.float32)
    img = np.broadcast_to(base, (size, size, 3)).copy()
    img += cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)[..., None]
    if cfg.texture:
        grain = rng.normal(0, 8 * cfg.texture, (size // 4, size // 4)).astype(np.float32)
        img += cv2.resize(grain, (size, size), interpolation=cv2.INTER_LINEAR)[..., None]
    if cfg.lighting:
        gx, gy = rng.uniform(-0.25, 0.25, 2) * cfg.lighting
        ramp = np.linspace(-1, 1, size, dtype=np.float32)
        img *= (1 + gx * ramp[None, :, None] + gy * ramp[:, None, None]).clip(0.4, 1.6)
    return img


def object_colour(table_mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """An RGB object colour (``float32 (3,)``, 0-255) that stands out from the table's mean."""
    for _ in range(20):
        colour = rng.uniform(0, 255, 3)
        if abs(colour.mean() - table_mean.mean()) > 45 or np.abs(colour - table_mean).max() > 90:
            return colour.astype(np.float32)
    return (255 - table_mean).astype(np.float32)


def render_plain(cfg: SynthConfig, rng, objects, walls, occupancy):
    """RGB ``uint8 [H, W, 3]`` and depth ``float32 [H, W]`` (metres) of the ``"plain"`` style."""
    import cv2

    size = cfg.image_size
    img = table_image(cfg, rng)
    depth = np.full((size, size), cfg.camera_height_m, np.float32)
    table_mean = img.reshape(-1, 3).mean(axis=0)
    shadow_shift = rng.uniform(-3, 3, 2) * cfg.scale
    shade = np.zeros((size, size), np.uint8)
    for _, _, parts in objects:
        draw_parts(shade, parts, tuple(shadow_shift), 1)
    for x0, y0, x1, y1 in walls:
        shade[y0:y1, x0:x1] = 1
    np.multiply(img, 0.75, out=img, where=(shade > 0)[..., None])  # in place, no gather
    for x0, y0, x1, y1 in walls:
        img[y0:y1, x0:x1] = rng.uniform(150, 230, 3).astype(np.float32)
        depth[y0:y1, x0:x1] = cfg.camera_height_m - 0.12
    for obj_id, _, _parts in objects:
        inside = occupancy == obj_id
        colour = object_colour(table_mean, rng)
        height = rng.uniform(0.02, 0.08)
        np.copyto(img, colour, where=inside[..., None])
        depth[inside] = cfg.camera_height_m - height
    # soft edges and a little blur: the camera is not a perfect rasteriser
    img = cv2.GaussianBlur(img, (3, 3), 0.7)
    if cfg.noise:
        img += rng.normal(0, cfg.noise, img.shape).astype(np.float32)
    depth += rng.normal(0, 0.001, depth.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), depth
