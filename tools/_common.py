"""What the tools' command lines share: their error, sizes, and the README's tables.

- :class:`ToolError`: a user mistake; each tool prints ``error: <message>``
  (one line) on stderr and exits with status 2.
- :func:`parse_size`: ``--size WxH`` and the like, the one parser of the
  project (:func:`anim.request.parse_size`) raising :class:`ToolError`.
- :func:`replace_section`: the README's generated tables live between the
  lines ``<!-- begin NAME -->`` and ``<!-- end NAME -->``; a tool's
  ``--readme [PATH]`` (:func:`add_readme_option`) replaces what is between
  them with the table it made.  :func:`check_section` finds the markers
  before the tool starts its work, so a README without them costs nothing.
- :func:`scene_folder`: where the scene files are, found through the
  installed ``scenes`` package (package data), never the repository's layout,
  so the tools work after a plain ``pip install .`` too.

A tool writes where its ``--out`` says, relative to the current folder by
default, never beside its own code (which may be in site-packages).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from importlib import resources
from pathlib import Path

from anim.request import parse_size as _parse_size

__all__ = ["DEFAULT_README", "ToolError", "add_readme_option", "check_section", "parse_size",
           "replace_section", "scene_folder"]

DEFAULT_README = "README.md"


class ToolError(ValueError):
    """A command-line mistake of a tool (exit status 2)."""


def parse_size(text: str, option: str = "--size", limit: int = 16384) -> tuple[int, int]:
    """``"WxH"`` -> (w, h), each in 1..limit; else :class:`ToolError` naming ``option``."""
    return _parse_size(text, option, ToolError, limit)


def scene_folder(*parts: str) -> Path:
    """The folder of the packaged scene files, or its subfolder ``parts``.

    ``scene_folder()`` holds the gallery's scenes (``*.toml`` and ``*.py``),
    ``scene_folder("accuracy")`` the accuracy report's.  Found through
    :func:`importlib.resources.files` of the ``scenes`` package: the
    repository's ``scenes/`` when run from a checkout or an editable install,
    the installed copy after ``pip install .``.  Wheels install as files (the
    package is never imported from a zip), so the result is a real folder.
    """
    return Path(resources.files("scenes").joinpath(*parts))


def add_readme_option(parser: argparse.ArgumentParser, name: str) -> None:
    """Add ``--readme [PATH]`` (default README.md in the current folder) to ``parser``."""
    parser.add_argument("--readme", nargs="?", const=DEFAULT_README, metavar="PATH",
                        help=f"also write the table into PATH (default {DEFAULT_README}), between "
                             f"the lines <!-- begin {name} --> and <!-- end {name} -->")


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- begin {name} -->", f"<!-- end {name} -->"


def _read(path: Path) -> str:
    try:
        return path.read_bytes().decode("utf-8")  # not read_text: keep the file's line ends
    except FileNotFoundError:
        raise ToolError(f"{path}: no such file (--readme names the markdown file to update)") from None
    except IsADirectoryError:
        raise ToolError(f"{path}: is a folder, not a markdown file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ToolError(f"{path}: cannot be read ({exc})") from None


def _section(lines: list[str], name: str, path: Path) -> tuple[int, int]:
    """Indices of the begin and end marker lines of section ``name``."""
    begin, end = _markers(name)
    found = {m: [k for k, line in enumerate(lines) if line.strip() == m] for m in (begin, end)}
    for marker in (begin, end):
        if not found[marker]:
            raise ToolError(f"{path}: no line {marker!r} (the table {name!r} goes between "
                            f"{begin!r} and {end!r})")
        if len(found[marker]) > 1:
            raise ToolError(f"{path}: the line {marker!r} appears {len(found[marker])} times, "
                            f"it must appear once")
    a, b = found[begin][0], found[end][0]
    if b < a:
        raise ToolError(f"{path}: {end!r} comes before {begin!r}")
    return a, b


def check_section(path, name: str) -> Path:
    """Check that ``path`` is a readable text file with section ``name`` once; ``path`` as a Path.

    Raises
    ------
    ToolError
        The file is missing or unreadable, or a marker is missing, repeated
        or out of order.
    """
    path = Path(path)
    _section(_read(path).splitlines(), name, path)
    return path


def replace_section(path, name: str, text: str) -> Path:
    """Replace what is between ``<!-- begin NAME -->`` and ``<!-- end NAME -->`` in ``path``.

    Parameters
    ----------
    path : str or PathLike
        A markdown file (UTF-8) with each marker once, on a line of its own.
    name : str
        The section's name, for example ``"accuracy table"``.
    text : str
        The new content, written between the marker lines (a final newline
        is added if missing); the markers and everything outside them stay
        as they were.

    Returns
    -------
    Path
        ``path``, rewritten atomically (a temporary file beside it, renamed).

    Raises
    ------
    ToolError
        As :func:`check_section`.
    """
    path = Path(path)
    content = _read(path)
    lines = content.splitlines(keepends=True)
    a, b = _section([line.rstrip("\r\n") for line in lines], name, path)
    if text and not text.endswith("\n"):
        text += "\n"
    new = "".join(lines[: a + 1]) + text + "".join(lines[b:])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.partial-")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(new)
        os.chmod(tmp, path.stat().st_mode & 0o7777)  # mkstemp's 0600 would hide the README
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
