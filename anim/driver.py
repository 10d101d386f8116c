"""The frame driver: evaluate the timeline, act on what changed, trace.

Per frame the driver compares every surface's state with the previous
frame's: a geometry change re-tessellates and replaces that surface only; a
material, light, background or environment change only rebuilds the tables
the kernels shade with; a camera, size or guard-band change, or a change of
surfaces that hold most of the store's points, rebuilds the store.  ``full=True`` rebuilds everything every frame: the reference path
that incremental frames must equal bit for bit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from anim.timeline import Timeline
from engine.render import DEFAULT_HIT_TEST, Renderer
from engine.scene import Camera, Scene


#: Surfaces to re-tessellate that hold more than this share of the store's
#: points are cheaper to rebuild with everything (hair_sway, where the hair is
#: two thirds of the store: 268 ms a frame replaced, 206 ms rebuilt).
REBUILD_SHARE = 0.5


def _changed(prev: Scene, state: Scene) -> list[int]:
    """Indices of the surfaces whose geometry differs between two states."""
    return [k for k, (a, b) in enumerate(zip(prev.surfaces, state.surfaces))
            if a.geometry_state() != b.geometry_state()]


def _camera_state(scene: Scene):
    c: Camera = scene.camera
    return (c.eye, c.look_at, c.up, c.fov, c.width, c.height, scene.guard_band)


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
        prev = self._prev
        if self.renderer is None:
            self.renderer = Renderer(state, self.hit_test)
            self._note_rebuild(stats, state, None)
        elif self.full or _camera_state(prev) != _camera_state(state) \
                or len(prev.surfaces) != len(state.surfaces) \
                or self._holds_most(changed := _changed(prev, state)):
            old = self.renderer.store.npoints
            self.renderer.set_tables(state)
            self.renderer.rebuild(state)
            self._note_rebuild(stats, state, old)
        else:
            self.renderer.set_tables(state)
            for index in changed:
                removed, inserted = self.renderer.update_surface(index, state.surfaces[index])
                stats.retessellated.append(state.surfaces[index].id)
                stats.points_removed += removed
                stats.points_inserted += inserted
        t2 = time.perf_counter()
        image = self.renderer.render()
        t3 = time.perf_counter()
        self._prev = state
        stats.points = self.renderer.store.npoints
        stats.ms_evaluate = 1e3 * (t1 - t0)
        stats.ms_store = 1e3 * (t2 - t1)
        stats.ms_trace = 1e3 * (t3 - t2)
        return image, stats

    def _holds_most(self, changed: list[int]) -> bool:
        """Whether these surfaces hold more than REBUILD_SHARE of the store's
        points: replacing them would cost more than a rebuild."""
        store = self.renderer.store
        held = sum(store.surfaces[i].size for i in changed if i in store.surfaces)
        return held > REBUILD_SHARE * store.npoints

    def _note_rebuild(self, stats: FrameStats, state: Scene, old_points: int | None):
        stats.rebuilt = True
        stats.retessellated = [s.id for s in state.surfaces if s.visible]
        stats.points_removed = old_points or 0
        stats.points_inserted = self.renderer.store.npoints

    def frames(self, start: int = 0, stop: int | None = None):
        """Yield (k, image, stats) for frames start..stop-1."""
        stop = self.frame_count if stop is None else stop
        for k in range(start, stop):
            image, stats = self.render(k)
            yield k, image, stats
