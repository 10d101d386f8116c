"""The frame driver: evaluate the timeline, find what changed, render.

Per frame the driver compares every surface's state with the previous
frame's and hands the renderer the surfaces whose geometry changed
(:meth:`engine.render.Renderer.update`): those are re-tessellated and
replaced, a material, light, background or environment change only rebuilds
the tables the kernels shade with, and a camera, size or guard-band change,
or a change of surfaces that hold most of the store's points, rebuilds the
store.  ``full=True`` rebuilds everything every frame: the reference path
that incremental frames must equal bit for bit.

Every frame's trace starts here, so here is where a frame waits for the
compile helper (:func:`engine.jit.warmup.wait`), if one was started: after
the store is built, before the trace whose kernels the helper compiles.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from anim.timeline import Timeline
from engine.jit import warmup
from engine.render import DEFAULT_HIT_TEST, REBUILD_SHARE, Renderer
from engine.scene import Scene

__all__ = ["Driver", "FrameStats", "REBUILD_SHARE"]


def _changed(prev: Scene, state: Scene) -> list[int]:
    """Indices of the surfaces whose geometry differs between two states (a
    surface the timeline did not animate is the same object in both)."""
    return [k for k, (a, b) in enumerate(zip(prev.surfaces, state.surfaces))
            if a is not b and a.geometry_state() != b.geometry_state()]


@dataclass
class FrameStats:
    frame: int
    time: float
    rebuilt: bool = False
    retessellated: list[str] = field(default_factory=list)
    points_removed: int = 0
    points_inserted: int = 0
    points: int = 0
    ms_evaluate: float = 0.0
    ms_store: float = 0.0
    ms_trace: float = 0.0

    def as_dict(self) -> dict:
        return {
            "frame": self.frame, "time": self.time, "rebuilt": self.rebuilt,
            "surfaces_retessellated": len(self.retessellated), "retessellated": self.retessellated,
            "points_removed": self.points_removed, "points_inserted": self.points_inserted,
            "points": self.points, "ms_evaluate": round(self.ms_evaluate, 3),
            "ms_store": round(self.ms_store, 3), "ms_trace": round(self.ms_trace, 3),
        }


class Driver:
    """Renders the frames of an animated scene, incrementally by default.

    Parameters
    ----------
    scene : Scene
        The scene with its keys and animators.
    full : bool
        Rebuild the store from scratch every frame.
    hit_test : {"paper", "surfel"}
    """

    def __init__(self, scene: Scene, *, full: bool = False, hit_test: str = DEFAULT_HIT_TEST):
        self.timeline = Timeline(scene)
        self.full = full
        self.hit_test = hit_test
        self.renderer: Renderer | None = None
        self._prev: Scene | None = None

    @property
    def frame_count(self) -> int:
        return self.timeline.frame_count

    def state(self, k: int) -> Scene:
        return self.timeline.at(self.timeline.frame_time(k))

    def render(self, k: int) -> tuple[np.ndarray, FrameStats]:
        """Frame k as a linear float32 image (h, w, 3) and its statistics."""
        t0 = time.perf_counter()
        state = self.state(k)
        stats = FrameStats(frame=k, time=self.timeline.frame_time(k))
        t1 = time.perf_counter()
        if self.renderer is None:
            self.renderer = Renderer(state, self.hit_test)
        else:
            changed = None if self.full or len(self._prev.surfaces) != len(state.surfaces) \
                else _changed(self._prev, state)
            self.renderer.update(state, changed)
        update = self.renderer.last_update
        stats.rebuilt = update.rebuilt
        stats.retessellated = [state.surfaces[k].id for k in update.surfaces]
        stats.points_removed = update.removed
        stats.points_inserted = update.inserted
        t2 = time.perf_counter()
        warmup.wait()  # for a helper compiling the trace kernels: then the trace loads them
        image = self.renderer.render()
        t3 = time.perf_counter()
        self._prev = state
        stats.points = self.renderer.store.npoints
        stats.ms_evaluate = 1e3 * (t1 - t0)
        stats.ms_store = 1e3 * (t2 - t1)
        stats.ms_trace = 1e3 * (t3 - t2)
        return image, stats

    def aovs(self) -> dict:
        """The render outputs of the last frame rendered (:meth:`engine.render.Renderer.aovs`)."""
        return self.renderer.aovs()

    def frames(self, start: int = 0, stop: int | None = None):
        """Yield (k, image, stats) for frames start..stop-1."""
        stop = self.frame_count if stop is None else stop
        for k in range(start, stop):
            image, stats = self.render(k)
            yield k, image, stats
