"""The web app in a real browser: headless Chromium (the system's, driven by Playwright) against
``sgdn serve`` and ``sgdn label`` started by the tests, with mouse and keyboard only.

Skipped, saying why, where Playwright or Chromium is missing (``make test`` installs both).
Set ``SGDN_SCREENSHOTS=DIR`` to keep the screenshots (docs/webapp.md's come from there).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from conftest import huge_png_header, write_tiny_checkpoint
from sgdn.serve.process import launch, wait_until_up
from sgdn.serve.process import stop_server as stop

pytestmark = pytest.mark.browser

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream",
]  # fmt: skip
H, W = 120, 160


def chromium_path() -> str | None:
    for candidate in (os.environ.get("SGDN_CHROMIUM"), "chromium", "chromium-browser"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="Playwright is not installed: pip install -e '.[dev]'"
    )
    executable = chromium_path()
    if executable is None:
        pytest.skip(
            "no Chromium on this machine (make test installs it with apt-get install chromium; "
            "or point SGDN_CHROMIUM at one)"
        )
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1280, "height": 800}, accept_downloads=True)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.set_default_timeout(30_000)
    yield page
    context.close()
    assert not errors, f"the page raised: {errors}"


def start(*command: str) -> tuple[subprocess.Popen, str]:
    """``sgdn COMMAND ... --port P`` in a subprocess, once it answers."""
    return wait_until_up(*launch(*command))


def scene(seed: int) -> np.ndarray:
    """An RGB table scene: a grey table, a few coloured bars and discs."""
    rng = np.random.default_rng(seed)
    rgb = np.full((H, W, 3), (150, 160, 140), np.uint8)
    for _ in range(3):
        x, y = int(rng.integers(20, W - 20)), int(rng.integers(20, H - 20))
        colour = tuple(int(c) for c in rng.integers(0, 255, 3))
        if rng.random() < 0.5:
            cv2.circle(rgb, (x, y), int(rng.integers(6, 14)), colour, -1)
        else:
            cv2.rectangle(rgb, (x - 12, y - 4), (x + 12, y + 4), colour, -1)
    return rgb


def write_png(path: Path, rgb: np.ndarray) -> Path:
    cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))
    return path


def screenshot(page, tmp_path: Path, name: str) -> Path:
    folder = Path(os.environ.get("SGDN_SCREENSHOTS", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    path = page.screenshot(path=str(folder / name)) and folder / name
    assert path.stat().st_size > 10_000  # a real picture, not a blank page
    return path


def drag(page, start_xy, end_xy, steps: int = 6) -> None:
    """Press at image point ``start_xy``, move to ``end_xy`` and release (image pixels)."""
    x0, y0 = page.evaluate("([x, y]) => sgdn.toClient(x, y)", list(start_xy))
    x1, y1 = page.evaluate("([x, y]) => sgdn.toClient(x, y)", list(end_xy))
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x1, y1, steps=steps)
    page.mouse.up()


# --- the viewer ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def view_server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    checkpoint = write_tiny_checkpoint(folder / "tiny.pt", 12, seed=3)
    process, url = start("serve", "--checkpoint", str(checkpoint))
    yield url, folder
    stop(process)


def test_view_draws_the_detections_heat_map_and_readout(view_server, page, tmp_path):
    url, folder = view_server
    image = write_png(folder / "table.png", scene(0))
    page.goto(f"{url}/")
    page.wait_for_selector("body[data-ready=true]")
    page.locator("#threshold").fill("0")  # random weights: every peak counts
    page.locator("#file-input").set_input_files(str(image))
    page.wait_for_selector("#view-svg g.grasp")
    page.wait_for_function("document.querySelector('#view-svg').dataset.grasps === '5'")

    # the triangles are the service's answer for the same image and settings
    answer = httpx.post(
        f"{url}/v1/detect", files={"image": ("table.png", image.read_bytes(), "image/png")},
        data={"top_k": "5", "threshold": "0"},
    ).json()  # fmt: skip
    drawn = page.eval_on_selector_all(
        "#view-svg g.grasp",
        "gs => gs.map(g => [+g.dataset.x, +g.dataset.y, +g.dataset.theta, +g.dataset.width])",
    )
    want = [[g["x"], g["y"], g["theta"], g["width"]] for g in answer["grasps"]]
    np.testing.assert_allclose(drawn, want, atol=1e-6)
    assert page.locator("#view-svg g.best").count() == 1
    assert page.locator("#view-svg g.best").get_attribute("data-rank") == "0"
    fingers = page.locator("#view-svg g.best circle.finger")
    assert fingers.count() == 3  # the apex finger and the two base fingers
    assert page.locator("#view-svg g.best circle.single").count() == 1
    assert page.locator("#grasp-list li").count() == 5

    # the heat map covers the network's crop (the image centre for this model)
    assert page.locator("#view-heat").get_attribute("data-drawn") == "true"
    alpha = page.evaluate(
        f"document.getElementById('view-heat').getContext('2d').getImageData({W // 2}, {H // 2}, 1, 1).data[3]"
    )
    assert alpha > 0

    # angle and width at the cursor
    page.mouse.move(*page.evaluate(f"sgdn.toClient({W // 2}, {H // 2})"))
    readout = page.locator("#readout").text_content()
    assert f"x {W // 2}.0" in readout and "θ" in readout and "ω" in readout and "p 0." in readout

    # the JSON download is a PRED.json entry for the image
    with page.expect_download() as download:
        page.keyboard.press("d")
    data = json.loads(Path(download.value.path()).read_text())
    assert data["images"][0]["id"] == "table"
    np.testing.assert_allclose(
        [[g["x"], g["y"], g["theta"]] for g in data["images"][0]["grasps"]],
        [w[:3] for w in want],
    )

    # top-k from the keyboard: one grasp fewer
    page.locator("#topk").focus()
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("document.querySelector('#view-svg').dataset.grasps === '4'")
    screenshot(page, tmp_path, "view.png")


def test_view_bad_input_gets_a_message_and_the_page_keeps_working(view_server, page):
    url, folder = view_server
    image = write_png(folder / "good.png", scene(1))
    page.goto(f"{url}/")
    page.wait_for_selector("body[data-ready=true]")
    page.locator("#threshold").fill("0")
    page.locator("#file-input").set_input_files(str(image))
    page.wait_for_selector("#view-svg g.grasp")

    bad = {"name": "notes.png", "mimeType": "image/png", "buffer": b"these are my notes\n"}
    page.locator("#file-input").set_input_files(bad)
    page.wait_for_function(
        "document.getElementById('message-text').textContent.includes('notes.png is not an image')"
    )
    page.wait_for_timeout(500)  # a detection still running for good.png must not clear the message
    assert "notes.png is not an image" in page.locator("#message-text").text_content()
    assert page.locator("#message").is_visible()
    assert page.locator("#view-svg g.grasp").count() > 0  # what was there stays

    huge = {"name": "huge.png", "mimeType": "image/png", "buffer": huge_png_header()}
    page.locator("#file-input").set_input_files(huge)
    page.wait_for_function(
        "document.getElementById('message-text').textContent.includes('30000 × 30000')"
    )
    assert "over the limit of 50 MP" in page.locator("#message-text").text_content()

    # intrinsics without depth: said in the page, not sent
    page.locator("details summary").click()
    page.locator("#intrinsics-input").fill("300 300 80 60")
    page.locator("#intrinsics-input").dispatch_event("change")
    page.wait_for_function(
        "document.getElementById('message-text').textContent.includes('need both a depth')"
    )
    page.locator("#intrinsics-input").fill("")

    # a good image again: drawn, the message gone
    page.locator("#file-input").set_input_files(str(write_png(folder / "again.png", scene(2))))
    page.wait_for_selector("#message", state="hidden")
    assert page.locator("#view-svg g.grasp").count() > 0


def test_view_webcam_frames_are_detected(view_server, page):
    url, _ = view_server
    page.goto(f"{url}/")
    page.wait_for_selector("body[data-ready=true]")
    page.locator("#threshold").fill("0")
    page.keyboard.press("c")  # Chromium's fake camera
    page.wait_for_function("Number(document.getElementById('model-name').dataset.fps) > 0")
    assert page.locator("#view-svg g.grasp").count() > 0
    page.keyboard.press("c")
    assert page.locator("#camera-video").is_hidden()


# --- the labeller --------------------------------------------------------------------------


FOREIGN = "# LabelMe export\nshape rectangle 10 20 30 40\n"


@pytest.fixture(scope="module")
def label_servers(tmp_path_factory):
    """Two sessions started together: a, b and c to label by hand; c (with another tool's
    cLabel.txt in the output folder), d (no image) and e for bad input."""
    root = tmp_path_factory.mktemp("label")
    launched = {}
    for name, files in (("hand", "abc"), ("bad", "cde")):
        images, out = root / name / "images", root / name / "out"
        images.mkdir(parents=True)
        out.mkdir()
        for seed, stem in enumerate(files):
            if stem == "d":
                (images / "d.png").write_text("not an image, whatever its name says\n")
            else:
                write_png(images / f"{stem}.png", scene(10 + seed))
        if name == "bad":
            (out / "cLabel.txt").write_text(FOREIGN)  # another tool's file, in sgdn's place
        command = ("label", "--images", str(images), "--out", str(out), "--no-browser")
        launched[name] = (launch(*command), images, out)  # both start at once
    servers = {}
    for name, (started, images, out) in launched.items():
        process, url = wait_until_up(*started)
        servers[name] = (process, url, images, out)
    yield {name: (url, images, out) for name, (_, url, images, out) in servers.items()}
    for process, *_ in servers.values():
        stop(process)


def wait_saved(page) -> None:
    page.wait_for_function(
        "document.getElementById('save-status').classList.contains('ok') && !sgdn.state.saving"
        " && !sgdn.state.dirty"
    )


def test_label_with_mouse_and_keyboard_then_reload_and_load_with_sgdn(
    label_servers, page, tmp_path
):
    from sgdn.data.labels import format_label_text, label_from_text
    from sgdn.data.spec import open_dataset
    from sgdn.label.document import parse_document, saved_label

    url, _, out = label_servers["hand"]
    page.goto(f"{url}/label#0")
    page.wait_for_function("window.sgdn && sgdn.state.image !== null && !sgdn.state.loading")
    assert page.locator("#progress-text").text_content() == "0 / 3 labelled"
    base_px = page.evaluate("sgdn.state.session.gripper.base_px")

    # a one-way grasp: press at the centre, drag towards the single finger, widen with the wheel
    page.keyboard.press("g")
    page.keyboard.press("1")
    theta1, centre1 = 0.6, (40.0, 50.0)
    drag(page, centre1, (centre1[0] + 15 * math.cos(theta1), centre1[1] - 15 * math.sin(theta1)))
    page.mouse.wheel(0, -100)
    page.mouse.wheel(0, -100)  # + 2 x 2 px on the grasp just drawn (it is selected)
    # a two-way grasp, pointing up
    page.keyboard.press("Escape")
    page.keyboard.press("2")
    centre2 = (110.0, 60.0)
    drag(page, centre2, (centre2[0], centre2[1] - 12))
    # any-direction pixels with the brush, then an eraser dab undone and redone
    page.keyboard.press("Escape")
    page.keyboard.press("b")
    page.keyboard.press("3")
    page.keyboard.press("]")
    page.keyboard.press("]")  # radius 6
    drag(page, (20, 100), (60, 104))
    page.keyboard.press("e")
    drag(page, (60, 104), (60, 104), steps=1)
    page.keyboard.press("Control+z")
    assert page.evaluate("sgdn.state.doc.items.length") == 3
    page.keyboard.press("Control+Shift+z")
    wait_saved(page)

    doc = page.evaluate("sgdn.state.doc")
    kinds = [(item["kind"], item.get("mode")) for item in doc["items"]]
    assert kinds == [("grasp", "one"), ("grasp", "two"), ("paint", "any"), ("erase", None)]
    g1, g2, paint, erase = doc["items"]
    assert abs(g1["x"] - centre1[0]) <= 1 and abs(g1["y"] - centre1[1]) <= 1
    assert abs(g1["theta"] - theta1) < 0.1 and abs(g1["width"] - 34) <= 2 and g1["jaw"] == base_px
    assert abs(g2["theta"] - math.pi / 2) < 0.1 and abs(g2["width"] - 24) <= 2
    assert paint["radius"] == 6 and erase["radius"] == 6
    assert page.locator("#progress-text").text_content() == "1 / 3 labelled"
    screenshot(page, tmp_path, "label.png")

    # reload: the same grasps, drawn again from what was saved
    page.reload()
    page.wait_for_function("window.sgdn && sgdn.state.image !== null && !sgdn.state.loading")
    assert page.evaluate("sgdn.state.doc") == doc
    assert page.locator("#label-svg g.grasp").count() == 2
    drawn = page.eval_on_selector_all("#label-svg g.grasp", "gs => gs.map(g => +g.dataset.theta)")
    assert drawn == [g1["theta"], g2["theta"]]
    assert "saved earlier" in page.locator("#save-status").text_content()

    # sgdn: loads what was saved, bit for bit
    label_text = (out / "aLabel.txt").read_text()
    dataset = open_dataset(f"sgdn:{out}")
    assert dataset.image_ids == ["a"]
    loaded = dataset[0].label
    sidecar = json.loads((out / "aGrasps.json").read_text())
    assert sidecar["items"] == doc["items"]
    _, expected = saved_label(parse_document(doc), (H, W))
    for name in ("confidence", "angles", "any_angle", "width"):
        got, want = getattr(loaded, name), getattr(expected, name)
        assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True), name
    assert format_label_text(loaded) == label_text
    assert format_label_text(label_from_text(label_text, (H, W))) == label_text

    def angles_at(x, y):
        row, col = int(round(y)), int(round(x))
        assert loaded.confidence[row, col] == 1, (x, y)
        return sorted(float(a) for a in loaded.angles[:, row, col] if np.isfinite(a))

    assert angles_at(g1["x"], g1["y"]) == pytest.approx([g1["theta"]], abs=1e-6)
    assert angles_at(g2["x"], g2["y"]) == pytest.approx(
        sorted([g2["theta"], g2["theta"] + math.pi]), abs=1e-6
    )
    assert loaded.width[int(round(g1["y"])), int(round(g1["x"]))] == pytest.approx(
        g1["width"], abs=1e-4
    )
    assert loaded.any_angle[100, 25] and loaded.width[100, 25] == pytest.approx(
        paint["width"], abs=1e-4
    )
    assert loaded.confidence[104, 60] == 0  # erased
    assert (out / "acpos.txt").read_text().count("\n") == 8  # two rectangles, 4 vertices each
    assert (out / "a.png").is_file()

    # next and previous image from the keyboard
    page.keyboard.press("n")
    page.wait_for_function("window.sgdn && sgdn.state.index === 1 && sgdn.state.image !== null")
    assert page.locator("#label-svg g.grasp").count() == 0
    page.keyboard.press("p")
    page.wait_for_function("window.sgdn && sgdn.state.index === 0 && sgdn.state.image !== null")
    assert page.locator("#label-svg g.grasp").count() == 2


def test_label_bad_input_gets_a_message_and_no_label_is_lost(label_servers, page):
    url, _, out = label_servers["bad"]
    foreign = FOREIGN
    # another tool's cLabel.txt: said, kept, and renamed on the first save only
    page.goto(f"{url}/label#0")
    page.wait_for_function("window.sgdn && sgdn.state.image !== null && !sgdn.state.loading")
    message = page.locator("#message-text").text_content()
    assert "cLabel.txt in the output folder is not a label sgdn can read" in message
    assert (out / "cLabel.txt").read_text() == foreign
    page.keyboard.press("g")
    drag(page, (80, 60), (95, 60))
    wait_saved(page)
    kept = list(out.glob("cLabel.txt.unreadable-*"))
    assert len(kept) == 1 and kept[0].read_text() == foreign
    assert "kept the earlier cLabel.txt" in page.locator("#message-text").text_content()
    saved = (out / "cLabel.txt").read_text()

    # a LabelMe JSON given to import: refused in the page, the labels untouched
    labelme = json.dumps({"version": "5.0", "shapes": [{"label": "mug", "points": [[1, 2]]}]})
    page.locator("#import-input").set_input_files(
        {"name": "c.json", "mimeType": "application/json", "buffer": labelme.encode()}
    )
    page.wait_for_function(
        "document.getElementById('message-text').textContent.includes('c.json is JSON')"
    )
    assert page.locator("#label-svg g.grasp").count() == 1
    assert (out / "cLabel.txt").read_text() == saved

    # a Cornell rectangles file imports as a two-way grasp
    cpos = "70 50\n90 50\n90 60\n70 60\n"
    page.locator("#import-input").set_input_files(
        {"name": "pcd0100cpos.txt", "mimeType": "text/plain", "buffer": cpos.encode()}
    )
    page.wait_for_function("document.querySelectorAll('#label-svg g.grasp').length === 2")
    assert page.evaluate("sgdn.state.doc.items[1].mode") == "two"
    wait_saved(page)

    # a file that is no image: said in the page; the other images are still there
    page.keyboard.press("n")
    page.wait_for_function(
        "document.getElementById('message-text').textContent.includes('cannot label d.png')"
    )
    page.keyboard.press("n")
    page.wait_for_function("window.sgdn && sgdn.state.index === 2 && sgdn.state.image !== null")
    page.keyboard.press("p")
    page.keyboard.press("p")
    page.wait_for_function("window.sgdn && sgdn.state.index === 0 && sgdn.state.image !== null")
    assert page.locator("#label-svg g.grasp").count() == 2


def test_label_page_without_a_session_says_how_to_start_one(view_server, page):
    url, _ = view_server
    page.goto(f"{url}/label")
    page.wait_for_selector("#message:not([hidden])")
    assert "sgdn label --images DIR --out DIR" in page.locator("#message-text").text_content()
