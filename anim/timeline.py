"""The animation timeline: a scene with keys and animators -> a static scene at a time.

The evaluation lives in the engine (:mod:`engine.scene.timeline`), where the
validation of keyed states uses the same tracks; this module is its name on
the animation side (the driver, the command line and the tools import it
from here).  Semantics and field paths: :mod:`engine.scene.timeline`.
"""

from __future__ import annotations

from engine.scene.fields import STEP_FIELDS
from engine.scene.timeline import Timeline, Track, evaluate

__all__ = ["STEP_FIELDS", "Timeline", "Track", "evaluate"]
