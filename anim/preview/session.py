"""The preview's one renderer: frames, hot reload and pixel chains.

A :class:`Session` keeps one :class:`anim.driver.Driver` alive for the life
of the preview, so every frame after the first is incremental: scrubbing
to frame k is the timeline frame k after the frame on screen, a camera
orbit is a camera change (:mod:`anim.preview.orbit`), and a reload of the
edited scene file is a timeline frame too.  The reloaded scene's timeline
replaces the driver's, and the driver compares the new state with the one
on screen (:meth:`engine.scene.Surface.geometry_state`), so only the
surfaces whose definition changed are re-tessellated
(:meth:`engine.render.Renderer.update`).

Files the scene names are watched too (:mod:`anim.preview.watch`).  A mesh
file that changed under a surface whose definition did not is
re-tessellated from the new file (:meth:`engine.render.Renderer.update_surface`);
an environment image that changed is read again by the next frame's tables
(the engine's image cache is keyed by the file's size and time); a texture
that changed rebuilds the renderer, because the material tables compare
textures by path.

Everything that touches the renderer runs on one thread of the session's
own (numba's kernels and the store are not for concurrent use); the
server's request threads and the watcher hand it jobs and wait.  A bad
request value raises :class:`BadRequest`; an invalid edit keeps the last
good scene and frame and is reported as the loader's one-line message.
"""

from __future__ import annotations

import base64
import os
import queue
import sys
import threading
import time
from collections import OrderedDict
from concurrent.futures import Future
from typing import Callable, Mapping

import numpy as np

from anim.compiling import CompileNotice
from anim.driver import Driver
from anim.frame import Frame
from anim.preview.chain import pixel_report
from anim.preview.orbit import Orbit, OrbitTimeline
from anim.preview.png import encode_png
from anim.preview.watch import Watcher, file_stamp
from anim.request import UsageError, check_memory
from anim.sceneio import load
from engine.scene.gltf import GltfError, is_gltf, read_gltf
from engine.kinds import kind_of
from engine.render import DEFAULT_HIT_TEST
from engine.scene import Scene
from engine.scene.loader import SceneError

__all__ = ["BadRequest", "Session", "named_files", "with_resources"]

#: Frames kept to encode the next ones against (:meth:`Session.frame`'s ``base``).
RECENT = 4
#: A reload's frame (PNG) up to this size goes to the pages with its event.
PUSH_BYTES = 256 * 1024
#: Seconds between the page's compile notices while numba compiles.
NOTICE_EVERY = 0.5


class BadRequest(ValueError):
    """A request value that cannot be served (a frame out of range, a pixel outside the image)."""


def named_files(scene: Scene) -> list[str]:
    """The absolute paths of the files ``scene`` names: meshes, textures, the environment image
    (a glTF file its surfaces or textures come from is named as their ``path``, with the files
    beside it that it reads: :func:`with_resources`)."""
    paths = []
    for s in scene.surfaces:
        path = s.geometry.get("path") if isinstance(s.geometry, Mapping) else None
        if isinstance(path, str):
            paths.append(path)
        texture = getattr(s.material, "texture", None)
        if texture is not None:
            paths.append(texture.path)
    env = scene.environment
    if env is not None and env.kind == "image" and env.path:
        path = env.path
        if not os.path.isabs(path) and not os.path.exists(path) and scene.source:
            path = os.path.join(os.path.dirname(os.path.abspath(scene.source)), path)
        paths.append(path)
    return with_resources(dict.fromkeys(os.path.abspath(p) for p in paths))


def with_resources(paths) -> list[str]:
    """``paths`` and, after each glTF file, the external files it reads (a ``.gltf``'s ``.bin``
    and images: ``engine.scene.gltf.Asset.files``), each once."""
    out = {}
    for p in paths:
        out[p] = None
        if is_gltf(p):
            try:
                out.update(dict.fromkeys(read_gltf(p).files))
            except (GltfError, OSError):  # a broken file: the scene's own load says what is wrong
                pass
    return list(out)


def _texture_paths(scene: Scene) -> set[str]:
    return set(with_resources(os.path.abspath(s.material.texture.path) for s in scene.surfaces
                              if getattr(s.material, "texture", None) is not None))


class RenderThread:
    """One daemon thread that runs the jobs it is given in turn (the renderer's thread).

    A daemon, unlike :class:`concurrent.futures.ThreadPoolExecutor`'s threads
    (which the interpreter waits for at exit), so that Ctrl-C during a long
    first compile ends the preview at once.
    """

    def __init__(self):
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name="preview-render", daemon=True)
        self._thread.start()

    def submit(self, fn, *args) -> Future:
        if self._closed:
            raise RuntimeError("the render thread is closed")
        future = Future()
        self._jobs.put((future, fn, args))
        return future

    def close(self, wait: bool = True) -> None:
        """Run no more jobs (those queued are cancelled); ``wait`` for the one running."""
        self._closed = True
        self._jobs.put(None)
        if wait:
            self._thread.join()

    def _serve(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                break
            future, fn, args = job
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(*args))
            except BaseException as exc:  # noqa: BLE001  (handed to the waiting request)
                future.set_exception(exc)
        while True:  # closed: cancel what is left, so that no request waits for ever
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                return
            if job is not None:
                job[0].cancel()


class Session:
    """One scene file, its renderer and the frame on screen.

    Parameters
    ----------
    scene_path : str
        A ``.toml`` scene file or a ``.py`` scene module.
    size : (int, int), optional
        (width, height) overriding the camera's, at every load.
    hit_test : {"paper", "surfel"}
    publish : callable, optional
        ``publish(event, data)`` tells the pages: ``"state"`` (the scene, the
        error), ``"frame"`` (a new frame of the view on screen is ready),
        ``"compiling"``.
    stream : text file, optional
        Where the compile notice is printed (default ``sys.stderr``).

    Raises
    ------
    engine.scene.loader.SceneError, anim.request.UsageError
        The scene cannot be loaded, or needs more memory than half the
        machine's (before anything starts).
    """

    def __init__(self, scene_path: str, size: tuple[int, int] | None = None,
                 hit_test: str = DEFAULT_HIT_TEST, publish: Callable[[str, dict], None] | None = None,
                 stream=None):
        self.scene_path = os.path.abspath(scene_path)
        self.size = size
        self.hit_test = hit_test
        self.publish = publish or (lambda event, data: None)
        self.stream = sys.stderr if stream is None else stream
        self._lock = threading.Lock()  # the snapshot the request threads read
        self.scene = self._load()
        self._stamps = {p: file_stamp(p) for p in named_files(self.scene)}
        self.version = 1
        self.error: str | None = None
        self.k = 0
        self.orbit = Orbit()
        self.driver = Driver(self.scene, hit_test=hit_test)
        self.driver.timeline = OrbitTimeline(self.scene)
        self._shown = None  # (version, k, orbit) of the cached frame
        self._rgb = None  # its 8-bit pixels
        self._encodings: dict = {}  # and their PNGs: base frame id (or None) -> (png, patch, ms)
        self._serial = 0  # frame ids
        self._last_image = None  # the linear image of the cached frame
        self._last_shown = None  # the view and exposure its pixels were made with
        self._recent: OrderedDict = OrderedDict()  # id -> pixels of the last RECENT frames
        self._info: dict = {}
        self._executor = RenderThread()
        self._reload_queued = False
        self._notice: CompileNotice | None = None
        self._compile = {"compiled": False, "active": False, "seconds": 0.0}
        self._closed = threading.Event()
        self._first = None
        self.watcher = Watcher(self.scene_path, lambda paths: self.request_reload())
        self.watcher.watch(self._stamps, self._stamps)

    # -- life ---------------------------------------------------------------
    def start(self) -> Session:
        """Start rendering the first frame (and compiling, on a cold cache) and watching the files."""
        from engine.jit import warmup

        self._notice = CompileNotice(stream=self.stream).__enter__()
        # on an empty cache the trace kernels compile in a second process meanwhile (engine/jit/warmup.py)
        warmup.start(hit_test=self.hit_test, animated=True)
        threading.Thread(target=self._tick, name="preview-compile", daemon=True).start()
        self._first = self._executor.submit(self._show, 0, Orbit())
        self.watcher.start()
        return self

    def close(self, wait: bool = True) -> None:
        """Stop watching and rendering; ``wait``: for the frame in hand to finish
        (not after Ctrl-C: a first compile can take minutes)."""
        from engine.jit import warmup

        self._closed.set()
        self.watcher.close()
        self._executor.close(wait)
        warmup.cancel()
        if self._notice is not None:
            self._notice.close()

    def _tick(self) -> None:
        """Tell the pages while numba compiles (the first start on a cold cache)."""
        last = 0.0
        while not self._closed.wait(NOTICE_EVERY):
            notice = self._notice
            if notice is None or not notice.compiled:
                continue
            seconds = notice.seconds
            active = seconds > last
            if active or self._compile["active"]:
                with self._lock:
                    self._compile = {"compiled": True, "active": active, "seconds": round(seconds, 1)}
                self.publish("compiling", dict(self._compile))
            last = seconds

    def _run(self, fn, *args):
        """Run ``fn(*args)`` on the render thread and return its result (or raise its error)."""
        return self._executor.submit(fn, *args).result()

    # -- what the pages ask for ---------------------------------------------
    def state(self) -> dict:
        """The scene as the page shows it, and the last reload's error (None if it loaded)."""
        with self._lock:
            scene, n = self.scene, self.scene.camera.samples
            return {
                "version": self.version, "name": scene.name, "source": os.path.basename(self.scene_path),
                "frame_count": scene.frame_count, "fps": scene.fps,
                "width": scene.camera.width, "height": scene.camera.height, "samples": n,
                "error": self.error, "frame": self.k, "orbit": self.orbit._asdict(),
                "compiling": dict(self._compile),
            }

    def frame(self, k: int, orbit: Orbit = Orbit(), base: int | None = None) -> tuple[bytes, dict]:
        """Frame ``k`` of the current scene seen through ``orbit``: (a PNG file, its statistics).

        Parameters
        ----------
        k : int
        orbit : Orbit
        base : int, optional
            The ``id`` (in the statistics) of a frame the caller holds.  If it
            is one of the last :data:`RECENT` frames rendered, the PNG holds
            only the smallest rectangle of pixels that differ from it, at
            ``info["patch"] = [x, y, width, height]`` (an edit that moves a
            small surface changes a small part of the image: less to encode,
            send and decode); else the whole frame, and ``info["patch"]`` is
            None.

        The frame on screen is served from the cache without waiting for the
        render thread.

        Raises
        ------
        BadRequest
            ``k`` is not a frame of the scene.
        """
        with self._lock:
            if self._shown == (self.version, k, orbit) and base in self._encodings:
                return self._answer(base)
        return self._run(self._frame, k, orbit, base)

    def _answer(self, base: int | None) -> tuple[bytes, dict]:
        """The cached frame's PNG against ``base`` and a copy of its statistics; under the lock."""
        png, patch, ms = self._encodings[base]
        return png, {**self._info, "patch": patch, "ms_encode": ms}

    def chain(self, k: int, orbit: Orbit, x: int, y: int) -> str:
        """The refraction chain of image pixel (x, y) in frame ``k`` (:func:`anim.preview.chain.pixel_report`).

        With N x N samples per pixel, the chain is that of the pixel's base
        sample, (N x + N // 2, N y + N // 2) of the sample grid.
        """
        return self._run(self._chain, k, orbit, x, y)

    def request_reload(self) -> None:
        """Load the scene file again, on the render thread (one reload queued at a time)."""
        with self._lock:
            if self._reload_queued or self._closed.is_set():
                return
            self._reload_queued = True
        try:
            self._executor.submit(self._reload)
        except RuntimeError:  # closing: the executor takes no more jobs
            pass

    # -- on the render thread -----------------------------------------------
    def _load(self, frame: int | None = None) -> Scene:
        """The scene file, loaded and checked; its memory estimate is checked at every
        frame, or at ``frame`` only (a reload: the frame about to be shown, 3-7 ms where
        the demo's 72 frames take 90 ms of the reload's latency; scrubbing does not check)."""
        scene = load(self.scene_path)
        if self.size is not None:
            scene = scene.with_size(*self.size)
        if frame is None:
            check_memory(scene, 0, scene.frame_count, None)
        else:
            k = min(frame, scene.frame_count - 1)
            check_memory(scene, k, k + 1, None)
        return scene

    def _frame(self, k: int, orbit: Orbit, base: int | None) -> tuple[bytes, dict]:
        self._show(k, orbit)
        self._encode(base)
        with self._lock:
            return self._answer(base)

    def _encode(self, base: int | None) -> None:
        """Encode the cached frame against ``base`` (once): the whole frame, or the
        rectangle of pixels that differ from recent frame ``base``."""
        if base in self._encodings:
            return
        t0 = time.perf_counter()
        rgb, old = self._rgb, self._recent.get(base)
        patch = None
        if old is not None and old.shape == rgb.shape:
            h = rgb.shape[0]
            # compared as rows of bytes: a reduction over the last axis of 3 is 70x slower
            differ = rgb.reshape(h, -1) != old.reshape(h, -1)
            rows, cols = np.flatnonzero(differ.any(axis=1)), np.flatnonzero(differ.any(axis=0)) // 3
            y0, y1, x0, x1 = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) if rows.size else (0, 1, 0, 1)
            patch = [int(x0), int(y0), int(x1 - x0), int(y1 - y0)]
            rgb = rgb[y0:y1, x0:x1]
        png = encode_png(rgb)
        with self._lock:
            self._encodings[base] = (png, patch, round(1e3 * (time.perf_counter() - t0), 3))

    def _show(self, k: int, orbit: Orbit, retessellated: tuple[str, ...] = ()) -> dict:
        """Bring the renderer to frame ``k`` through ``orbit`` (if it is not there); the frame's statistics."""
        count = self.scene.frame_count
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < count:
            raise BadRequest(f"frame {k!r}: the scene has frames 0..{count - 1}")
        key = (self.version, k, orbit)
        if key == self._shown:
            return self._info
        driver = self.driver
        driver.timeline.orbit = orbit
        t0 = time.perf_counter()
        try:
            image, stats = driver.render(k)
        except Exception:
            driver.renderer = None  # a renderer that failed half-way is not trusted again
            with self._lock:
                self._shown = None
            self._last_image = None
            raise
        t1 = time.perf_counter()
        rgb = self._quantise(image)
        t2 = time.perf_counter()
        info = stats.as_dict()
        info["retessellated"] = list(retessellated) + [s for s in info["retessellated"]
                                                       if s not in retessellated]
        info["surfaces_retessellated"] = len(info["retessellated"])
        self._serial += 1
        info.update(id=self._serial, version=self.version, frame_count=count, width=rgb.shape[1],
                    height=rgb.shape[0], ms=round(1e3 * (t1 - t0), 3), ms_quantise=round(1e3 * (t2 - t1), 3),
                    tiles_retraced=int(driver.renderer.last_retraced_tiles), orbit=orbit._asdict())
        self._recent[self._serial] = rgb
        while len(self._recent) > RECENT:
            self._recent.popitem(last=False)
        with self._lock:
            self.k, self.orbit = k, orbit
            self._shown, self._rgb, self._encodings, self._info = key, rgb, {}, info
        self._last_image = image
        return info

    def _quantise(self, image: np.ndarray) -> np.ndarray:
        """The frame's 8-bit pixels, as render_frame's :meth:`anim.Frame.to_uint8` gives them.

        The scene's ``view`` and ``exposure`` apply.  The conversion is per
        pixel, so (while they stay the same) only the rectangle of pixels whose
        colours differ from the last frame's (bit for bit) is converted again;
        an incremental frame changes a small part of the image, and the whole
        conversion costs 5 ms at 640 x 480.
        """
        last = self._last_image
        shown = (self.scene.view, float(self.scene.exposure))  # what the pixels store of the colours
        if last is None or last.shape != image.shape or self._rgb is None or shown != self._last_shown:
            self._last_shown = shown
            return Frame(image, view=shown[0], exposure=shown[1]).to_uint8()
        h = image.shape[0]
        differ = image.reshape(h, -1) != last.reshape(h, -1)
        rows = np.flatnonzero(differ.any(axis=1))
        rgb = self._rgb.copy()  # the last frame's pixels are kept (Session.frame's base): not changed in place
        if rows.size:
            cols = np.flatnonzero(differ.any(axis=0)) // image.shape[2]
            y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
            rgb[y0:y1, x0:x1] = Frame(np.ascontiguousarray(image[y0:y1, x0:x1]), view=shown[0],
                                      exposure=shown[1]).to_uint8()
        return rgb

    def _chain(self, k: int, orbit: Orbit, x: int, y: int) -> str:
        camera = self.scene.camera
        w, h, n = camera.width, camera.height, camera.samples
        for name, value, most in (("x", x, w), ("y", y, h)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < most:
                raise BadRequest(f"pixel {name} = {value!r} is outside the {w}x{h} image "
                                 f"({name} in 0..{most - 1})")
        self._show(k, orbit)
        sx, sy = n * x + n // 2, n * y + n // 2
        renderer = self.driver.renderer
        colour, chain = renderer.trace_pixel(sx, sy)
        return pixel_report(renderer, sx, sy, colour, chain)

    def _reload(self) -> None:
        with self._lock:
            self._reload_queued = False
        try:
            self._reload_now()
        except Exception as exc:  # noqa: BLE001  (a bug, not the user's file: say so, keep serving)
            print(f"preview: the reload failed: {type(exc).__name__}: {exc}", file=self.stream)
            with self._lock:
                self.error = f"the preview failed to reload: {type(exc).__name__}: {exc}"
            self.publish("state", self.state())

    def _reload_now(self) -> None:
        before = {p: file_stamp(p) for p in self._stamps}  # stamped before reading: a later write is seen again
        t0 = time.perf_counter()
        try:
            scene = self._load(self.k)
        except (SceneError, UsageError) as exc:
            with self._lock:
                self.error = str(exc)
            self.publish("state", self.state())
            return
        ms_load = round(1e3 * (time.perf_counter() - t0), 3)
        named = named_files(scene)
        stamps = {p: before[p] if p in before else file_stamp(p) for p in named}
        self.watcher.watch(named, stamps)
        touched = {p for p in named if p in self._stamps and stamps[p] != self._stamps[p]}
        self._stamps = stamps
        timeline = OrbitTimeline(scene, self.orbit)
        k = min(self.k, scene.frame_count - 1)
        forced = self._touch_meshes(timeline, k, touched)
        base = self._serial  # the frame the pages show
        if touched & _texture_paths(scene):
            self.driver.renderer = None
        self.driver.timeline = timeline
        with self._lock:
            self.scene, self.error = scene, None
            self.version += 1
        self.publish("state", self.state())
        try:
            info = self._show(k, self.orbit, forced)
            info["ms_load"] = ms_load  # reading and checking the scene file (and the files it names)
            self._encode(base)  # what the page asks for next
        except Exception as exc:  # noqa: BLE001  (shown in the page; the preview stays up)
            with self._lock:
                self.error = f"{os.path.basename(self.scene_path)}: the frame failed: {type(exc).__name__}: {exc}"
            self.publish("state", self.state())
            return
        with self._lock:
            png, info = self._answer(base)
        # the frame rides with its event when it is small (a reload's patch mostly is): no request to wait for
        extra = {"base": base, "png": base64.b64encode(png).decode()} if len(png) <= PUSH_BYTES else {}
        self.publish("frame", {**info, **extra})

    def _touch_meshes(self, timeline: OrbitTimeline, k: int, touched: set[str]) -> tuple[str, ...]:
        """Re-tessellate the mesh surfaces whose file changed on disk but whose definition did not
        (those whose definition changed are the driver's); their ids."""
        renderer = self.driver.renderer
        if not touched or renderer is None:
            return ()
        old = renderer.scene
        new = timeline.at(timeline.frame_time(k))
        if len(old.surfaces) != len(new.surfaces):  # the driver rebuilds everything
            return ()
        forced = []
        for index, (a, b) in enumerate(zip(old.surfaces, new.surfaces)):
            path = a.geometry.get("path") if kind_of(a).load is not None else None  # a kind that reads a file
            if path is not None and touched.intersection(with_resources([os.path.abspath(path)])) \
                    and a.geometry_state() == b.geometry_state():
                renderer.update_surface(index, a)
                forced.append(b.id)
        return tuple(forced)
