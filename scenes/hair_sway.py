"""Hair swaying: the strands of ``paper_hair.py`` move like a pendulum.

An animator on the hair's ``strands`` returns the moved polylines each
frame; the head and the backdrop keep their points in the store and only the
hair is re-tessellated.  Fewer strands than the still, so that a frame stays
cheap.

    python -m anim render scenes/hair_sway.py -o hair_sway.mp4
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from dataclasses import replace

import numpy as np

from engine.color import from_srgb
from engine.scene import Scene


def _paper_hair():
    """The sibling scene module (scenes/ is loaded by path, not as a package)."""
    name = "_scene_paper_hair"
    if name in sys.modules:
        return sys.modules[name]
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "paper_hair.py")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


DURATION = 2.0  # seconds: one swing there and back, so the clip loops
STRANDS = 800
SWING = 0.3  # radians of the swing at the tips


def sway(base: np.ndarray, head_center: np.ndarray):
    """An animator: time -> the strands swung side to side like a pendulum.

    Each point turns about the axis through the head's centre along z (the
    view's depth, so the swing is in the picture) by an angle that grows
    with its distance along the strand, roots fixed and tips swinging most,
    with a small phase lag towards the tips.  A turn about an axis through
    the centre keeps every point's distance to it, so no strand enters the
    head.
    """
    n = base.shape[1]
    along = (np.arange(n) / (n - 1))[None, :]  # 0 at the root, 1 at the tip
    weight = along ** 1.5
    rel = base - head_center

    def strands(time: float):
        phase = 2.0 * math.pi * time / DURATION
        angle = SWING * weight * np.sin(phase - 0.8 * along)
        c, s = np.cos(angle), np.sin(angle)
        out = base.copy()
        out[..., 0] = head_center[0] + c * rel[..., 0] - s * rel[..., 1]
        out[..., 1] = head_center[1] + s * rel[..., 0] + c * rel[..., 1]
        out[:, 0] = base[:, 0]  # roots exactly fixed
        return out

    return strands


def scene() -> Scene:
    hair = _paper_hair()
    base = hair.make_strands(STRANDS)
    surface = hair.hair_surface(base, radius=0.008)
    surface = replace(surface, animators={"strands": sway(base, hair.HEAD_CENTER)})
    return Scene(
        format=2,  # linear colours (picked in sRGB: from_srgb), shown through the sRGB view
        camera=hair.camera(),
        surfaces=hair.base_surfaces() + (surface,),
        lights=hair.lights(),
        name="hair swaying",
        fps=24.0,
        duration=DURATION,
        background=from_srgb(0.2, 0.25, 0.3),
        ambient=0.05,
    )
