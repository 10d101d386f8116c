"""The output side of a render: frames in, files and messages out.

A :class:`FrameSink` takes any iterator of ``(k, frame, stats)`` (the local
driver loop, the Dask chunks) and writes what the
:class:`~anim.request.RenderRequest` asks for:

- every ``-o``: MP4 or WebM (:class:`anim.outputs.video.VideoWriter`), GIF
  (:class:`anim.outputs.video.GifWriter`), a PNG still, numbered PNGs,
  OpenEXR stills and numbered ones (:func:`anim.outputs.exr.write_exr`:
  linear colour and the ``--aov`` render outputs);
- the ``--png-dir`` frames, unless the source wrote the numbered PNGs
  itself; with ``--resume`` :meth:`FrameSink.kept` reads the frames
  already there;
- the statistics (``--stats``), one JSON line per rendered frame, written
  to ``.<name>.partial`` beside the target and renamed when the render ends
  (kept on Ctrl-C, discarded on a failure, like the video);
- the progress bar and the closing message.

Each frame is converted once per bit depth that some output takes: 8 bits
(``to_uint8``) for video, GIF and 8-bit PNGs, 16 bits (``to_uint16``) for
``--bit-depth 16`` PNGs.

Ctrl-C finishes the frame in hand and keeps a playable video of the frames
so far (exit status 130).  Any exception discards the partial outputs, so a
finished output is never replaced by a partial one, and propagates.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from typing import Iterable, Iterator

import numpy as np

from anim.progress import Progress
from anim.outputs.exr import write_exr
from anim.outputs.video import GifWriter, PngSequenceWriter, VideoWriter, to_uint16, to_uint8, write_png

__all__ = ["FrameSink", "Pixels", "finished_png"]

#: Exit status of a render stopped by Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED = 130


def finished_png(path, width: int, height: int, bit_depth: int = 8):
    """The frame in ``path`` if it is a PNG that decodes to height x width RGB
    at ``bit_depth`` (uint8 for 8, uint16 for 16), else None."""
    if bit_depth == 16:
        from anim.outputs.pngio import decode_png16

        try:
            with open(path, "rb") as f:
                frame = decode_png16(f.read())
        except OSError:
            return None
        return frame if frame is not None and frame.shape == (height, width, 3) else None
    import imageio.v3 as iio

    try:
        # read the bytes first: imageio leaves its file open when decoding fails
        # (a ResourceWarning whenever the garbage collector gets to it)
        with open(path, "rb") as f:
            data = f.read()
        frame = iio.imread(data, extension=".png")
    except Exception:  # missing, truncated, not a PNG: render it again
        return None
    if frame.dtype != "uint8" or frame.shape != (height, width, 3):
        return None
    return frame


class Pixels:
    """One frame as each output takes it, each conversion made at most once.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3) or None
        float: the linear image (``to_uint8`` / ``to_uint16`` of its displayed
        values, ``view`` and ``exposure``); uint8 or
        uint16: a frame already quantised (kept by ``--resume``, or from a
        source that sends 8 bits), converted to the other depth by scaling
        (``* 257``; ``/ 257`` rounded, which can differ by one level from
        quantising the float image); None: a source that sent no pixels
        because no output needs them.
    view, exposure
        ``[scene] view`` and ``exposure`` (:func:`engine.color.display`).
    """

    def __init__(self, frame, view: str = "raw", exposure: float = 0.0):
        self.frame = None if frame is None else np.asarray(frame)
        self.view, self.exposure = view, exposure
        self._at = {}

    def at(self, bit_depth: int) -> np.ndarray:
        """The frame as uint8 (``bit_depth`` 8) or uint16 (16), shape (H, W, 3)."""
        if bit_depth not in self._at:
            self._at[bit_depth] = self._convert(bit_depth)
        return self._at[bit_depth]

    def _convert(self, bit_depth: int) -> np.ndarray:
        f = self.frame
        if f is None:
            raise ValueError("the frame source sent no pixels, but an output needs them")
        want = np.uint8 if bit_depth == 8 else np.uint16
        if f.dtype == want:
            return f
        if f.dtype == np.uint8:
            return f.astype(np.uint16) * np.uint16(257)
        if f.dtype == np.uint16:
            return np.rint(f / 257.0).astype(np.uint8)
        return (to_uint8 if bit_depth == 8 else to_uint16)(f, self.view, self.exposure)


class FrameSink:
    """Write a render's frames, statistics and messages.

    Parameters
    ----------
    request : anim.request.RenderRequest
        Its ``outputs``, ``frames`` and the scene's size and fps are used.
    source_writes_pngs : bool
        The frames' source writes the numbered PNGs (``-o f_####.png``,
        ``--png-dir``) itself (the Dask workers do): the sink does not
        write them again.

    Notes
    -----
    The source yields ``(k, frame, stats)``: ``k`` the frame index, in
    order; ``frame`` an ndarray of shape (H, W, 3), the linear float image
    (float32), or the frame quantised as uint8 or uint16 (see
    :class:`Pixels`), or None when the sink writes nothing from it (a
    source that wrote every output itself); ``stats`` a dict for the
    statistics file, or None for a frame kept from the numbered PNGs by
    ``--resume`` (not rendered: no statistics row, no PNG rewritten).
    """

    def __init__(self, request, *, source_writes_pngs: bool = False):
        self.outputs = request.outputs
        self.frames = request.frames
        camera = request.scene.camera
        self.width, self.height, self.fps = camera.width, camera.height, request.scene.fps
        # what the 8- and 16-bit outputs store of the linear frames (docs/scene-format.md "Colour management")
        self.view, self.exposure = request.scene.view, float(request.scene.exposure)
        self.srgb = self.view == "srgb"
        self.sequences = self.outputs.sequences
        if self.sequences and (self.outputs.resume or not source_writes_pngs):
            for seq in self.sequences:  # makes sure each folder is there
                PngSequenceWriter(seq.path.parent, seq.pattern, start=self.frames.start)
        self._write_pngs = not source_writes_pngs
        self._interrupted = self._waiting = False

    def kept(self, k: int) -> np.ndarray | None:
        """With ``--resume``: frame ``k`` if every numbered PNG output holds it
        finished (the first one's pixels, uint8 or uint16), else None."""
        if not (self.outputs.resume and self.sequences):
            return None
        first = None
        for seq in self.sequences:
            frame = finished_png(seq.path_of(k), self.width, self.height, self.outputs.bit_depth)
            if frame is None:
                return None
            first = frame if first is None else first
        return first

    def _open_writers(self) -> list:
        out = self.outputs
        writers = []
        try:
            for t in out.targets:
                if t.is_video:
                    writers.append(VideoWriter(t.path, self.fps, self.width, self.height,
                                               crf=out.crf, quiet=out.quiet, srgb=self.srgb))
                elif t.kind == "gif":
                    writers.append(GifWriter(t.path, self.fps, self.width, self.height,
                                             quiet=out.quiet))
        except BaseException:
            for w in writers:
                w.abort()
            raise
        return writers

    def _write(self, k: int, frame, stats, writers: list, stats_file) -> None:
        """Every output of one frame."""
        out = self.outputs
        # a source may send the frame with its render outputs (anim.frame.Frame): EXRs take both
        linear, aovs = getattr(frame, "image", frame), getattr(frame, "aovs", None)
        pixels = Pixels(linear, self.view, self.exposure)
        if stats is not None:  # a rendered frame (not one kept by --resume): its linear colours
            for t in out.exrs:
                asked = {name: aovs[name] for name in out.aovs} if out.aovs else None
                write_exr(t.path if t.kind == "exr" else t.path_of(k), linear, asked)
        if stats is not None:
            if self._write_pngs:
                for seq in self.sequences:
                    write_png(seq.path_of(k), pixels.at(out.bit_depth), self.srgb)
            if stats_file:
                stats_file.write(json.dumps(stats) + "\n")
        for t in out.targets:
            if t.kind == "png":
                write_png(t.path, pixels.at(out.bit_depth), self.srgb)
        for w in writers:
            w.write(pixels.at(8))

    def run(self, frames: Iterable, *, stop_waiting: bool = False) -> int:
        """Write every frame of ``frames``; the exit status (0, or 130 after Ctrl-C).

        Parameters
        ----------
        frames : iterable of (int, ndarray or None, dict or None)
            See the class notes.  Closed (if it has ``close``) when the sink
            stops, so a generator can cancel its remaining work.
        stop_waiting : bool
            Ctrl-C while the sink waits for the next frame stops the wait at
            once (a ``KeyboardInterrupt`` inside the source): right for a
            source that only waits for others (the cluster), wrong for one
            that renders the frame in hand (the local loop).

        Raises
        ------
        BaseException
            Whatever the source or a writer raised, after discarding the
            partial videos, GIFs and statistics.
        """
        out = self.outputs
        total = len(self.frames)
        stats_tmp = out.stats.with_name(f".{out.stats.name}.partial") if out.stats else None
        stats_file = open(stats_tmp, "w") if stats_tmp else None
        writers = []
        it: Iterator = iter(frames)
        old_handler = signal.signal(signal.SIGINT, self._on_sigint)
        done = resumed = 0
        failed = False
        try:
            writers = self._open_writers()
            with Progress(total, quiet=out.quiet, label=out.path.name) as bar:
                for k, frame, stats in self._each(it, stop_waiting):
                    self._write(k, frame, stats, writers, stats_file)
                    resumed += stats is None
                    done += 1
                    bar.update()
                    if self._interrupted:
                        break
        except BaseException:
            failed = True
            for w in writers:
                w.abort()
            raise
        finally:
            signal.signal(signal.SIGINT, old_handler)
            close = getattr(it, "close", None)
            if close is not None:
                close()
            if stats_file:
                stats_file.close()
                if failed:  # like the video: a failed render keeps the previous file
                    stats_tmp.unlink(missing_ok=True)
                else:
                    os.replace(stats_tmp, out.stats)
        for w in writers:
            w.close(keep=True)
        return self._closing_message(done, resumed, total)

    def _each(self, it: Iterator, stop_waiting: bool):
        """The items of ``it``, ending early when Ctrl-C stopped the wait for one."""
        while True:
            try:
                self._waiting = stop_waiting
                item = next(it)
            except StopIteration:
                return
            except KeyboardInterrupt:
                if self._interrupted:  # raised by _on_sigint to stop waiting
                    return
                raise
            finally:
                self._waiting = False
            yield item

    def _on_sigint(self, signum, frame):
        # Finish the frame in hand and keep the video so far; while the sink
        # only waits for a frame (stop_waiting), stop waiting at once.
        self._interrupted = True
        if self._waiting:
            self._waiting = False
            raise KeyboardInterrupt

    def _closing_message(self, done: int, resumed: int, total: int) -> int:
        out = self.outputs
        if self._interrupted:
            print(f"interrupted: kept {done} finished frame(s) of {total} in {out.label}",
                  file=sys.stderr)
            return INTERRUPTED
        if not out.quiet:
            note = f", {resumed} kept from {self.sequences[0].label}" if resumed else ""
            print(f"wrote {out.label} ({done} frame(s){note})", file=sys.stderr)
        return 0
