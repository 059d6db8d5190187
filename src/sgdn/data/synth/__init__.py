"""Synthetic top-down table scenes: the project's embedded default data.

An overhead camera looks at a textured table under varying light, with one to several objects:
bars, boxes, discs (any grasp angle), L and T shapes, mug-like shapes with a handle, optional
walls along the image border, and objects placed near walls or near each other so that only
one direction fits. Each scene has RGB, depth (metres; the table at ``camera_height_m``) and an
object-id mask, a triangle label from the geometric labeller (:mod:`sgdn.data.labeller`) and
**directional** ground-truth rectangles ``[x, y, theta, opening, base]`` (a grasp feasible in
both directions gives two rows, ``theta`` and ``theta + pi``).

Sizes are given for 320 x 320 scenes and scale with ``image_size / 320``: a smaller scene is
the same table seen from farther away (the gripper's base ``d`` too, unless ``base_px`` is set).

Scenes are deterministic per seed: :func:`generate_scene` ``(seed, cfg)``;
:class:`SynthDataset` ``(num, seed, cfg)`` gives scene ``i`` the seed
:func:`scene_seed` ``(seed, i)``. Dataset spec: ``synth:N`` or ``synth:N:SEED`` or
``synth:N:SEED:SIZE`` (in-memory scenes), e.g. ``synth:500:0:160``, and
``synth:N:SEED:SIZE:tabletop`` for the domain-randomised look of real tabletop photos.
"""

from sgdn.data.synth.config import BASIC_TYPES, OBJECT_TYPES, STYLES, SynthConfig, scene_seed
from sgdn.data.synth.layout import layout_scene
from sgdn.data.synth.render import object_colour, table_image
from sgdn.data.synth.scenes import SynthDataset, generate_scene, open_synth_spec
from sgdn.data.synth.shapes import Part

__all__ = [
    "BASIC_TYPES",
    "OBJECT_TYPES",
    "STYLES",
    "Part",
    "SynthConfig",
    "SynthDataset",
    "generate_scene",
    "layout_scene",
    "object_colour",
    "open_synth_spec",
    "scene_seed",
    "table_image",
]
