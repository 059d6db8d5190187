"""Whole synthetic scenes: :func:`generate_scene` (one, by seed), :class:`SynthDataset` (many,
in memory) and :func:`open_synth_spec` (the ``synth:...`` dataset spec)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgdn.data.sample import GroundTruth, Sample
from sgdn.data.synth.config import STYLES, SynthConfig, scene_seed
from sgdn.data.synth.labelling import label_scene
from sgdn.data.synth.layout import layout_scene
from sgdn.data.synth.render import render_plain
from sgdn.data.synth.tabletop import render_tabletop


def generate_scene(
    seed: int, cfg: SynthConfig | None = None, image_id: str | None = None
) -> Sample:
    """One synthetic scene (:mod:`sgdn.data.synth`) of ``cfg`` (default :class:`SynthConfig`):
    a ``Sample`` with directional rectangles."""
    cfg = cfg or SynthConfig()
    rng = np.random.default_rng(int(seed))
    walls, objects, occupancy = layout_scene(cfg, rng)
    label, rects = label_scene(cfg, objects, occupancy)
    render = render_tabletop if cfg.style == "tabletop" else render_plain
    image, depth = render(cfg, rng, objects, walls, occupancy)
    mask = np.where(occupancy > 0, occupancy, 0).astype(np.int32)
    return Sample(
        image_id=image_id or f"synth_{int(seed)}",
        image=image,
        rectangles=rects,
        depth=depth,
        mask=mask,
        directional=True,
        label=label,
        object_id=None,
        source=f"synth seed {int(seed)}",
    )


class SynthDataset:
    """``num`` synthetic scenes generated in memory; scene ``i`` uses ``scene_seed(seed, i)``.

    Ground truth (directional rectangles) is computed once per scene and cached.
    Image ids are ``synth_<seed>_<i:06d>``.
    """

    name = "synth"

    def __init__(self, num: int, seed: int = 0, cfg: SynthConfig | None = None) -> None:
        if int(num) < 1:
            raise ValueError(f"a synthetic dataset needs at least one scene, got {num}")
        self.num, self.seed, self.cfg = int(num), int(seed), cfg or SynthConfig()
        self.image_ids = [f"synth_{self.seed}_{i:06d}" for i in range(self.num)]
        self.num_dropped_rectangles = 0
        self._truth: dict[str, GroundTruth] = {}

    def __len__(self) -> int:
        return self.num

    def __getitem__(self, index: int) -> Sample:
        if not -self.num <= index < self.num:
            raise IndexError(f"scene {index} of a synthetic dataset of {self.num}")
        index %= self.num
        sample = generate_scene(scene_seed(self.seed, index), self.cfg, self.image_ids[index])
        self._truth.setdefault(sample.image_id, GroundTruth(sample.rectangles, True))
        return sample

    def cache_key(self, index: int) -> str:
        """The scene's seed and every generation setting (scenes are deterministic)."""
        return f"synth|{scene_seed(self.seed, index)}|{self.cfg!r}"

    @property
    def gripper_base_px(self) -> float:
        """The labeller's triangle base ``d`` at this scene size (``cfg.gripper_px()``)."""
        return float(self.cfg.gripper_px().base_px)

    def object_id(self, image_id: str) -> str:
        """Every scene holds its own random objects: the object id is the image id."""
        return image_id

    def ground_truth(self, image_id: str) -> GroundTruth:
        if image_id not in self._truth:
            self[self.image_ids.index(image_id)]
        return self._truth[image_id]


def open_synth_spec(path: str, cfg: SynthConfig | None = None) -> SynthDataset:
    """``N``, ``N:SEED``, ``N:SEED:SIZE`` or ``N:SEED:SIZE:STYLE`` (the part of ``synth:...``
    after the colon; STYLE one of :data:`STYLES`)."""
    fields = path.split(":")
    style = None
    if len(fields) == 4 and fields[3] in STYLES:
        style = fields.pop()
    try:
        values = [int(v) for v in fields]
    except ValueError:
        raise ValueError(
            f"synthetic dataset spec 'synth:{path}' must be synth:N, synth:N:SEED, "
            f"synth:N:SEED:SIZE or synth:N:SEED:SIZE:STYLE with integers and STYLE in {STYLES}"
        ) from None
    if not 1 <= len(values) <= 3:
        raise ValueError(f"synthetic dataset spec 'synth:{path}' has too many fields")
    cfg = cfg or SynthConfig()
    if style is not None:
        cfg = replace(cfg, style=style)
    if len(values) == 3:
        cfg = replace(cfg, image_size=values[2])
    return SynthDataset(values[0], values[1] if len(values) > 1 else 0, cfg)
