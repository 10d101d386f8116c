"""The preview in a real browser: headless Chromium (the system's) driven by Playwright.

What the page shows is read back from the page itself: the pixels of the
canvas on screen, and the frame's PNG fetched by its URL from the page's own
context.  Each is compared with :func:`anim.render_frame` of the file as it
is on disk, a render that shares nothing with the preview's renderer.

``.ci/run`` installs Chromium (``apt-get install chromium``); without it,
or without the playwright package, these tests are skipped.
"""

from __future__ import annotations

import io
import os
import time
from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest

from anim import load, render_frame
from anim.driver import Driver
from anim.preview.app import Preview
from anim.preview.chain import pixel_report
from anim.preview.orbit import Orbit
from engine.render import Renderer
from engine.scene.loader import SceneError

from preview_scenes import FRAMES, H, W, write_scene

CHROMIUM = "/usr/bin/chromium"
#: A name the browser resolves to 127.0.0.1, as DNS rebinding would make it.
REBOUND = "rebind.test"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-proxy-server", f"--host-resolver-rules=MAP {REBOUND} 127.0.0.1"]
TIMEOUT = 120_000  # ms: a first frame may still compile a kernel on a loaded machine

#: The canvas on screen: its RGBA bytes.
SHOWN_JS = """() => {
  const c = document.getElementById("frame");
  return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data);
}"""
#: The frame on screen fetched again by its URL, from the page: the PNG's bytes.
FETCH_JS = """async () => {
  const r = await fetch(window.preview.shown.url);
  return Array.from(new Uint8Array(await r.arrayBuffer()));
}"""


@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM} (.ci/run installs it: apt-get install -y chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed "
                                   "(pip install '.[test]')")
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield browser
        browser.close()


@pytest.fixture
def preview(tmp_path):
    path = write_scene(tmp_path / "scene.toml")
    with Preview(str(path), stream=io.StringIO()) as p:
        p.path = path
        yield p


@pytest.fixture
def page(browser, preview):
    page = browser.new_page()
    page.set_default_timeout(TIMEOUT)
    page.goto(preview.url)
    page.wait_for_function("() => window.preview && window.preview.shown !== null")
    yield page
    page.close()


def shown(page) -> np.ndarray:
    rgba = np.array(page.evaluate(SHOWN_JS), np.uint8).reshape(H, W, 4)
    assert (rgba[..., 3] == 255).all()
    return rgba[..., :3]


def fetched(page) -> np.ndarray:
    return np.asarray(iio.imread(bytes(page.evaluate(FETCH_JS)), extension=".png"))


def wait_shown(page, condition: str):
    """Wait until ``condition`` holds of ``s = window.preview.shown``."""
    # a function, not an expression: the page's Content-Security-Policy forbids eval
    page.wait_for_function(f"() => {{ const s = window.preview.shown; return s !== null && ({condition}); }}")


def expected(path, k: int, orbit: Orbit = Orbit()) -> np.ndarray:
    scene = load(path)
    if not orbit.identity:
        scene = replace(scene, camera=orbit.apply(scene.camera))
    return render_frame(scene, k).to_uint8()


def test_the_page_shows_render_frames_image(page, preview):
    assert page.evaluate("window.preview.shown.k") == 0
    frame = expected(preview.path, 0)
    assert np.array_equal(shown(page), frame)
    assert np.array_equal(fetched(page), frame)
    stats = page.inner_text("#stats")
    for words in ("t = 0.000 s", " ms", " points", "re-tessellated", "re-traced"):
        assert words in stats
    assert page.inner_text("#frameno") == f"frame 0 / {FRAMES - 1}"


def test_the_slider_at_frame_k_shows_frame_k_and_the_keys_step_and_play(page, preview):
    for k in (5, 2):
        page.locator("#slider").fill(str(k))
        wait_shown(page, f"s.k === {k}")
        assert np.array_equal(shown(page), expected(preview.path, k))
        info = page.evaluate("window.preview.shown.info")
        assert info["retessellated"] == ["ball"] and not info["rebuilt"]  # scrubbing is incremental
    page.keyboard.press("ArrowRight")
    wait_shown(page, "s.k === 3")
    assert np.array_equal(shown(page), expected(preview.path, 3))
    page.keyboard.press("ArrowLeft")
    wait_shown(page, "s.k === 2")
    page.keyboard.press(" ")  # play: the frames go on, and round
    page.wait_for_function("() => window.preview.history.filter(h => h.k === 0).length >= 2")
    page.keyboard.press(" ")
    assert page.inner_text("#play") == "play"
    page.wait_for_timeout(300)
    count = page.evaluate("window.preview.history.length")
    page.wait_for_timeout(500)
    assert page.evaluate("window.preview.history.length") == count  # paused


def test_an_edit_of_the_scene_file_updates_the_image(page, preview):
    page.locator("#slider").fill("4")
    wait_shown(page, "s.k === 4")
    before = shown(page)
    write_scene(preview.path, x=1.5)
    wait_shown(page, "s.version === 2")
    now = shown(page)
    assert np.array_equal(now, expected(preview.path, 4)) and not np.array_equal(now, before)
    assert page.evaluate("window.preview.shown.info.retessellated") == ["marker"]
    assert page.evaluate("window.preview.shown.info.patch")[2] < W  # drawn from the event: a part of the frame
    assert "1 surface re-tessellated (marker)" in page.inner_text("#stats")
    assert page.evaluate("location.href") == preview.url  # no reload of the page


def test_a_broken_edit_shows_the_message_keeps_the_frame_and_fixing_clears_it(page, preview):
    before = shown(page)
    text = preview.path.read_text(encoding="utf-8")
    preview.path.write_text(text.replace('kind = "box"', 'kind = "boxx"'), encoding="utf-8")
    page.wait_for_selector("#error", state="visible")
    with pytest.raises(SceneError) as loader:
        load(preview.path)
    assert page.inner_text("#error") == str(loader.value)
    assert np.array_equal(shown(page), before)
    page.locator("#slider").fill("1")  # the last good scene still scrubs
    wait_shown(page, "s.k === 1")
    assert page.evaluate("window.preview.shown.version") == 1
    write_scene(preview.path, x=0.9)
    page.wait_for_selector("#error", state="hidden")
    wait_shown(page, "s.version === 2")
    assert np.array_equal(shown(page), expected(preview.path, 1))


def test_a_click_shows_the_pixels_chain(page, preview):
    renderer = Renderer(Driver(load(preview.path)).state(0))
    renderer.render()
    y, x = (int(i) for i in np.unravel_index(np.argmax(renderer.last_depth), renderer.last_depth.shape))
    colour, chain = renderer.trace_pixel(x, y)
    assert len(chain) >= 2  # a pixel through the glass ball
    box = page.locator("#frame").bounding_box()
    page.locator("#frame").click(position={"x": (x + 0.5) * box["width"] / W, "y": (y + 0.5) * box["height"] / H})
    page.wait_for_selector("#chain", state="visible")
    text = page.inner_text("#chain")
    assert text == pixel_report(renderer, x, y, colour, chain)
    assert f"chain of {len(chain)} point(s)" in text and "ball" in text
    assert page.evaluate("window.preview.shown.info.orbit.yaw") == 0  # a click is no drag


def test_a_drag_orbits_the_wheel_dollies_and_reset_undoes_it(page, preview):
    box = page.locator("#frame").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 40, cy + 10, steps=4)
    page.mouse.up()
    wait_shown(page, "s.info.orbit.yaw === -16 && s.info.orbit.pitch === 4")
    orbit = Orbit(**page.evaluate("window.preview.shown.info.orbit"))
    assert page.evaluate("window.preview.shown.info.rebuilt")  # a camera change
    assert np.array_equal(shown(page), expected(preview.path, 0, orbit))
    page.mouse.wheel(0, 200)
    wait_shown(page, "s.info.orbit.dolly > 1")
    orbit = Orbit(**page.evaluate("window.preview.shown.info.orbit"))
    assert np.array_equal(shown(page), expected(preview.path, 0, orbit))
    page.click("#reset")
    wait_shown(page, "s.info.orbit.yaw === 0 && s.info.orbit.pitch === 0 && s.info.orbit.dolly === 1")
    assert np.array_equal(shown(page), expected(preview.path, 0))


def test_no_token_or_a_foreign_host_is_403(browser, preview):
    page = browser.new_page()
    try:
        token = preview.server.token
        assert page.goto(f"http://127.0.0.1:{preview.port}/").status == 403
        assert page.goto(f"http://127.0.0.1:{preview.port}/?token=x{token}").status == 403
        assert page.goto(f"http://127.0.0.1:{preview.port}/frame?k=0").status == 403
        # DNS rebinding: another site's name that resolves to 127.0.0.1
        assert page.goto(f"http://{REBOUND}:{preview.port}/?token={token}").status == 403
        assert page.goto(f"http://localhost:{preview.port}/?token={token}").status == 200
    finally:
        page.close()


def test_the_server_listens_on_127_0_0_1_only(browser, preview):
    from playwright.sync_api import Error

    page = browser.new_page()
    try:
        with pytest.raises(Error, match="ERR_CONNECTION_REFUSED"):
            page.goto(f"http://127.0.0.2:{preview.port}/?token={preview.server.token}")  # loopback, not 127.0.0.1
    finally:
        page.close()


def test_the_page_shows_the_compile_notice(page):
    from numba.core import event

    with event.trigger_event("numba:compile"):  # what numba sends while it compiles a kernel
        page.wait_for_function("() => window.preview.compiling && window.preview.compiling.active")
        page.wait_for_selector("#notice", state="visible")
        assert page.inner_text("#notice").startswith("compiling kernels (first run only)")
    page.wait_for_function("() => !window.preview.compiling.active")
    assert page.inner_text("#notice").startswith("compiled kernels in")
    started = time.monotonic()
    page.wait_for_selector("#notice", state="hidden")
    assert time.monotonic() - started < 30
