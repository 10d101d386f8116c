"""The point-store inspector: ``python -m tools.inspect SCENE [options]``.

Shows one frame's store (DESIGN.md "The store") as a 3D point cloud with
pyvista: every back-projected point of every sequence, the camera (eye,
view frustum, and the image plane textured with the rendered frame), and
the refraction chain of chosen pixels (paper, section 2) drawn through the
cloud: a polyline from the eye through every point the trace found, the
view ray and image-plane square of the pixel whose sequence held each hit,
and the walked part of each checking segment on the image plane.

Options::

    --frame N            frame of an animated scene (default 0)
    --color MODE         rgb | surface | layer | depth | facing (default rgb)
    --pixel X Y          image pixel (column, row) whose chain to draw; repeatable
    --screenshot OUT.png render off screen and save, instead of a window
    --size WxH           render size, overrides the camera's
    --window WxH         window / screenshot size (default 1024x768)
    --max-points N       subsample the cloud to N points (default 300000)
    --hit-test MODE      paper | surfel (default surfel)

In the window, hover over the image plane (or any point of the cloud) and
press ``P`` to draw that pixel's chain.  User mistakes print one line on
stderr and exit with status 2.  pyvista is an optional dependency (the
``inspect`` extra, :data:`INSTALL_HINT`); without it the command says how to
install it, in one line, and exits with status 2 before rendering anything.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from engine.loader import SceneError
from engine.render import DEFAULT_HIT_TEST, HIT_TESTS
from tools._common import ToolError, parse_size

COLORS = ("rgb", "surface", "layer", "depth", "facing")
DEFAULT_MAX_POINTS = 300_000
DEFAULT_WINDOW = (1024, 768)
IMAGE_PLANE_FRACTION = 0.75  # image plane at this fraction of the nearest point's depth
SUBSAMPLE_SEED = 0
# categorical colours (tab10), for surfaces; front / back faces
PALETTE = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)], np.uint8)
FRONT, BACK = (66, 146, 198), (239, 101, 72)
TRANSPARENT_ALPHA = 70  # cloud alpha (of 255) of points on transparent surfaces, so chains show through
CHAIN_COLORS = ("magenta", "yellow", "cyan", "lime", "orange", "white")


UsageError = ToolError  # this module's name for it before tools._common
#: What the command prints when pyvista cannot be imported.
INSTALL_HINT = ("the inspector needs pyvista, which is not installed: "
                "pip install 'discrete-refraction[inspect]'")


def require_pyvista() -> None:
    """:class:`ToolError` with :data:`INSTALL_HINT` when pyvista is not installed.

    The render path never imports pyvista (it is the ``inspect`` extra, VTK
    being most of a venv), so only the inspector's command line checks it.
    It looks the module up without importing it, so VTK still loads only
    after the display settings (``VTK_DEFAULT_OPENGL_WINDOW``) are chosen.
    """
    from importlib.util import find_spec

    if find_spec("pyvista") is None:
        raise ToolError(INSTALL_HINT)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block: see main()
        raise ToolError(message)


# -- geometry of the camera ---------------------------------------------------
def _on_plane(view, x, y, depth):
    """World points at view depth ``depth`` on the rays through plane-z=1 coordinates (x, y)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    d = np.asarray(depth, np.float64)
    r, u, f = view.basis
    return view.eye + (d * x)[..., None] * r + (d * y)[..., None] * u + d[..., None] * f


def _pixel_xy(view, i, j):
    """Plane-z=1 coordinates of image pixel (i, j)'s centre (any i, j: guard pixels too)."""
    return -view.a + (np.asarray(i) + 0.5) * view.s, view.b - (np.asarray(j) + 0.5) * view.s


def _corners(view):
    """Plane-z=1 coordinates of the image corners: top-left, top-right, bottom-right, bottom-left."""
    a, b = view.a, view.b
    return np.array([-a, a, a, -a]), np.array([b, b, -b, -b])


def pick_to_pixel(view, point) -> tuple[int, int] | None:
    """Image pixel whose view ray passes through world ``point`` (None if outside the image)."""
    v = view.to_view(np.asarray(point, np.float64).reshape(3))
    if v[2] <= 0.0:
        return None
    cx, cy = view.project(v)
    i, j = int(np.floor(cx)), int(np.floor(cy))
    if 0 <= i < view.width and 0 <= j < view.height:
        return i, j
    return None


# -- the store as a cloud -------------------------------------------------------
def subsample(total: int, max_points: int) -> np.ndarray:
    """Indices of a deterministic subsample (seeded, sorted), or all of them."""
    if total <= max_points:
        return np.arange(total)
    rng = np.random.default_rng(SUBSAMPLE_SEED)
    return np.sort(rng.choice(total, size=max_points, replace=False))


def point_colors(materials, mat_of, sid, uv) -> np.ndarray:
    """Each point's own colour (material or checker colour at its uv), uint8 (N, 3).

    A vectorised ``engine.shade.surface_color``: unlit, so the cloud shows
    what the points carry rather than how a light falls on them.
    """
    from engine.shade import M_B, M_CHECK_U, M_CHECK_V, M_CK_B, M_CK_R, M_R

    m = materials[mat_of[sid]]
    cu, cv = m[:, M_CHECK_U], m[:, M_CHECK_V]
    checker = (cu > 0.0) & (cv > 0.0)
    iu = np.minimum(np.floor(uv[:, 0] * cu), cu - 1.0).astype(np.int64)
    iv = np.minimum(np.floor(uv[:, 1] * cv), cv - 1.0).astype(np.int64)
    odd = checker & ((iu + iv) % 2 == 1)
    rgb = np.where(odd[:, None], m[:, M_CK_R:M_CK_B + 1], m[:, M_R:M_B + 1])
    return np.rint(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def _opacity(renderer, sid):
    from engine.shade import M_OPACITY

    return renderer.materials[renderer.mat_of[sid], M_OPACITY]


# -- text reports ---------------------------------------------------------------
def summary(renderer, max_points: int) -> str:
    """Points per surface, the sequence-length histogram and the subsample size."""
    st = renderer.store
    stats = st.stats()
    ids = [s.id for s in renderer.scene.surfaces]
    v = renderer.view
    lines = [f"store {st.width}x{st.height} (image {v.width}x{v.height}, guard {v.guard_x}x{v.guard_y}): "
             f"{stats['points']} points, {stats['surfaces']} surfaces, hit test {renderer.hit_test}"]
    for k in sorted(st.surfaces):
        lines.append(f"  surface {k} {ids[k]!r}: {st.surfaces[k].size} points")
    hist = stats["sequence_histogram"]
    lines.append("sequence lengths (length: pixels): "
                 + ", ".join(f"{n}: {c}" for n, c in enumerate(hist) if c))
    lines.append(f"mean sequence {stats['mean_sequence']:.2f}, max {stats['max_sequence']}")
    shown = min(stats["points"], max_points)
    lines.append(f"showing {shown} of {stats['points']} points")
    return "\n".join(lines)


def _vec(v):
    return "(" + ", ".join(f"{c:+.4f}" for c in v) + ")"


def pixel_report(renderer, x: int, y: int, colour, chain) -> str:
    """The store sequence of image pixel (x, y) and the chain its trace found."""
    v, st = renderer.view, renderer.store
    ids = [s.id for s in renderer.scene.surfaces]
    si, sj = x + v.guard_x, y + v.guard_y
    seq = st.sequence(si, sj)
    lines = [f"pixel ({x}, {y}) [store ({si}, {sj})]: colour ({colour[0]:.4f}, {colour[1]:.4f}, "
             f"{colour[2]:.4f}), sequence of {seq.size} point(s)"]
    lines.append("  #  z          surface         opacity  face   normal")
    for k, h in enumerate(seq):
        face = "front" if st.flags[h] & 1 else "back"
        lines.append(f"  {k:<2} {st.z[h]:<10.5f} {st.sid[h]:>2} {ids[st.sid[h]]:<12} "
                     f"{_opacity(renderer, st.sid[h]):<8.3f} {face:<6} {_vec(st.nrm[h])}")
    lines.append(f"  chain of {len(chain)} point(s):")
    lines.append("  #  surface         opacity  threshold   found in pixel  position")
    for k, c in enumerate(chain):
        found = f"({c.pixel[0] - v.guard_x}, {c.pixel[1] - v.guard_y})"
        lines.append(f"  {k:<2} {c.surface:>2} {c.surface_id:<12} {c.opacity:<8.3f} {c.threshold:<11.6f} "
                     f"{found:<15} {_vec(c.position)}")
    return "\n".join(lines)


# -- the plot -------------------------------------------------------------------
def _lines(points, segments):
    """PolyData of independent line segments (pairs of point indices)."""
    import pyvista as pv

    points = np.asarray(points, np.float64).reshape(-1, 3)
    cells = np.hstack([np.full((len(segments), 1), 2), np.asarray(segments, np.int64).reshape(-1, 2)])
    return pv.PolyData(points, lines=cells.ravel())


def _polyline(points):
    import pyvista as pv

    points = np.asarray(points, np.float64).reshape(-1, 3)
    return pv.PolyData(points, lines=np.concatenate([[len(points)], np.arange(len(points))]))


def _directions(renderer, chain):
    """Arriving unit direction at each chain point and the one leaving the last.

    Replays the kernel's refraction (``engine._refract_kernels.refract``),
    so the exit ray is the one the trace followed into the environment.
    """
    from engine import _refract_kernels as RK
    from engine.shade import M_IOR

    v, sc = renderer.view, renderer.scene
    p0 = np.asarray(chain[0].position) - v.eye
    d = p0 / np.linalg.norm(p0)
    out = []
    for c in chain:
        out.append(d)
        t = RK.refract(*d, *c.normal, renderer.materials[renderer.mat_of[c.surface], M_IOR], float(sc.ambient_ior))
        d = np.array(t[:3])
    return out, d


class _Scene3D:
    """Fixed geometry of one view: scales, image-plane depth, frustum depth."""

    def __init__(self, renderer, pos, z):
        self.view = renderer.view
        if pos.shape[0]:
            self.z_near = float(z.min())
            self.z_far = float(z.max())
            lo, hi = pos.min(axis=0), pos.max(axis=0)
            self.center = 0.5 * (lo + hi)
        else:
            self.z_near, self.z_far = 1.0, 2.0
            self.center = self.view.eye + 2.0 * self.view.basis[2]
        self.plane = IMAGE_PLANE_FRACTION * self.z_near
        self.far = 1.05 * self.z_far
        self.extent = float(np.linalg.norm(self.center - self.view.eye)) or 1.0


def build_plotter(renderer, image, *, color: str = "rgb", pixels=(), max_points: int = DEFAULT_MAX_POINTS,
                  off_screen: bool = True, window_size=DEFAULT_WINDOW):
    """A pyvista plotter of ``renderer``'s store, camera and the chains of ``pixels``.

    Parameters
    ----------
    renderer : engine.render.Renderer
    image : ndarray of shape (height, width, 3), float32
        The rendered frame (linear colours), shown on the image plane.
    color : {"rgb", "surface", "layer", "depth", "facing"}
    pixels : sequence of (x, y)
        Image pixels whose refraction chains to draw (their reports go to stdout).
    max_points : int
        Subsample the cloud to at most this many points.
    off_screen : bool
        Without a window (for screenshots); interactive picking otherwise.
    window_size : (int, int)

    Returns
    -------
    plotter : pyvista.Plotter
    info : dict
        ``cloud`` (PolyData of every shown point, with point data ``sid``,
        ``z``, ``layer``, ``front``), ``cloud_meshes`` (the meshes drawn: opaque
        and transparent points apart in the colour modes), ``shown``, ``total``,
        ``frustum``, ``store_frustum`` (None without a guard band),
        ``image_plane``, ``eye``, ``plane_depth``, ``far_depth``, ``chains``
        ({(x, y): {"chain", "colour", "polyline", "points", "rays", "marks",
        "segments", "exit"}}), ``actors`` (name -> actor) and ``add_chain(x, y)``,
        the function the picking callback uses.
    """
    import pyvista as pv

    from anim.video import to_uint8

    if color not in COLORS:
        raise ValueError(f"color must be one of {COLORS}, got {color!r}")
    v = renderer.view
    canon = renderer.store.canonical()
    total = canon["z"].shape[0]
    keep = subsample(total, max_points)
    pos = canon["pos"][keep]
    geo = _Scene3D(renderer, canon["pos"], canon["z"])

    plotter = pv.Plotter(off_screen=off_screen, window_size=list(window_size))
    plotter.set_background("#1e2126")
    actors = {}

    # the cloud: every (kept) point with its attributes; drawn as one actor per opacity
    # class, so opaque points keep depth order and transparent ones blend over them
    sid = canon["sid"][keep]
    cloud = pv.PolyData(np.ascontiguousarray(pos, np.float32))
    cloud["sid"] = sid
    cloud["z"] = canon["z"][keep]
    cloud["layer"] = canon["layer"][keep]
    cloud["front"] = (canon["flags"][keep] & 1).astype(np.uint8)
    point_kw = dict(render_points_as_spheres=False, point_size=3, pickable=True, lighting=False)
    parts = []
    if color in ("rgb", "surface", "facing"):
        if color == "rgb":
            rgb = point_colors(renderer.materials, renderer.mat_of, sid, canon["uv"][keep])
        elif color == "surface":
            rgb = PALETTE[sid % len(PALETTE)]
        else:
            rgb = np.where(cloud["front"][:, None].astype(bool), np.array(FRONT, np.uint8),
                           np.array(BACK, np.uint8))
        clear = _opacity(renderer, sid) < 1.0
        alpha = np.where(clear, TRANSPARENT_ALPHA, 255).astype(np.uint8)
        cloud["rgba"] = np.hstack([rgb, alpha[:, None]])
        for name, mask in (("cloud", ~clear), ("cloud_transparent", clear)):
            if mask.any():
                part = pv.PolyData(cloud.points[mask])
                part["rgba"] = cloud["rgba"][mask]
                actors[name] = plotter.add_mesh(part, scalars="rgba", rgba=True, **point_kw)
                parts.append(part)
    else:
        name = "layer" if color == "layer" else "z"
        actors["cloud"] = plotter.add_mesh(
            cloud, scalars=name, cmap="viridis", **point_kw,
            scalar_bar_args={"title": "position in sequence" if color == "layer" else "view depth z"})
        parts.append(cloud)
    if color == "surface":
        ids = [s.id for s in renderer.scene.surfaces]
        labels = [[f"{k} {ids[k]}", tuple(PALETTE[k % len(PALETTE)] / 255.0)]
                  for k in sorted(renderer.store.surfaces)]
        if labels:
            plotter.add_legend(labels=labels, bcolor=(0.1, 0.1, 0.1), size=(0.18, 0.04 * len(labels)))
    elif color == "facing":
        plotter.add_legend(labels=[["front face", tuple(np.array(FRONT) / 255.0)],
                                   ["back face", tuple(np.array(BACK) / 255.0)]],
                           bcolor=(0.1, 0.1, 0.1), size=(0.18, 0.08))

    # the camera: eye, frustum (image corners out to the far end of the cloud), image plane
    eye = pv.Sphere(radius=0.02 * geo.extent, center=v.eye)
    actors["eye"] = plotter.add_mesh(eye, color="white", pickable=False)
    cx, cy = _corners(v)
    far = _on_plane(v, cx, cy, np.full(4, geo.far))
    near = _on_plane(v, cx, cy, np.full(4, geo.plane))
    frustum = _lines(np.vstack([v.eye, near, far]),
                     [(0, 5), (0, 6), (0, 7), (0, 8), (5, 6), (6, 7), (7, 8), (8, 5),
                      (1, 2), (2, 3), (3, 4), (4, 1)])
    actors["frustum"] = plotter.add_mesh(frustum, color="#c8c8c8", line_width=1, pickable=False)
    store_frustum = None
    if v.guard_x or v.guard_y:  # the store's wider view: its far rectangle and corner rays, dimmer
        ga, gb = v.store_a, v.store_b
        gfar = _on_plane(v, np.array([-ga, ga, ga, -ga]), np.array([gb, gb, -gb, -gb]), np.full(4, geo.far))
        store_frustum = _lines(np.vstack([v.eye, gfar]), [(0, 1), (0, 2), (0, 3), (0, 4),
                                                           (1, 2), (2, 3), (3, 4), (4, 1)])
        actors["store_frustum"] = plotter.add_mesh(store_frustum, color="#707070", line_width=1,
                                                   pickable=False)
    # corners bottom-left, bottom-right, top-right, top-left with texture (0,0)..(0,1):
    # pyvista's Texture puts image row 0 at t = 1
    plane = pv.PolyData(near[[3, 2, 1, 0]], faces=[4, 0, 1, 2, 3])
    plane.active_texture_coordinates = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    texture = pv.Texture(np.ascontiguousarray(to_uint8(image)))
    texture.interpolate = False
    actors["image_plane"] = plotter.add_mesh(plane, texture=texture, lighting=False, pickable=True)

    chains: dict = {}
    info = {"cloud": cloud, "cloud_meshes": parts, "shown": int(keep.size), "total": int(total),
            "frustum": frustum, "store_frustum": store_frustum, "image_plane": plane, "eye": eye,
            "chains": chains, "actors": actors, "plane_depth": geo.plane, "far_depth": geo.far}

    def add_chain(x: int, y: int):
        """Trace image pixel (x, y), print its sequence and chain, draw the chain."""
        if (x, y) in chains:
            return chains[(x, y)]
        colour, chain = renderer.trace_pixel(x, y)
        print(pixel_report(renderer, x, y, colour, chain), flush=True)
        tint = CHAIN_COLORS[len(chains) % len(CHAIN_COLORS)]
        entry = {"chain": chain, "colour": colour}
        key = f"chain_{x}_{y}"
        if not chain:  # the pixel's ray meets nothing: draw it to the far end
            xy = _pixel_xy(v, x, y)
            entry["polyline"] = _polyline([v.eye, _on_plane(v, *xy, geo.far)])
            actors[key] = plotter.add_mesh(entry["polyline"], color=tint, line_width=3, pickable=False)
            chains[(x, y)] = entry
            return entry
        positions = np.array([c.position for c in chain], np.float64)
        entry["polyline"] = _polyline(np.vstack([v.eye, positions]))
        actors[key] = plotter.add_mesh(entry["polyline"], color=tint, line_width=4, pickable=False)
        entry["points"] = pv.PolyData(positions)
        actors[key + "_points"] = plotter.add_mesh(entry["points"], color=tint, point_size=14,
                                                   render_points_as_spheres=True, pickable=False)
        plotter.add_point_labels(positions, [f"{k} {c.surface_id}" for k, c in enumerate(chain)],
                                 font_size=12, show_points=False, shape_opacity=0.4, always_visible=True)
        # the pixels where each hit was found: their view rays out to the hit's depth,
        # and their footprints on the image plane
        hit_ij = np.array([(c.pixel[0] - v.guard_x, c.pixel[1] - v.guard_y) for c in chain], np.float64)
        hz = v.to_view(positions)[:, 2]
        hx, hy = _pixel_xy(v, hit_ij[:, 0], hit_ij[:, 1])
        n = len(chain)
        ends = _on_plane(v, hx, hy, hz)
        entry["rays"] = _lines(np.vstack([v.eye, ends]), [(0, k + 1) for k in range(n)])
        actors[key + "_rays"] = plotter.add_mesh(entry["rays"], color=tint, line_width=1, opacity=0.5,
                                                 pickable=False)
        lift = 0.999 * geo.plane  # just in front of the textured plane
        h = 0.5 * v.s
        sq_x = np.stack([hx - h, hx + h, hx + h, hx - h], axis=1).ravel()
        sq_y = np.stack([hy - h, hy - h, hy + h, hy + h], axis=1).ravel()
        sq = _on_plane(v, sq_x, sq_y, np.full(sq_x.shape, lift))
        entry["marks"] = _lines(sq, [(4 * k + e, 4 * k + (e + 1) % 4) for k in range(n) for e in range(4)])
        actors[key + "_marks"] = plotter.add_mesh(entry["marks"], color=tint, line_width=2, pickable=False)
        # the walked part of each checking segment: the projection of L1 from one hit to the next
        view_pos = v.to_view(positions)
        on_plane = _on_plane(v, view_pos[:, 0] / view_pos[:, 2], view_pos[:, 1] / view_pos[:, 2],
                             np.full(n, lift))
        if n > 1:
            entry["segments"] = _lines(on_plane, [(k, k + 1) for k in range(n - 1)])
            actors[key + "_segments"] = plotter.add_mesh(entry["segments"], color=tint, line_width=2,
                                                         pickable=False)
        # where a transparent end point sends the ray (into the environment)
        if chain[-1].opacity < 1.0:
            _, out_dir = _directions(renderer, chain)
            entry["exit"] = _lines([positions[-1], positions[-1] + 0.5 * geo.extent * out_dir], [(0, 1)])
            actors[key + "_exit"] = plotter.add_mesh(entry["exit"], color=tint, line_width=2, opacity=0.6,
                                                     pickable=False)
        chains[(x, y)] = entry
        return entry

    info["add_chain"] = add_chain
    for x, y in pixels:
        add_chain(int(x), int(y))

    plotter.add_text(f"{renderer.scene.name or renderer.scene.source}  [{color}]  "
                     f"{keep.size} of {total} points", font_size=10, color="white")
    # an oblique view from beside the camera, so eye, frustum, plane and cloud all show
    r, u, f = v.basis
    focus = 0.5 * (v.eye + geo.center)
    plotter.camera_position = [v.eye + geo.extent * (0.9 * r + 0.5 * u - 0.6 * f), focus, u]
    plotter.reset_camera()
    plotter.camera.zoom(1.6)

    if not off_screen:
        def on_pick(point):
            ij = pick_to_pixel(v, point)
            if ij is not None:
                add_chain(*ij)
                plotter.render()

        plotter.enable_surface_point_picking(callback=on_pick, show_message="press P over the image "
                                             "plane or a point to trace that pixel", show_point=False)
    return plotter, info


# -- command line ---------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m tools.inspect", description=__doc__.splitlines()[0],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", help="a .toml scene file or a .py scene module")
    p.add_argument("--frame", type=int, default=0, help="frame index (default 0)")
    p.add_argument("--color", choices=COLORS, default="rgb", help="what the point colours show")
    p.add_argument("--pixel", nargs=2, type=int, action="append", default=[], metavar=("X", "Y"),
                   help="image pixel (column, row) whose refraction chain to draw; repeatable")
    p.add_argument("--screenshot", help="save a PNG off screen instead of opening a window")
    p.add_argument("--size", help="WIDTHxHEIGHT render size, overrides the camera's")
    p.add_argument("--window", default="x".join(map(str, DEFAULT_WINDOW)),
                   help="WIDTHxHEIGHT of the window or screenshot (default %(default)s)")
    p.add_argument("--max-points", type=int, default=DEFAULT_MAX_POINTS,
                   help="subsample the cloud to this many points (default %(default)s)")
    p.add_argument("--hit-test", choices=sorted(HIT_TESTS), default=DEFAULT_HIT_TEST)
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        return _inspect(build_parser().parse_args(argv))
    except SystemExit as exc:  # --help
        return 0 if not exc.code else 2
    except (SceneError, ToolError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _inspect(args) -> int:
    from anim.driver import Driver
    from anim.sceneio import load
    from engine.render import Renderer

    require_pyvista()  # before any work: a render without a window to show it in is wasted
    if args.max_points < 1:
        raise ToolError(f"--max-points must be >= 1, got {args.max_points}")
    window = parse_size(args.window, "--window")
    size = parse_size(args.size, "--size") if args.size else None
    if args.screenshot:
        out = Path(args.screenshot)
        if out.suffix.lower() != ".png":
            raise ToolError(f"--screenshot must end in .png, got {args.screenshot!r}")
        if not out.parent.is_dir():
            raise ToolError(f"--screenshot: folder {str(out.parent)!r} does not exist")
    scene = load(args.scene)
    if size:
        scene = scene.with_size(*size)
    count = scene.frame_count
    if not (0 <= args.frame < count):
        raise ToolError(f"--frame {args.frame}: the scene has frames 0..{count - 1}")
    w, h = scene.camera.width, scene.camera.height
    for x, y in args.pixel:
        if not (0 <= x < w and 0 <= y < h):
            raise ToolError(f"--pixel {x} {y} is outside the {w}x{h} image (x in 0..{w - 1}, y in 0..{h - 1})")

    state = Driver(scene).state(args.frame)
    renderer = Renderer(state, args.hit_test)
    image = renderer.render()
    print(summary(renderer, args.max_points), flush=True)

    off_screen = bool(args.screenshot)
    if off_screen and sys.platform.startswith("linux") \
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # no display: EGL (a headless GPU or Mesa), unless the caller chose a window class
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    plotter, info = build_plotter(renderer, image, color=args.color, pixels=[tuple(p) for p in args.pixel],
                                  max_points=args.max_points, off_screen=off_screen, window_size=window)
    if off_screen:
        plotter.screenshot(args.screenshot)
        plotter.close()
        print(f"wrote {args.screenshot}", file=sys.stderr)
    else:
        plotter.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
