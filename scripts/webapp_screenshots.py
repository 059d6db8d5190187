"""Screenshots of the web app for docs/webapp.md: the viewer on an image (a photo given with
``--image``, else a synthetic scene) with a trained checkpoint or a shipped model, and the
labeller on scenes pre-filled by the geometric labeller, with one grasp drawn by mouse.

    python scripts/webapp_screenshots.py --checkpoint demo_out/checkpoint.pt --out docs
    python scripts/webapp_screenshots.py --model tabletop-small \
        --image ../shared/data/cornell-samples/01/pcd0100r.png --out docs

Needs Chromium (``make test`` installs it) and Playwright (the dev extras).
"""

from __future__ import annotations

import argparse
import math
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip


def start(*command: str) -> tuple[subprocess.Popen, str]:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    process = subprocess.Popen([sys.executable, "-m", "sgdn", *command, "--port", str(port)])
    url = f"http://127.0.0.1:{port}"
    for _ in range(600):
        try:
            if httpx.get(f"{url}/v1/app", timeout=1).status_code == 200:
                return process, url
        except httpx.HTTPError:
            time.sleep(0.2)
    raise RuntimeError(f"sgdn {command[0]} did not start")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint for the viewer")
    source.add_argument("--model", help="a model shipped with sgdn for the viewer")
    parser.add_argument("--image", help="the photo the viewer shows (default: a synthetic scene)")
    parser.add_argument("--out", default="docs")
    parser.add_argument("--threshold", type=float, default=None, help="the viewer's threshold")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="sgdn-shots-"))
    scenes = work / "scenes"
    subprocess.run(
        [sys.executable, "-m", "sgdn", "synth", "--out", str(scenes), "--num", "4", "--seed", "7",
         "--format", "sgdn", "--size", "128"], check=True,
    )  # fmt: skip
    images = work / "images"
    images.mkdir()
    for path in sorted(scenes.glob("*r.png")):  # images and masks, without the labels
        image_id = path.name[:-5]
        shutil.copy(path, images / f"{image_id}.png")
        shutil.copy(scenes / f"{image_id}mask.png", images / f"{image_id}mask.png")
    model = ["--model", args.model] if args.model else ["--checkpoint", args.checkpoint]
    viewer, view_url = start("serve", *model)
    shown = Path(args.image) if args.image else next(iter(sorted(images.glob("*[0-9].png"))))
    labeller, label_url = start(
        "label", "--images", str(images), "--out", str(work / "labels"), "--assist", "geometric",
        "--base-px", "16", "--max-opening-px", "60", "--finger-radius-px", "1.2", "--no-browser",
    )  # fmt: skip
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=shutil.which("chromium"), args=ARGS
            )
            page = browser.new_page(viewport={"width": 1280, "height": 760})
            page.goto(f"{view_url}/")
            page.wait_for_selector("body[data-ready=true]")
            if args.threshold is not None:
                page.locator("#threshold").fill(str(args.threshold))
            page.locator("#file-input").set_input_files(str(shown))
            page.wait_for_selector("#grasp-list li")
            width, height = page.evaluate("[sgdn.state.width, sgdn.state.height]")
            page.mouse.move(*page.evaluate(f"sgdn.toClient({width / 2}, {height / 2})"))
            page.wait_for_timeout(300)
            page.screenshot(path=str(out / "webapp-view.png"))

            page.goto(f"{label_url}/label#1")
            page.wait_for_function("sgdn.state.image !== null && !sgdn.state.loading")
            page.keyboard.press("Escape")
            centre = page.evaluate("sgdn.state.image.image_size.width") / 2
            x0, y0 = page.evaluate(f"sgdn.toClient({centre}, {centre})")
            x1, y1 = page.evaluate(
                f"sgdn.toClient({centre + 9 * math.cos(2.2)}, {centre - 9 * math.sin(2.2)})"
            )
            page.keyboard.press("1")
            page.mouse.move(x0, y0)
            page.mouse.down()
            page.mouse.move(x1, y1, steps=8)
            page.mouse.up()
            page.wait_for_function(
                "document.getElementById('save-status').classList.contains('ok')"
            )
            page.screenshot(path=str(out / "webapp-label.png"))
            browser.close()
    finally:
        for process in (viewer, labeller):
            process.terminate()
            process.wait(timeout=30)
    print(f"wrote {out / 'webapp-view.png'} and {out / 'webapp-label.png'}")


if __name__ == "__main__":
    main()
