"""What a policy sees: the top camera's RGB and metric depth, with a camera's noise.

The sensor model is the synthetic scenes' (:mod:`sgdn.data.synth`): a slight blur (a camera
is not a perfect rasteriser), ``rgb_noise`` grey levels of pixel noise and ``depth_noise_m`` of
depth noise, drawn from the trial's generator. The segmentation mask is ground truth and is
kept only for the oracle (:meth:`Observation.without_truth` drops it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sgdn.sim.world import World


@dataclass(frozen=True)
class Observation:
    """One top-down RGB-D picture.

    * ``rgb``: ``uint8 [H, W, 3]``; ``depth``: ``float32 [H, W]`` metres along the optical axis;
    * ``intrinsics``: ``(fx, fy, cx, cy)`` pixels; ``camera_to_world``: ``4 x 4`` from the
      OpenCV camera frame (x right, y down, z forward) to the world (z up, table at 0);
    * ``mask``: ``int32 [H, W]`` object ids (0 table, walls, clutter), or None for policies
      that must not see the simulator's ground truth.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: tuple[float, float, float, float]
    camera_to_world: np.ndarray
    mask: np.ndarray | None = None

    def without_truth(self) -> Observation:
        return replace(self, mask=None)


def observe(world: World, rng: np.random.Generator) -> Observation:
    """Render the top camera and apply the sensor model (module doc)."""
    import cv2

    images = world.top_images()
    camera = world.settings.camera
    rgb = cv2.GaussianBlur(images.rgb.astype(np.float32), (3, 3), 0.7)
    if camera.rgb_noise:
        rgb += rng.normal(0.0, camera.rgb_noise, rgb.shape).astype(np.float32)
    depth = images.depth.copy()
    if camera.depth_noise_m:
        depth += rng.normal(0.0, camera.depth_noise_m, depth.shape).astype(np.float32)
    return Observation(
        rgb=np.clip(rgb, 0, 255).astype(np.uint8),
        depth=depth.astype(np.float32),
        intrinsics=world.settings.intrinsics,
        camera_to_world=world.camera_to_world(),
        mask=images.mask,
    )
