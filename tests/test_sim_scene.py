"""sgdn.sim scenes: layouts become bodies where the camera sees them, rendering is metric,
and the physics at rest is stable."""

from __future__ import annotations

import numpy as np
import pytest

from sgdn.data.synth import OBJECT_TYPES
from sgdn.sim.backend import RenderingUnavailable, choose_gl_backend
from sgdn.sim.scene import CLUTTER_KIND, TOP_CAMERA, build_scene, synth_config
from sgdn.sim.settings import SimSettings
from sgdn.sim.world import World, mujoco

SETTINGS = SimSettings()


@pytest.fixture(scope="module")
def world():
    world = World(build_scene(3, SETTINGS), SETTINGS)
    yield world
    world.close()


def test_scene_is_deterministic_and_holds_the_generator_kinds():
    first, again = build_scene(11, SETTINGS), build_scene(11, SETTINGS)
    assert first.xml == again.xml and first.assets == again.assets
    assert build_scene(12, SETTINGS).xml != first.xml
    kinds = {o.kind for seed in range(8) for o in build_scene(seed, SETTINGS).objects}
    assert kinds <= set(OBJECT_TYPES) | {CLUTTER_KIND} and len(kinds) >= 4


def test_camera_scale_puts_the_base_at_16_px_of_128():
    fx, fy, cx, cy = SETTINGS.intrinsics
    assert SETTINGS.gripper.base_m * fx / SETTINGS.camera.height_m == pytest.approx(16.0)
    assert (cx, cy) == (63.5, 63.5) and fx == fy


def test_objects_appear_where_the_layout_put_them(world):
    """The rendered mask covers the generator's occupancy (perspective enlarges tall objects
    by at most 13 %), and table depth is the camera height."""
    from sgdn.data.synth import layout_scene

    rng = np.random.default_rng(3)
    _, layout, occupancy = layout_scene(synth_config(SETTINGS), rng)
    images = world.top_images()
    for mask_id, _, _ in layout:
        drawn, seen = occupancy == mask_id, images.mask == mask_id
        assert (drawn & seen).sum() / drawn.sum() > 0.9
        assert seen.sum() / drawn.sum() < 1.35
    table = (images.mask == 0) & (occupancy == 0)
    assert np.median(images.depth[table]) == pytest.approx(SETTINGS.camera.height_m, abs=1e-3)
    assert images.rgb.shape == (128, 128, 3) and images.rgb.dtype == np.uint8


def test_depth_matches_mujocos_own_renderer(world):
    renderer = mujoco.Renderer(world.model, 128, 128)
    try:
        renderer.enable_depth_rendering()
        option = mujoco.MjvOption()
        option.geomgroup[3] = 0
        renderer.update_scene(world.data, camera=TOP_CAMERA, scene_option=option)
        reference = renderer.render()
    finally:
        renderer.close()
    np.testing.assert_allclose(world.top_images().depth, reference, atol=2e-4)


def test_objects_rest_still_on_the_table():
    world = World(build_scene(5, SETTINGS), SETTINGS)
    start = world.object_positions()
    world.step(500)  # 1 s at the default step
    moved = np.linalg.norm(world.object_positions() - start, axis=1)
    assert moved.max() < 1e-3 and world.object_speeds().max() < 1e-2
    world.close()


def test_missing_opengl_names_what_to_install():
    with pytest.raises(RenderingUnavailable, match="libegl1.*libosmesa6"):
        choose_gl_backend(environ={}, find_library=lambda name: None)
    assert choose_gl_backend({}, lambda name: "lib.so" if name == "OSMesa" else None) == "osmesa"
    assert choose_gl_backend({"MUJOCO_GL": "EGL"}, lambda name: None) == "egl"
