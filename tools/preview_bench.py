"""``python -m tools.bench --preview``: the live preview's goals, measured in a real browser (issue 31).

Two measurements, each against the renderer alone in the same run:

- **Edit latency.** A glass ball over a checker floor in front of a wall,
  and a small opaque box, at 640 x 480 (no shadows), served by
  :class:`anim.preview.app.Preview` and shown in headless Chromium.  Each
  of ``edits`` edits moves the box and writes the scene file; the latency
  is from the moment the write returned to the moment the page had decoded
  the new frame (decoded and drawn on the page's canvas: the page's own
  timestamp, both clocks the machine's wall clock).  Against it: the renderer's incremental
  frame time for the same edit, as the preview measured it around
  :meth:`anim.driver.Driver.render`, and the same edits rendered by a
  driver alone, without the preview.  The goal: latency at most the
  incremental frame time plus 40 ms (the median of the edits).
- **Scrubbing the demo.** ``scenes/rolling_ball.toml`` at its own size
  (640 x 480): the page's slider is moved to every frame in turn, each as
  soon as the last one is shown; frames per second in the page, against a
  driver alone rendering the same frames in order.

The browser is the system's Chromium (``/usr/bin/chromium``), driven by
Playwright, as in the tests (tests/anim/preview/test_preview_page.py).
"""

from __future__ import annotations

import io
import os
import statistics
import tempfile
import time
from pathlib import Path

from tools._common import ToolError, scene_folder

__all__ = ["CHROMIUM", "EDIT_SCENE", "preview_markdown", "preview_rows"]

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-proxy-server"]
WARM_EDITS = 3  # edits before the measured ones (the first incremental frames compile nothing, but warm caches)

EDIT_SCENE = """format = 1

[scene]
name = "preview benchmark: one small box moves"
background = [0.2, 0.3, 0.5]
ambient = 0.15

[camera]
eye = [0.0, 1.0, 4.0]
look_at = [0.0, 0.4, 0.0]
fov = 50.0
width = {width}
height = {height}

[[light]]
kind = "directional"
direction = [-1.0, -2.0, -1.0]

[[surface]]
id = "floor"
kind = "rectangle"
corner = [-4.0, 0.0, 4.0]
edge_u = [8.0, 0.0, 0.0]
edge_v = [0.0, 0.0, -8.0]
resolution = [4, 4]
[surface.material]
shading = "lambert"
checker = {{ checks = [16, 16], color = [0.1, 0.1, 0.1] }}

[[surface]]
id = "wall"
kind = "rectangle"
corner = [-4.0, 0.0, -4.0]
edge_u = [8.0, 0.0, 0.0]
edge_v = [0.0, 6.0, 0.0]
resolution = [4, 4]
[surface.material]
color = [0.8, 0.3, 0.2]
shading = "lambert"
checker = {{ checks = [12, 9], color = [0.9, 0.9, 0.3] }}

[[surface]]
id = "ball"
kind = "sphere"
center = [0.0, 0.6, 0.0]
radius = 0.6
resolution = [64, 32]
[surface.material]
color = [0.95, 0.98, 1.0]
opacity = 0.0
ior = 1.5

[[surface]]
id = "mover"
kind = "box"
center = [{x!r}, 0.15, 1.0]
size = [0.3, 0.3, 0.3]
resolution = [2, 2]
[surface.material]
color = [0.2, 0.8, 0.3]
"""

#: Resolves with the page's ``preview.shown`` once frame k is on screen (page.js's "preview:shown" event).
_SHOWN_JS = """(k) => new Promise((resolve) => {
  const s = window.preview.shown;
  if (s && s.k === k) { resolve(s); return; }
  const on = (e) => { if (e.detail.k === k) { document.removeEventListener("preview:shown", on); resolve(e.detail); } };
  document.addEventListener("preview:shown", on);
})"""
#: Moves the slider to every frame in turn, each once the last is shown; the milliseconds it took.
_SCRUB_JS = """async (n) => {
  const slider = document.getElementById("slider");
  const shown = (k) => new Promise((resolve) => {
    const on = (e) => { if (e.detail.k === k) { document.removeEventListener("preview:shown", on); resolve(); } };
    document.addEventListener("preview:shown", on);
  });
  const t0 = performance.now();
  for (let k = 1; k < n; k++) {
    const done = shown(k);
    slider.value = String(k);
    slider.dispatchEvent(new Event("input"));
    await done;
  }
  return performance.now() - t0;
}"""
#: Waits for the page to show a frame of a version after ``v``; (its decode time in ms since the epoch, info).
_NEXT_JS = """(v) => new Promise((resolve) => {
  const last = () => window.preview.history[window.preview.history.length - 1];
  const done = () => { const h = last(); resolve([h.t, window.preview.shown.info]); };
  if (window.preview.shown && window.preview.shown.version > v) { done(); return; }
  const on = (e) => { if (e.detail.version > v) { document.removeEventListener("preview:shown", on); done(); } };
  document.addEventListener("preview:shown", on);
})"""


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` as an editor's save does (a new file renamed over the old)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _browser(playwright):
    if not os.path.exists(CHROMIUM):
        raise ToolError(f"--preview needs Chromium at {CHROMIUM} (apt-get install -y chromium)")
    return playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)


def _driver_alone_ms(scenes) -> list[float]:
    """ms of each incremental frame of a driver alone that goes through ``scenes`` in turn (frame 0 of each)."""
    from anim.driver import Driver

    driver = Driver(scenes[0])
    driver.render(0)
    out = []
    for scene in scenes[1:]:
        driver.timeline = type(driver.timeline)(scene)
        t0 = time.perf_counter()
        driver.render(0)
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def edit_rows(page_factory, edits: int, size: tuple[int, int]) -> dict:
    """The edit latency: ``edits`` moves of the box, measured as the module docstring says."""
    from anim import load
    from anim.preview.app import Preview

    xs = [1.2 + 0.02 * ((i % 2) * 2 - 1) * (1 + i // 2 % 5) for i in range(WARM_EDITS + edits + 1)]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "edit.toml"
        texts = [EDIT_SCENE.format(width=size[0], height=size[1], x=x) for x in xs]
        _write(path, texts[0])
        rows = []
        with Preview(str(path), stream=io.StringIO()) as preview:
            page = page_factory()
            page.goto(preview.url)
            page.evaluate(_SHOWN_JS, 0)
            for i, text in enumerate(texts[1:]):
                version = page.evaluate("window.preview.shown.version")
                _write(path, text)
                written = time.time()
                decoded, info = page.evaluate(_NEXT_JS, version)
                if i >= WARM_EDITS:
                    rows.append({"latency_ms": decoded - 1e3 * written, "frame_ms": info["ms"],
                                 "load_ms": info.get("ms_load", 0.0), "quantise_ms": info["ms_quantise"],
                                 "encode_ms": info.get("ms_encode", 0.0),
                                 "retessellated": info["retessellated"], "rebuilt": info["rebuilt"]})
            page.close()
        scenes = []
        for text in texts[WARM_EDITS:]:
            _write(path, text)
            scenes.append(load(path))
    alone = _driver_alone_ms(scenes)
    latency = statistics.median(r["latency_ms"] for r in rows)
    frame = statistics.median(r["frame_ms"] for r in rows)
    return {"size": list(size), "edits": edits, "latency_ms": latency, "frame_ms": frame,
            "alone_ms": statistics.median(alone), "overhead_ms": latency - frame,
            "load_ms": statistics.median(r["load_ms"] for r in rows),
            "quantise_ms": statistics.median(r["quantise_ms"] for r in rows),
            "encode_ms": statistics.median(r["encode_ms"] for r in rows),
            "incremental": all(r["retessellated"] == ["mover"] and not r["rebuilt"] for r in rows),
            "rows": rows}


def scrub_rows(page_factory, scene_path: Path) -> dict:
    """Scrubbing the demo: every frame in turn in the page, against a driver alone."""
    from anim import load
    from anim.driver import Driver
    from anim.preview.app import Preview

    with Preview(str(scene_path), stream=io.StringIO()) as preview:
        n = preview.session.scene.frame_count
        page = page_factory()
        page.goto(preview.url)
        page.evaluate(_SHOWN_JS, 0)
        page_ms = page.evaluate(_SCRUB_JS, n)
        frames_ms = [h["ms"] for h in page.evaluate("window.preview.history") if h["k"] > 0]
        page.close()
    driver = Driver(load(scene_path))
    driver.render(0)
    t0 = time.perf_counter()
    for k in range(1, n):
        driver.render(k)
    alone_ms = 1e3 * (time.perf_counter() - t0)
    return {"scene": scene_path.name, "frames": n - 1, "page_fps": (n - 1) / (page_ms / 1e3),
            "alone_fps": (n - 1) / (alone_ms / 1e3), "preview_frame_ms": statistics.median(frames_ms),
            "alone_frame_ms": alone_ms / (n - 1)}


def preview_rows(edits: int = 20, size: tuple[int, int] = (640, 480)) -> dict:
    """Both measurements, in one browser."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise ToolError("--preview needs playwright: pip install playwright (or '.[test]')") from None
    with sync_playwright() as p:
        browser = _browser(p)
        try:
            edit = edit_rows(browser.new_page, edits, size)
            scrub = scrub_rows(browser.new_page, scene_folder() / "rolling_ball.toml")
        finally:
            browser.close()
    return {"edit": edit, "scrub": scrub, "load_average": os.getloadavg(), "cores": os.cpu_count()}


def preview_markdown(res: dict) -> str:
    e, s = res["edit"], res["scrub"]
    w, h = e["size"]
    goal = e["frame_ms"] + 40.0
    load = ", ".join(f"{x:.1f}" for x in res["load_average"])
    return "\n".join([
        f"On {res['cores']} cores, load average after the run {load} (the machine is shared: compare the "
        "rows of one run).",
        "",
        f"Edit of the scene file to the new frame decoded in the page ({w}x{h}, median of {e['edits']} edits "
        f"moving one small box; {'only the box re-tessellated' if e['incremental'] else 'NOT incremental'}):",
        "",
        "| | ms |",
        "|---|---:|",
        f"| file written -> frame decoded in the page | {e['latency_ms']:.1f} |",
        f"| the renderer's incremental frame, in the preview | {e['frame_ms']:.1f} |",
        f"| the same edits, a driver alone | {e['alone_ms']:.1f} |",
        f"| overhead (latency - frame) | {e['overhead_ms']:.1f} |",
        f"| of it: reading and checking the file | {e['load_ms']:.1f} |",
        f"| of it: the frame to 8 bits (anim.Frame.to_uint8) | {e['quantise_ms']:.1f} |",
        f"| of it: PNG encoding | {e['encode_ms']:.1f} |",
        "",
        f"Goal: at most frame + 40 ms = {goal:.1f} ms: {'met' if e['latency_ms'] <= goal else 'NOT met'}.",
        "",
        f"Scrubbing {s['scene']} ({s['frames']} frames, each asked once the last is shown):",
        "",
        "| | frames/s | ms/frame |",
        "|---|---:|---:|",
        f"| in the page | {s['page_fps']:.1f} | {1e3 / s['page_fps']:.1f} |",
        f"| a driver alone | {s['alone_fps']:.1f} | {s['alone_frame_ms']:.1f} |",
        f"| (the renderer inside the preview) | | {s['preview_frame_ms']:.1f} |",
    ])
