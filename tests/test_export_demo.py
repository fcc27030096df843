"""The exported static demo plays in headless Chromium from a plain HTTP server."""

from __future__ import annotations

import io
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from space_teleop.app.bench.browser import CHROMIUM, CHROMIUM_ARGS
from space_teleop.app.cli import main
from space_teleop.app.headless.export_demo import PLOTS, RECORDING
from space_teleop.app.sandbox.net import free_port

COMMITTED = Path(__file__).resolve().parents[1] / "static" / "demo"


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "site"
    args = ["export-demo", "--scenario", "circle", "--duration", "4", "--rate", "250"]
    assert main([*args, "--fps", "15", "--out", str(out)]) == 0
    return out


def test_demo_files(demo_dir: Path):
    names = sorted(p.name for p in demo_dir.iterdir())
    assert names == ["demo.json", "index.html", PLOTS, RECORDING]
    html = (demo_dir / "index.html").read_text()
    assert "playbackPath=recording.viser" in html and "&darkMode" in html
    assert "<h1>circle · hybrid" in html and "radius 12 cm" in html  # title, caption
    assert f"src='{PLOTS}'" in html
    assert sum(p.stat().st_size for p in demo_dir.iterdir()) < 3e6


def _screenshots(directory: Path) -> tuple[bytes, bytes, str, list[str]]:
    """Serve ``directory`` with ``python -m http.server``; two screenshots 1.5 s apart."""
    import playwright.sync_api as sync_api

    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
        cwd=directory,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        url = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + 10
        while True:
            try:
                urllib.request.urlopen(url, timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 800, "height": 600})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(url)
                page.wait_for_selector("canvas", timeout=30_000)
                page.wait_for_timeout(2500)
                first = page.screenshot()
                # Under load the recording may still be loading at the first picture:
                # another every 1.5 s until the view has changed (or 8 tries).
                for _ in range(8):
                    page.wait_for_timeout(1500)
                    second = page.screenshot()
                    if not _same_view(first, second):
                        break
                return first, second, page.url, errors
            finally:
                browser.close()
    finally:
        server.terminate()
        server.wait(10)


def _same_view(first: bytes, second: bytes) -> bool:
    from PIL import Image, ImageChops

    # The 3D view only: below the notification toast, above the playback bar (whose
    # time label changes anyway).
    a = Image.open(io.BytesIO(first)).convert("RGB").crop((0, 160, 800, 540))
    b = Image.open(io.BytesIO(second)).convert("RGB").crop((0, 160, 800, 540))
    return ImageChops.difference(a, b).getbbox() is None


def _assert_moving(first: bytes, second: bytes) -> None:
    assert not _same_view(first, second), "identical: the robot is not moving"


def test_demo_plays_in_a_browser(demo_dir: Path):
    first, second, url, errors = _screenshots(demo_dir)
    assert "playbackPath=recording.viser" in url
    assert not errors, errors
    _assert_moving(first, second)
    from PIL import Image

    image = Image.open(io.BytesIO(first)).convert("RGB")
    sky = np.asarray(image.crop((600, 0, 800, 60))).mean(axis=2)  # top right: sky only
    assert np.median(sky) < 40, "the demo's sky is not dark"


def test_committed_demo_plays():
    assert sum(p.stat().st_size for p in COMMITTED.iterdir()) < 3e6
    first, second, _, errors = _screenshots(COMMITTED)
    assert not errors, errors
    _assert_moving(first, second)
