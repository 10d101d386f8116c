"""Frames out: MP4 (H.264), WebM (VP9), GIF and PNG, written atomically.

Every writer puts its output in a temporary file beside the target (same
folder, so the final ``os.replace`` is an atomic rename) and renames it only
when the output is complete: a crash or an error never leaves a half-written
file under the target's name.

imageio notes (docs/how-it-works.md, "Measured facts"): frames go to ffmpeg one by one
through ``imageio_ffmpeg.write_frames`` (``imageio.v3.imopen(...).write``
would rewrite the file per frame); ``macro_block_size=1`` so that imageio
never rescales; frames are uint8 before they reach imageio (it rescales float
frames per frame).  libx264 with yuv420p needs even sides, so an odd side is
padded with one edge-replicated column or row, and the writer says so.
"""

from __future__ import annotations

import os
import re
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np

from engine.color import stored_integers

__all__ = [
    "CRF",
    "GifWriter",
    "OutputPathError",
    "PngSequenceWriter",
    "VideoWriter",
    "check_writable",
    "even_size",
    "gif_delays",
    "sequence_pattern",
    "to_uint16",
    "to_uint8",
    "write_png",
]

#: Video codecs by suffix: (ffmpeg encoder, what people call it, crf range, default crf).
CRF = {
    ".mp4": ("libx264", "H.264", (0, 51), 18),  # 18 looks lossless
    ".webm": ("libvpx-vp9", "VP9", (0, 63), 24),
}


#: ffmpeg options of an sRGB video (docs/scene-format.md "Colour management"):
#: RGB to YUV with BT.709's matrix (ffmpeg's default is BT.601's), limited
#: range, and the stream's colour tags: BT.709 primaries, the sRGB transfer.
#: The frames' own properties are set too (``setparams``): ffmpeg 9's encoders
#: take the tags from the frames, and the scale filter leaves them unknown.
SRGB_VIDEO_PARAMS = ["-vf", "scale=out_color_matrix=bt709:out_range=tv,setparams=color_primaries=bt709:"
                     "color_trc=iec61966-2-1:colorspace=bt709:range=tv",
                     "-color_primaries", "bt709", "-color_trc", "iec61966-2-1", "-colorspace", "bt709",
                     "-color_range", "tv"]


class OutputPathError(ValueError):
    """The output path cannot be written (bad folder, permissions or extension)."""


def check_writable(path, suffixes: tuple[str, ...] = (".mp4",)) -> Path:
    """Check, before rendering starts, that ``path`` can be written.

    Parameters
    ----------
    path : str or PathLike
        The output file.
    suffixes : tuple of str
        Accepted extensions (case-insensitive).

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    OutputPathError
        With a one-line message naming the path: wrong extension, the folder
        does not exist or is not a folder, the folder is not writable, or the
        path is an existing folder.
    """
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        want = " or ".join(suffixes)
        raise OutputPathError(f"{p}: output must be a {want} file, got extension {p.suffix or '(none)'!r}")
    folder = p.parent
    if not folder.exists():
        raise OutputPathError(f"{p}: folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise OutputPathError(f"{p}: {str(folder)!r} is not a folder")
    if p.is_dir():
        raise OutputPathError(f"{p}: is a folder, not a file")
    # os.access says yes to root for read-only folders; creating a file is the real test.
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=f".{p.name}.probe-")
    except OSError as err:
        raise OutputPathError(f"{p}: folder {str(folder)!r} is not writable ({err.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return p


def to_uint8(image, view: str = "raw", exposure: float = 0.0) -> np.ndarray:
    """round(clip(e, 0, 1) * 255) per channel as uint8 (docs/how-it-works.md,
    "Conventions"), e the displayed value of the linear image c
    (:func:`engine.color.display`; with the defaults e = c).

    Parameters
    ----------
    image : ndarray of float (any shape, typically (H, W, 3))
        The linear colours c.
    view : {"raw", "srgb"}
    exposure : float
        EV (``[scene] view`` and ``exposure``).

    Returns
    -------
    ndarray of the same shape, uint8
        Rounded half to even (``np.rint``, like Python's ``round``).  The
        product is taken in float64, so for float32 input it is exact and
        the result does not depend on the input's precision.  NaN becomes 0.
    """
    return stored_integers(image, view, exposure, 255, np.uint8)


def to_uint16(image, view: str = "raw", exposure: float = 0.0) -> np.ndarray:
    """round(clip(e, 0, 1) * 65535) per channel as uint16: :func:`to_uint8` at 16 bits.

    Parameters
    ----------
    image : ndarray of float (any shape, typically (H, W, 3))
    view, exposure
        As for :func:`to_uint8`.

    Returns
    -------
    ndarray of the same shape, uint16
        Rounded half to even; the product is exact in float64 for float32
        input.  NaN becomes 0.
    """
    return stored_integers(image, view, exposure, 65535, np.uint16)


def even_size(width: int, height: int) -> tuple[int, int, str | None]:
    """The size libx264 yuv420p accepts for a width x height frame, and a note if it differs.

    Returns
    -------
    (encoded_width, encoded_height, note)
        Each odd side grows by one (an edge-replicated column at the right,
        row at the bottom); ``note`` says so, or is None when nothing is padded.
    """
    w, h = width + width % 2, height + height % 2
    added = [what for what, odd in (("a column at the right", w != width),
                                    ("a row at the bottom", h != height)) if odd]
    if not added:
        return w, h, None
    return w, h, (f"note: {width}x{height} has an odd side and H.264 yuv420p needs even "
                  f"sides; the video is {w}x{h}, with {' and '.join(added)} "
                  f"copied from the edge")


def _check_frame(frame, width: int, height: int) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.dtype != np.uint8:
        raise ValueError(f"frame must be uint8 (convert with to_uint8), got {frame.dtype}")
    if frame.shape != (height, width, 3):
        raise ValueError(f"frame must have shape ({height}, {width}, 3), got {frame.shape}")
    return frame


def _partial(target: Path, suffix: str) -> Path:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.partial-", suffix=suffix)
    os.close(fd)
    # mkstemp makes the file private (0600); the output should get the usual
    # permissions of a new file under the user's umask
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return Path(tmp)


class _PartialFileWriter:
    """What every streaming writer shares: frames go to a partial file beside
    the target (:func:`_partial`), which :meth:`close` renames to the target
    or deletes.  A subclass sets ``path`` and calls :meth:`_init_partial`,
    opens its partial file when the first frame comes (``self._tmp``), and
    defines :meth:`_finish` (end the encoder, given whether the frames are
    kept)."""

    def _init_partial(self):
        self.frames_written = 0
        self.closed = False
        self._kept = False
        self._tmp: Path | None = None

    def _finish(self, keep: bool) -> None:
        raise NotImplementedError

    def close(self, keep: bool = True) -> Path | None:
        """Finish the file.

        Parameters
        ----------
        keep : bool
            True: finalise the frames written so far and rename the file to
            the target.  False: discard them (the partial file is deleted).

        Returns
        -------
        Path or None
            The target, or None if nothing was kept (no frame written, or
            ``keep=False``).  Closing twice does nothing.
        """
        if self.closed:
            return self.path if self._kept else None
        self.closed = True
        self._kept = False
        tmp = self._tmp
        try:
            self._finish(keep and self.frames_written > 0)
        except BaseException:
            keep = False
            raise
        finally:
            if tmp is not None:
                if keep and self.frames_written:
                    os.replace(tmp, self.path)
                    self._kept = True
                else:
                    tmp.unlink(missing_ok=True)
        return self.path if self._kept else None

    def abort(self) -> None:
        """Discard the output: same as ``close(keep=False)``."""
        self.close(keep=False)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(keep=exc_type is None)

    def __del__(self):
        # A writer dropped without close(): do not leave the partial file behind.
        if getattr(self, "closed", True) is False and self._tmp is not None:
            try:
                self.close(keep=False)
            except Exception:
                pass


class VideoWriter(_PartialFileWriter):
    """Write frames to an MP4 (H.264) or WebM (VP9) file, yuv420p, frame by frame.

    Parameters
    ----------
    path : str or PathLike
        The target ``.mp4`` or ``.webm``; checked with :func:`check_writable`.
    fps : float
        Frames per second.
    width, height : int
        Frame size in pixels.  For H.264 an odd side is padded by one
        edge-replicated column / row (see :func:`even_size`); the note is in
        ``self.note`` and is printed to stderr unless ``quiet``.
    crf : int, optional
        Constant rate factor, lower is better: H.264 0-51 (default 18, looks
        lossless), VP9 0-63 (default 24; constant quality, ``-b:v 0``).
    quiet : bool
        Print nothing.
    srgb : bool
        The frames are sRGB-encoded (``view = "srgb"``): the stream is tagged
        BT.709 primaries with the sRGB transfer (IEC 61966-2-1) and BT.709's
        YUV matrix, and converted to YUV with that matrix.

    Notes
    -----
    Frames go to ``.<name>.partial-XXXX.mp4`` beside the target, renamed to
    the target by ``close()``.  As a context manager, an exception inside the
    ``with`` block discards the partial file unless ``close(keep=True)`` was
    called first; an interrupted render keeps what it has by finishing the
    frame in hand and then calling ``close(keep=True)``.

    ffmpeg starts with the first frame, so a writer closed before any frame
    produces no file.  ffmpeg runs in its own process group (imageio-ffmpeg),
    so Ctrl-C reaches Python only and the frames written so far can be kept.
    """

    def __init__(self, path, fps: float, width: int, height: int, *, crf: int | None = None,
                 quiet: bool = False, srgb: bool = False):
        self.path = check_writable(path, suffixes=tuple(CRF))
        self.srgb = bool(srgb)
        self.codec, name, (low, high), default = CRF[self.path.suffix.lower()]
        crf = default if crf is None else int(crf)
        if not low <= crf <= high:
            raise ValueError(f"{self.path}: crf for {name} must be in {low}..{high}, got {crf}")
        if not fps > 0:
            raise ValueError(f"{self.path}: fps must be > 0, got {fps}")
        if width < 1 or height < 1:
            raise ValueError(f"{self.path}: frame size must be at least 1x1, got {width}x{height}")
        self.fps = fps
        self.width, self.height = int(width), int(height)
        if self.codec == "libx264":
            self.encoded_width, self.encoded_height, self.note = even_size(self.width, self.height)
        else:  # VP9 codes odd sides (the chroma planes round up)
            self.encoded_width, self.encoded_height, self.note = self.width, self.height, None
        if self.note and not quiet:
            print(f"{self.path}: {self.note}", file=sys.stderr)
        self.crf = crf
        self._init_partial()
        self._gen = None

    def _start(self):
        import imageio_ffmpeg

        self._tmp = _partial(self.path, self.path.suffix.lower())
        if self.codec == "libx264":
            params = ["-crf", str(self.crf), "-movflags", "+faststart"]
        else:
            # -b:v 0: constant quality.  cpu-used 2 (default 1): the demo's 72 frames at
            # 640x480 encode in 3.6 s instead of 4.6 s, 248 KiB instead of 239, the same
            # mean error (1.68 levels); cpu-used 4 takes 2.7 s but makes 373 KiB.
            params = ["-crf", str(self.crf), "-b:v", "0", "-row-mt", "1", "-deadline", "good",
                      "-cpu-used", "2"]
        if self.srgb:
            params += SRGB_VIDEO_PARAMS
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp), (self.encoded_width, self.encoded_height),
            fps=self.fps, codec=self.codec, pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            quality=None, macro_block_size=1, ffmpeg_log_level="error", output_params=params,
        )
        self._gen.send(None)  # runs up to the first yield: ffmpeg is started

    def write(self, frame) -> None:
        """Append one frame: ndarray of shape (height, width, 3), uint8."""
        if self.closed:
            raise ValueError(f"{self.path}: write to a closed VideoWriter")
        frame = _check_frame(frame, self.width, self.height)
        pad_w, pad_h = self.encoded_width - self.width, self.encoded_height - self.height
        if pad_w or pad_h:
            frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")
        if self._gen is None:
            self._start()
        self._gen.send(np.ascontiguousarray(frame))
        self.frames_written += 1

    def _finish(self, keep: bool) -> None:
        gen, self._gen = self._gen, None
        if gen is not None:
            gen.close()  # ffmpeg finishes encoding and exits


def write_png(path, frame, srgb: bool = False) -> Path:
    """Write one frame as PNG atomically (temporary file beside it, then rename).

    Parameters
    ----------
    path : str or PathLike
        Target ``.png``.
    frame : ndarray of shape (H, W, 3), uint8 or uint16
        uint8 gives an 8-bit PNG (imageio), uint16 a 16-bit one (:mod:`anim.outputs.pngio`).
    srgb : bool
        The values are sRGB-encoded (``view = "srgb"``): the PNG carries the
        sRGB chunk (and the gAMA chunk PNG asks to go with it,
        :func:`anim.outputs.pngio.with_srgb_chunks`).
    """
    import imageio.v3 as iio

    from anim.outputs.pngio import encode_png16, with_srgb_chunks

    path = Path(path)
    frame = np.asarray(frame)
    if frame.dtype not in (np.uint8, np.uint16) or frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"{path}: frame must be uint8 or uint16 of shape (H, W, 3), got "
                         f"{frame.dtype} of shape {frame.shape}")
    tmp = _partial(path, ".png")
    try:
        data = encode_png16(frame) if frame.dtype == np.uint16 else iio.imwrite("<bytes>", frame, extension=".png")
        tmp.write_bytes(with_srgb_chunks(data) if srgb else data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def sequence_pattern(name: str) -> str | None:
    """The ``str.format`` pattern of a numbered PNG name, or None for a still.

    Blender's convention: the run of ``#`` in the file name is the frame
    index, zero-padded to the run's length (``f_####.png``: ``f_0000.png``,
    ``f_0001.png``, ...; an index with more digits is written in full).

    Parameters
    ----------
    name : str
        A file name (no folder).

    Returns
    -------
    str or None
        ``"f_{:04d}.png"`` for ``"f_####.png"``; None when ``name`` has no ``#``.

    Raises
    ------
    OutputPathError
        More than one run of ``#``.
    """
    runs = re.findall(r"#+", name)
    if not runs:
        return None
    if len(runs) > 1:
        raise OutputPathError(f"{name}: a numbered PNG name holds one run of # (the frame "
                              f"number), got {len(runs)}")
    head, tail = name.split(runs[0])
    escape = lambda text: text.replace("{", "{{").replace("}", "}}")  # noqa: E731
    return f"{escape(head)}{{:0{len(runs[0])}d}}{escape(tail)}"


class PngSequenceWriter:
    """Write frames as ``<dir>/frame_0000.png``, ``frame_0001.png``, ... (each atomically).

    Same interface as :class:`VideoWriter` (``write``, ``close``, context
    manager); the folder is created if missing.  Frames already written stay
    on any exit, since each is a complete file.

    Parameters
    ----------
    folder : str or PathLike
    pattern : str
        The file name as a ``str.format`` pattern of the frame index
        (:func:`sequence_pattern` makes one from ``f_####.png``).
    start : int
        Index of the first frame ``write`` writes.
    srgb : bool
        The frames are sRGB-encoded: each PNG carries the sRGB chunk (:func:`write_png`).
    """

    def __init__(self, folder, pattern: str = "frame_{:04d}.png", start: int = 0, srgb: bool = False):
        self.srgb = bool(srgb)
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise OutputPathError(f"{self.folder}: exists and is not a folder")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputPathError(f"{self.folder}: cannot create folder ({err.strerror})") from None
        check_writable(self.folder / pattern.format(start), suffixes=(".png",))
        self.pattern = pattern
        self.index = start
        self.frames_written = 0
        self.closed = False

    def path_of(self, k: int) -> Path:
        return self.folder / self.pattern.format(k)

    def write(self, frame) -> Path:
        if self.closed:
            raise ValueError(f"{self.folder}: write to a closed PngSequenceWriter")
        out = write_png(self.path_of(self.index), frame, self.srgb)
        self.index += 1
        self.frames_written += 1
        return out

    def close(self, keep: bool = True) -> Path:
        self.closed = True
        return self.folder

    def __enter__(self) -> "PngSequenceWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


def gif_delays(fps: float, count: int, start: int = 0) -> list[int]:
    """GIF frame delays in hundredths of a second for frames ``start..start+count-1``.

    GIF counts delays in centiseconds, so 1/fps is rarely a whole number of
    them (24 fps: 4.17): frame k lasts ``round(100 (k+1) / fps) -
    round(100 k / fps)``, so that the frames start at their times to within
    5 ms and the whole lasts ``count / fps`` (24 fps: 4, 4, 4, 5, 4, 4, ...).

    Returns
    -------
    list of int
        Browsers show a delay under 2 (over 50 fps) as 10.
    """
    return [round(100 * (k + 1) / fps) - round(100 * k / fps) for k in range(start, start + count)]


def _gif_palette_image(frame: np.ndarray):
    """``frame`` (H, W, 3) uint8 as a Pillow "P" image: exact when it has at most
    256 colours, else Pillow's median-cut quantisation to 256."""
    from PIL import Image

    image = Image.fromarray(frame, "RGB")
    if image.getcolors(256) is None:  # more than 256 colours (Pillow counts them fast, in C)
        return image.quantize(256)
    h, w, _ = frame.shape
    packed = (frame[..., 0].astype(np.uint32) << 16) | (frame[..., 1].astype(np.uint32) << 8) \
        | frame[..., 2]
    colours, index = np.unique(packed.ravel(), return_inverse=True)
    exact = Image.fromarray(index.reshape(h, w).astype(np.uint8), "P")
    rgb = np.stack([(colours >> 16) & 255, (colours >> 8) & 255, colours & 255], axis=1)
    exact.putpalette(rgb.astype(np.uint8).tobytes())
    return exact


class GifWriter(_PartialFileWriter):
    """Write frames to an animated GIF that loops, frame by frame.

    Parameters
    ----------
    path : str or PathLike
        The target ``.gif``; checked with :func:`check_writable`.
    fps : float
        Frames per second; the delays are :func:`gif_delays`.
    width, height : int
        Frame size in pixels.
    quiet : bool
        Unused (the same signature as :class:`VideoWriter`).

    Notes
    -----
    Each frame is a full image with its own colour table: exact for a frame
    of at most 256 colours, quantised by Pillow (median cut) otherwise.
    Pillow's ``save_all`` would hold every frame until the end and merge
    equal consecutive frames into one; here Pillow only encodes each frame
    (``GifImagePlugin.getdata``) as it comes, so the GIF has one frame per
    rendered frame.  Frames go to ``.<name>.partial-XXXX.gif`` beside the
    target, renamed by ``close()``, as with :class:`VideoWriter`.
    """

    def __init__(self, path, fps: float, width: int, height: int, *, quiet: bool = False):
        self.path = check_writable(path, suffixes=(".gif",))
        if not fps > 0:
            raise ValueError(f"{self.path}: fps must be > 0, got {fps}")
        if not (1 <= width <= 65535 and 1 <= height <= 65535):
            raise ValueError(f"{self.path}: a GIF is 1..65535 pixels a side, got {width}x{height}")
        self.fps = fps
        self.width, self.height = int(width), int(height)
        self._init_partial()
        self._file = None

    def _start(self):
        self._tmp = _partial(self.path, ".gif")
        self._file = open(self._tmp, "wb")
        # GIF89a, the logical screen (no global colour table: every frame has its own),
        # then the NETSCAPE2.0 block that makes viewers loop forever (count 0)
        self._file.write(b"GIF89a" + struct.pack("<HHBBB", self.width, self.height, 0, 0, 0))
        self._file.write(b"!\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", 0) + b"\x00")

    def write(self, frame) -> None:
        """Append one frame: ndarray of shape (height, width, 3), uint8."""
        from PIL import GifImagePlugin

        if self.closed:
            raise ValueError(f"{self.path}: write to a closed GifWriter")
        frame = _check_frame(frame, self.width, self.height)
        if self._file is None:
            self._start()
        (delay,) = gif_delays(self.fps, 1, start=self.frames_written)
        # Pillow writes the graphic control block from `duration` in ms (it divides by 10)
        for part in GifImagePlugin.getdata(_gif_palette_image(frame), (0, 0), duration=10 * delay,
                                           include_color_table=True, interlace=0):
            self._file.write(part)
        self.frames_written += 1

    def _finish(self, keep: bool) -> None:
        f, self._file = self._file, None
        if f is not None:
            if keep:
                f.write(b";")  # the trailer
            f.close()
