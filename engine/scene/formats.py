"""The defaults that differ between the format versions (docs/scene-format.md
"Format 2 and format 1").

A leaf module: the image readers (:mod:`engine.trace.environment`,
:mod:`engine.trace.texture`) resolve an image's ``colorspace`` with it
without importing the scene model.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FORMAT_DEFAULTS", "default_colorspace", "known_format"]

#: ``view``, ``[camera] aa`` and an integer image's ``colorspace`` by format version.
FORMAT_DEFAULTS = {
    1: {"view": "raw", "aa": "full", "colorspace": "linear"},
    2: {"view": "srgb", "aa": "adaptive", "colorspace": "srgb"},
}


def known_format(fmt: Any) -> int:
    """``fmt`` if it is a format version, else 1 (validation reports it)."""
    return fmt if fmt in FORMAT_DEFAULTS and not isinstance(fmt, bool) else 1


def default_colorspace(fmt: Any, float_image: bool) -> str:
    """An image's ``colorspace`` when its table leaves it out: "linear" for a
    float image (``.exr``), else the format's default."""
    return "linear" if float_image else FORMAT_DEFAULTS[known_format(fmt)]["colorspace"]
