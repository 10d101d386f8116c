"""Hypothesis strategies for animated scenes: random timelines of edits.

A small scene (a glass ball, a glass slab, an opaque cube, a checker floor
and wall) gets random keys: moves (``translate``, ``rotate``, ``center``),
shape changes (``radius``, ``size``, ``resolution``), material changes
(``material.opacity``, ``material.color``, ``material.ior``), insertions and
deletions (``visible``, which always steps), occasional camera and light
changes.  Keys sit on frame times, so frames see the keyed values exactly as
well as eased values between keys.
"""

from __future__ import annotations

from dataclasses import replace

from hypothesis import strategies as st

from engine.scene import EASES, Camera, Checker, Key, Light, Material, Scene, Surface

FPS = 10.0

__all__ = ["FPS", "base_scene", "frame_orders", "timelines"]


def base_scene(width: int = 48, height: int = 36, **scene_kw) -> Scene:
    """Glass and opaque surfaces over a checker floor, in front of a checker wall."""
    return Scene(
        camera=Camera(eye=(0.0, 1.1, 4.0), look_at=(0.0, 0.45, 0.0), fov=50.0,
                      width=width, height=height),
        surfaces=(
            Surface("ball", "sphere", {"center": (-0.5, 0.55, 0.3), "radius": 0.55}, (20, 10),
                    material=Material(color=(0.95, 0.97, 1.0), opacity=0.1, ior=1.5)),
            Surface("slab", "box", {"center": (0.7, 0.5, 0.6), "size": (0.6, 0.9, 0.25)}, (2, 2),
                    rotate=(0.0, 20.0, 0.0), pivot=(0.7, 0.5, 0.6),
                    material=Material(color=(0.9, 1.0, 0.9), opacity=0.0, ior=1.3)),
            Surface("cube", "box", {"center": (0.9, 0.3, -0.8), "size": (0.6, 0.6, 0.6)}, (2, 2),
                    material=Material(color=(0.85, 0.15, 0.15))),
            Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 4.0), "edge_u": (8.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -8.0)}, (3, 3),
                    material=Material(shading="lambert", checker=Checker((16, 16), (0.1, 0.1, 0.1)))),
            Surface("wall", "rectangle", {"corner": (-4.0, 0.0, -3.0), "edge_u": (8.0, 0.0, 0.0),
                                          "edge_v": (0.0, 5.0, 0.0)}, (3, 3),
                    material=Material(color=(0.8, 0.3, 0.2), shading="lambert",
                                      checker=Checker((12, 8), (0.9, 0.9, 0.3)))),
        ),
        lights=(Light(direction=(-0.6, -1.0, -0.5), intensity=0.9),),
        background=(0.3, 0.4, 0.6),
        ambient=0.15,
        fps=FPS,
        **scene_kw,
    )


def _small(limit: float = 0.4):
    return st.floats(-limit, limit, allow_nan=False, allow_infinity=False)


def _near(base, limit: float = 0.4):
    return st.tuples(*(_small(limit) for _ in base)).map(
        lambda d: tuple(b + x for b, x in zip(base, d)))


_unit = st.floats(0.0, 1.0, allow_nan=False)
_color = st.tuples(_unit, _unit, _unit)


def _surface_fields(surface: Surface) -> dict:
    """Field path -> strategy of values, for one surface."""
    fields = {
        "translate": _near((0.0, 0.0, 0.0)),
        "rotate": st.tuples(*(st.floats(-90.0, 90.0, allow_nan=False) for _ in range(3))),
        "visible": st.booleans(),
        "material.opacity": _unit,
        "material.color": _color,
        "material.ior": st.floats(1.0, 2.0, allow_nan=False),
    }
    if surface.kind == "sphere":
        fields["center"] = _near(surface.geometry["center"])
        fields["radius"] = st.floats(0.2, 0.8, allow_nan=False)
        fields["resolution"] = st.tuples(st.integers(8, 24), st.integers(4, 12))
    elif surface.kind == "box":
        fields["center"] = _near(surface.geometry["center"])
        fields["size"] = st.tuples(*(st.floats(0.2, 1.0, allow_nan=False) for _ in range(3)))
        fields["resolution"] = st.tuples(st.integers(1, 3), st.integers(1, 3))
    return fields


_CAMERA_FIELDS = {
    "eye": _near((0.0, 1.1, 4.0), 0.5),
    "look_at": _near((0.0, 0.45, 0.0), 0.2),
    "fov": st.floats(35.0, 65.0, allow_nan=False),
}
_LIGHT_FIELDS = {
    "intensity": st.floats(0.0, 1.5, allow_nan=False),
    "direction": st.tuples(st.floats(-1.0, 1.0, allow_nan=False), st.floats(-1.0, -0.2, allow_nan=False),
                           st.floats(-1.0, 1.0, allow_nan=False)),
    "color": _color,
}


@st.composite
def _edit(draw, target: str, fields: dict, frames: int):
    """(target, frame, {path: value}, ease): one key of one object."""
    frame = draw(st.integers(1, frames - 1))
    paths = draw(st.lists(st.sampled_from(sorted(fields)), min_size=1, max_size=3, unique=True))
    values = {p: draw(fields[p]) for p in paths}
    ease = draw(st.sampled_from(EASES))
    return target, frame, values, ease


def _keys(edits, target):
    """Merge the edits of one object into keys, one key per frame."""
    by_frame: dict[int, tuple[dict, str]] = {}
    for tgt, frame, values, ease in edits:
        if tgt != target:
            continue
        old, _ = by_frame.get(frame, ({}, ease))
        by_frame[frame] = ({**old, **values}, ease)
    return tuple(Key(time=frame / FPS, values=values, ease=ease)
                 for frame, (values, ease) in sorted(by_frame.items()))


@st.composite
def timelines(draw, min_frames: int = 2, max_frames: int = 6, max_edits: int = 10,
              camera: bool = True) -> Scene:
    """A :func:`base_scene` with random keys; ``frame_count`` is in [min_frames, max_frames].

    Camera and light edits come up about one example in four (``camera=False``:
    never for the camera), since a camera change rebuilds the store and hides
    the incremental path.
    """
    frames = draw(st.integers(min_frames, max_frames))
    guard_band = draw(st.sampled_from([0.0, 0.0, 0.15]))
    max_depth = draw(st.sampled_from([8, 8, 2]))
    scene = base_scene(guard_band=guard_band, max_depth=max_depth)
    scene = replace(scene, duration=frames / FPS)
    assert scene.frame_count == frames
    with_camera = camera and draw(st.integers(0, 3)) == 0
    with_light = draw(st.integers(0, 3)) == 0
    edit_strategies = [
        st.sampled_from(scene.surfaces).flatmap(
            lambda s: _edit(s.id, _surface_fields(s), frames))
    ]
    if with_camera:
        edit_strategies.append(_edit("camera", _CAMERA_FIELDS, frames))
    if with_light:
        edit_strategies.append(_edit("light", _LIGHT_FIELDS, frames))
    edits = draw(st.lists(st.one_of(*edit_strategies), min_size=1, max_size=max_edits))
    surfaces = tuple(replace(s, keys=_keys(edits, s.id)) for s in scene.surfaces)
    cam = replace(scene.camera, keys=_keys(edits, "camera"))
    lights = (replace(scene.lights[0], keys=_keys(edits, "light")),)
    return replace(scene, surfaces=surfaces, camera=cam, lights=lights)


def frame_orders(frames: int):
    """Frames 0..frames-1 in order, then a few more in any order (jumps back and repeats)."""
    return st.lists(st.integers(0, frames - 1), max_size=4).map(
        lambda extra: list(range(frames)) + extra)
