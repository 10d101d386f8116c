"""The output side of a render: frames in, files and messages out.

A :class:`FrameSink` takes any iterator of ``(k, frame, stats)`` (the local
driver loop, the Dask chunks) and writes what the
:class:`~anim.request.RenderRequest` asks for:

- the MP4 (:class:`anim.video.VideoWriter`) or the PNG still;
- the PNG frames folder (``--png-dir``), unless the source wrote it itself;
  with ``--resume`` :meth:`FrameSink.kept` reads the frames already there;
- the statistics (``--stats``), one JSON line per rendered frame, written
  to ``.<name>.partial`` beside the target and renamed when the render ends
  (kept on Ctrl-C, discarded on a failure, like the video);
- the progress bar and the closing message.

Ctrl-C finishes the frame in hand and keeps a playable MP4 of the frames so
far (exit status 130).  Any exception discards the partial outputs, so a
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
from anim.video import PngSequenceWriter, VideoWriter, write_png

__all__ = ["FrameSink", "finished_png"]

#: Exit status of a render stopped by Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED = 130


def finished_png(path, width: int, height: int):
    """The frame in ``path`` if it is a PNG that decodes to height x width RGB, else None."""
    import imageio.v3 as iio

    try:
        frame = iio.imread(path, extension=".png")
    except Exception:  # missing, truncated, not a PNG: render it again
        return None
    if frame.dtype != "uint8" or frame.shape != (height, width, 3):
        return None
    return frame


class FrameSink:
    """Write a render's frames, statistics and messages.

    Parameters
    ----------
    request : anim.request.RenderRequest
        Its ``outputs``, ``frames`` and the scene's size and fps are used.
    source_writes_pngs : bool
        The frames' source writes ``--png-dir`` itself (the Dask workers do):
        the sink does not write them again.

    Notes
    -----
    The source yields ``(k, frame, stats)``: ``k`` the frame index, in
    order; ``frame`` an ndarray of shape (H, W, 3), uint8; ``stats`` a dict
    for the statistics file, or None for a frame kept from the PNG folder
    by ``--resume`` (not rendered: no statistics row, no PNG rewritten).
    """

    def __init__(self, request, *, source_writes_pngs: bool = False):
        self.outputs = request.outputs
        self.frames = request.frames
        camera = request.scene.camera
        self.width, self.height, self.fps = camera.width, camera.height, request.scene.fps
        self.pngs = None
        if self.outputs.png_dir and (self.outputs.resume or not source_writes_pngs):
            self.pngs = PngSequenceWriter(self.outputs.png_dir, start=self.frames.start)
        self._write_pngs = not source_writes_pngs
        self._interrupted = self._waiting = False

    def kept(self, k: int) -> np.ndarray | None:
        """With ``--resume``: frame ``k`` from the PNG folder if it is finished there, else None."""
        if not (self.outputs.resume and self.pngs):
            return None
        return finished_png(self.pngs.path_of(k), self.width, self.height)

    def run(self, frames: Iterable, *, stop_waiting: bool = False) -> int:
        """Write every frame of ``frames``; the exit status (0, or 130 after Ctrl-C).

        Parameters
        ----------
        frames : iterable of (int, ndarray, dict or None)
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
            partial video and statistics.
        """
        out = self.outputs
        total = len(self.frames)
        stats_tmp = out.stats.with_name(f".{out.stats.name}.partial") if out.stats else None
        stats_file = open(stats_tmp, "w") if stats_tmp else None
        video = None if out.is_png else VideoWriter(out.path, self.fps, self.width, self.height,
                                                    quiet=out.quiet)
        it: Iterator = iter(frames)
        old_handler = signal.signal(signal.SIGINT, self._on_sigint)
        done = resumed = 0
        failed = False
        try:
            with Progress(total, quiet=out.quiet, label=out.path.name) as bar:
                for k, frame, stats in self._each(it, stop_waiting):
                    if stats is None:
                        resumed += 1
                    else:
                        if self.pngs and self._write_pngs:
                            write_png(self.pngs.path_of(k), frame)
                        if stats_file:
                            stats_file.write(json.dumps(stats) + "\n")
                    if video is None:
                        write_png(out.path, frame)
                    else:
                        video.write(frame)
                    done += 1
                    bar.update()
                    if self._interrupted:
                        break
        except BaseException:
            failed = True
            if video is not None:
                video.abort()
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
        if video is not None:
            video.close(keep=True)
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
            print(f"interrupted: kept {done} finished frame(s) of {total} in {out.path}", file=sys.stderr)
            return INTERRUPTED
        if not out.quiet:
            note = f", {resumed} kept from {out.png_dir}" if resumed else ""
            print(f"wrote {out.path} ({done} frame(s){note})", file=sys.stderr)
        return 0
