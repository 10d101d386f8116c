"""The point-store inspector: ``python -m tools.inspect SCENE [options]``.

Shows one frame's store (docs/how-it-works.md "The store") as a 3D point cloud with
pyvista: every back-projected point of every sequence, the camera (eye,
view frustum, and the image plane textured with the rendered frame), and
the refraction chain of chosen pixels (paper, section 2) drawn through the
cloud: a polyline from the eye through every point the trace found, the
view ray and image-plane square of the pixel whose sequence held each hit,
and the walked part of each checking segment on the image plane.
With ``--light K`` the cloud is light K's store instead (the shadows'
view of the scene, :mod:`engine.trace.shadow`), with the light drawn: a
directional light's arrow and window, a point light's position and cube.

Options::

    --frame N            frame of an animated scene (default 0)
    --color MODE         rgb | surface | layer | depth | facing (default rgb)
    --pixel X Y          image pixel (column, row) whose chain to draw; repeatable
                         (with [camera] samples = N: a pixel of the N-times-larger sample grid)
    --light K            show light K's store instead of the camera's (needs shadows = true)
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

from anim.preview.chain import pixel_report, surface_opacity as _opacity, vec_text as _vec
from engine.scene.loader import SceneError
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
LIGHT_COLOR = "#ffd84a"
#: A point light's cube faces, in engine.trace.shadow.CUBE's order.
CUBE_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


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


def point_colors(materials, mat_of, sid, uv, tex_atlas=None, tex_table=None) -> np.ndarray:
    """Each point's own colour (texture, checker or material colour at its uv), uint8 (N, 3).

    A vectorised ``engine.trace.shade.surface_color``: unlit, so the cloud shows
    what the points carry rather than how a light falls on them.  Textures
    need the atlas and its table (:func:`engine.trace.texture.texture_arrays`).
    """
    from engine.trace.shade import M_B, M_CHECK_U, M_CHECK_V, M_CK_B, M_CK_R, M_R, M_TEX_REPEAT_U, M_TEX_REPEAT_V, M_TEXTURE
    from engine.trace.texture import TEX_H, TEX_OFFSET, TEX_W

    m = materials[mat_of[sid]]
    cu, cv = m[:, M_CHECK_U], m[:, M_CHECK_V]
    checker = (cu > 0.0) & (cv > 0.0)
    iu = np.minimum(np.floor(uv[:, 0] * cu), cu - 1.0).astype(np.int64)
    iv = np.minimum(np.floor(uv[:, 1] * cv), cv - 1.0).astype(np.int64)
    odd = checker & ((iu + iv) % 2 == 1)
    rgb = np.where(odd[:, None], m[:, M_CK_R:M_CK_B + 1], m[:, M_R:M_B + 1])
    textured = m[:, M_TEXTURE] >= 0.0
    if tex_table is not None and textured.any():
        k = m[textured, M_TEXTURE].astype(np.int64)
        off, w, h = (tex_table[k, c] for c in (TEX_OFFSET, TEX_W, TEX_H))
        s = uv[textured, 0].astype(np.float64) * m[textured, M_TEX_REPEAT_U]
        t = uv[textured, 1].astype(np.float64) * m[textured, M_TEX_REPEAT_V]
        x = (s - np.floor(s)) * w - 0.5
        y = (t - np.floor(t)) * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
        texel = [[tex_atlas[off + ((y0 + dy) % h) * w + (x0 + dx) % w].astype(np.float64)
                  for dx in (0, 1)] for dy in (0, 1)]
        rgb = rgb.copy()
        rgb[textured] = ((1 - fy) * ((1 - fx) * texel[0][0] + fx * texel[0][1])
                         + fy * ((1 - fx) * texel[1][0] + fx * texel[1][1]))
    return np.rint(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


# -- a light's store as a cloud -------------------------------------------------
def light_cloud(renderer, k: int) -> dict[str, np.ndarray]:
    """Light ``k``'s points in the light stores, in canonical order (pixel, then key).

    The light stores stack every light's faces in one store, face f holding
    store pixels f R^2 .. (f + 1) R^2 - 1 (:mod:`engine.trace._shadow_kernels`);
    this is ``renderer.shadows.store.canonical()`` restricted to light k's
    faces.  ``z`` is the depth along the point's face's forward axis,
    ``layer`` its position in its light pixel's sequence (0: nearest the
    light), and the added ``face`` (int32) the light's own face index (0 for
    a directional light, 0..5 in :data:`CUBE_FACES` order for a point light).

    Returns
    -------
    dict of str to ndarray
        ``Store.canonical()``'s fields (``pos`` of shape (N, 3), ``z``,
        ``sid``, ``layer``, ...) for light k's N points, and ``face`` (N,), int32.
    """
    sh = renderer.shadows
    first, count = (int(n) for n in sh.light_face[k])
    rr = sh.R * sh.R
    c = sh.store.canonical()
    keep = (c["pix"] >= first * rr) & (c["pix"] < (first + count) * rr)
    out = {name: a[keep] for name, a in c.items()}
    out["face"] = (out["pix"] // rr - first).astype(np.int32)
    return out


def light_facing(renderer, k: int, cloud) -> np.ndarray:
    """Whether each point of :func:`light_cloud` faces light ``k`` (bool (N,)).

    From the normal and the face's geometry (what the store's front-face
    flag says too, worked out here on its own).
    """
    from engine.trace import _shadow_kernels as SK

    sh = renderer.shadows
    rows = sh.faces[int(sh.light_face[k, 0]) + cloud["face"]]
    nrm = cloud["nrm"].astype(np.float64)
    if rows.shape[0] and rows[0, SK.F_KIND] == SK.ORTHO:
        towards = rows[:, SK.F_FX:SK.F_FZ + 1]
    else:
        towards = cloud["pos"].astype(np.float64) - rows[:, SK.F_OX:SK.F_OZ + 1]
    return np.einsum("ij,ij->i", nrm, towards) < 0.0


def check_light(renderer, k: int) -> None:
    """:class:`ValueError` unless ``renderer`` has a light store for light ``k``."""
    n = len(renderer.scene.lights)
    if renderer.shadows is None:
        raise ValueError("the scene has no light stores: it needs [scene] shadows = true and a light")
    if not (0 <= k < n):
        raise ValueError(f"light must be in 0..{n - 1}, got {k}")


# -- text reports ---------------------------------------------------------------
def summary(renderer, max_points: int) -> str:
    """Points per surface, the sequence-length histogram and the subsample size."""
    st = renderer.store
    stats = st.stats()
    ids = [s.id for s in renderer.scene.surfaces]
    v = renderer.store_view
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


def light_summary(renderer, k: int, max_points: int) -> str:
    """Light ``k``'s store: its faces, points per face and surface, sequence lengths."""
    from engine.trace import _shadow_kernels as SK

    sh = renderer.shadows
    first, count = (int(n) for n in sh.light_face[k])
    c = light_cloud(renderer, k)
    ids = [s.id for s in renderer.scene.surfaces]
    light = renderer.scene.lights[k]
    n = c["z"].shape[0]
    surfaces = np.unique(c["sid"])
    if light.kind == "directional":
        face = sh.faces[first]
        where = (f"directional along {_vec(face[SK.F_FX:SK.F_FZ + 1])}, window "
                 f"{2.0 * face[SK.F_HALF]:.4g} wide")
    else:
        where = f"point at {_vec(sh.faces[first, SK.F_OX:SK.F_OZ + 1])}"
    lines = [f"light {k} ({where}): {count} face(s) of {sh.R}x{sh.R}, {n} points, "
             f"{surfaces.size} surfaces"]
    if count > 1:
        per_face = np.bincount(c["face"], minlength=count)
        lines.append("  points per face: " + ", ".join(f"{CUBE_FACES[f]}: {per_face[f]}" for f in range(count)))
    for s in surfaces:
        lines.append(f"  surface {s} {ids[s]!r}: {int(np.count_nonzero(c['sid'] == s))} points")
    rr = sh.R * sh.R
    seq_len = sh.store.seq_len[first * rr:(first + count) * rr]
    hist = np.bincount(seq_len)
    lines.append("sequence lengths (length: light pixels): "
                 + ", ".join(f"{m}: {h}" for m, h in enumerate(hist) if h))
    lit = seq_len[seq_len > 0]
    lines.append(f"mean sequence {lit.mean() if lit.size else 0.0:.2f}, max {int(seq_len.max(initial=0))}")
    lines.append(f"showing {min(n, max_points)} of {n} points")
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

    Replays the kernel's refraction (``engine.trace._refract_kernels.refract``),
    so the exit ray is the one the trace followed into the environment.
    """
    from engine.trace import _refract_kernels as RK
    from engine.trace.shade import M_IOR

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


def _scalar_title(color, light):
    if color == "layer":
        return "position in sequence" if light is None else "position in light sequence (0: lit)"
    return "view depth z" if light is None else "light depth z"


def _draw_light(plotter, renderer, k, cloud, geo, actors) -> dict:
    """Light ``k`` in the world: a directional light's arrow along its
    direction through its window's centre and the window's square (at the
    near end of its points, with the box it sweeps to the far end, dimmer);
    a point light's sphere, a small cube of its six faces around it and the
    cube's corner rays (the faces' borders) out to its farthest point."""
    import pyvista as pv

    from engine.trace import _shadow_kernels as SK

    sh = renderer.shadows
    first = int(sh.light_face[k, 0])
    face = sh.faces[first]
    z = cloud["z"].astype(np.float64)
    out = {"kind": renderer.scene.lights[k].kind}
    if face[SK.F_KIND] == SK.ORTHO:
        r, u, f = (face[c:c + 3] for c in (SK.F_RX, SK.F_UX, SK.F_FX))
        half = face[SK.F_HALF]
        if z.size:
            z0, z1 = z.min() - 0.1 * half, z.max()
        else:
            z0 = float(geo.center @ f) - half
            z1 = z0 + 2.0 * half
        sx = face[SK.F_CX] + half * np.array([-1.0, 1.0, 1.0, -1.0])
        sy = face[SK.F_CY] + half * np.array([-1.0, -1.0, 1.0, 1.0])
        near = sx[:, None] * r + sy[:, None] * u + z0 * f
        far = sx[:, None] * r + sy[:, None] * u + z1 * f
        square = [(e, (e + 1) % 4) for e in range(4)]
        out["window"] = _lines(near, square)
        actors["light_window"] = plotter.add_mesh(out["window"], color=LIGHT_COLOR, line_width=2,
                                                  pickable=False)
        out["box"] = _lines(np.vstack([near, far]), [(e, e + 4) for e in range(4)]
                            + [(a + 4, b + 4) for a, b in square])
        actors["light_box"] = plotter.add_mesh(out["box"], color=LIGHT_COLOR, line_width=1, opacity=0.35,
                                               pickable=False)
        centre = face[SK.F_CX] * r + face[SK.F_CY] * u + z0 * f
        out["arrow"] = pv.Arrow(start=centre - 0.5 * half * f, direction=f, scale=half,
                                shaft_radius=0.02, tip_radius=0.06, tip_length=0.2)
        actors["light_arrow"] = plotter.add_mesh(out["arrow"], color=LIGHT_COLOR, pickable=False)
    else:
        eye = face[SK.F_OX:SK.F_OZ + 1]
        out["sphere"] = pv.Sphere(radius=0.025 * geo.extent, center=eye)
        actors["light_sphere"] = plotter.add_mesh(out["sphere"], color=LIGHT_COLOR, lighting=False,
                                                  pickable=False)
        corners = np.array([(x, y, w) for x in (-1.0, 1.0) for y in (-1.0, 1.0) for w in (-1.0, 1.0)])
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
                 if np.count_nonzero(corners[a] != corners[b]) == 1]
        out["cube"] = _lines(eye + 0.08 * geo.extent * corners, edges)
        actors["light_cube"] = plotter.add_mesh(out["cube"], color=LIGHT_COLOR, line_width=2, pickable=False)
        reach = float(z.max()) if z.size else geo.extent
        out["corner_rays"] = _lines(np.vstack([eye, eye + reach * corners]), [(0, c + 1) for c in range(8)])
        actors["light_corner_rays"] = plotter.add_mesh(out["corner_rays"], color=LIGHT_COLOR, line_width=1,
                                                       opacity=0.35, pickable=False)
    return out


def build_plotter(renderer, image, *, color: str = "rgb", pixels=(), max_points: int = DEFAULT_MAX_POINTS,
                  off_screen: bool = True, window_size=DEFAULT_WINDOW, light: int | None = None):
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
    light : int, optional
        Show light ``light``'s store (:func:`light_cloud`) as the cloud
        instead of the camera's, and draw the light; the camera and the
        chains are drawn as without it.  For a light, ``depth`` is the depth
        along the light's face, ``layer`` the position in the light pixel's
        sequence (0: lit) and ``facing`` whether the normal faces the light.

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
        the function the picking callback uses.  With ``light``: ``light``
        (its index) and ``light_marks`` ({"kind", and "arrow" and "window"
        for a directional light, "sphere", "cube" and "corner_rays" for a
        point light}).
    """
    import pyvista as pv

    from anim.outputs.video import to_uint8

    if color not in COLORS:
        raise ValueError(f"color must be one of {COLORS}, got {color!r}")
    v = renderer.view
    camera = renderer.store.canonical()
    geo = _Scene3D(renderer, camera["pos"], camera["z"])  # the camera's geometry, with or without a light
    if light is None:
        canon = camera
        front = (canon["flags"] & 1).astype(bool)
    else:
        check_light(renderer, light)
        canon = light_cloud(renderer, light)
        front = light_facing(renderer, light, canon)
    total = canon["z"].shape[0]
    keep = subsample(total, max_points)
    pos = canon["pos"][keep]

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
    cloud["front"] = front[keep].astype(np.uint8)
    point_kw = dict(render_points_as_spheres=False, point_size=3, pickable=True, lighting=False)
    parts = []
    if color in ("rgb", "surface", "facing"):
        if color == "rgb":
            rgb = point_colors(renderer.materials, renderer.mat_of, sid, canon["uv"][keep],
                               renderer.tex_atlas, renderer.tex_table)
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
            scalar_bar_args={"title": _scalar_title(color, light)})
        parts.append(cloud)
    if color == "surface":
        ids = [s.id for s in renderer.scene.surfaces]
        shown = sorted(renderer.store.surfaces) if light is None else np.unique(canon["sid"]).tolist()
        labels = [[f"{k} {ids[k]}", tuple(PALETTE[k % len(PALETTE)] / 255.0)] for k in shown]
        if labels:
            plotter.add_legend(labels=labels, bcolor=(0.1, 0.1, 0.1), size=(0.18, 0.04 * len(labels)))
    elif color == "facing":
        seen = "the camera" if light is None else "the light"
        plotter.add_legend(labels=[[f"faces {seen}", tuple(np.array(FRONT) / 255.0)],
                                   [f"faces away from {seen}", tuple(np.array(BACK) / 255.0)]],
                           bcolor=(0.1, 0.1, 0.1), size=(0.22, 0.08))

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
    scene = renderer.scene  # the frame as the scene displays it (its view and exposure)
    texture = pv.Texture(np.ascontiguousarray(to_uint8(image, scene.view, float(scene.exposure))))
    texture.interpolate = False
    actors["image_plane"] = plotter.add_mesh(plane, texture=texture, lighting=False, pickable=True)

    chains: dict = {}
    info = {"cloud": cloud, "cloud_meshes": parts, "shown": int(keep.size), "total": int(total),
            "frustum": frustum, "store_frustum": store_frustum, "image_plane": plane, "eye": eye,
            "chains": chains, "actors": actors, "plane_depth": geo.plane, "far_depth": geo.far}
    if light is not None:
        info["light"] = light
        info["light_marks"] = _draw_light(plotter, renderer, light, canon, geo, actors)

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
        # (store pixels: the base samples' with adaptive anti-aliasing, whose pixels are the image's)
        sv = renderer.store_view
        hit_ij = np.array([(c.pixel[0] - sv.guard_x, c.pixel[1] - sv.guard_y) for c in chain], np.float64)
        hz = v.to_view(positions)[:, 2]
        hx, hy = _pixel_xy(sv, hit_ij[:, 0], hit_ij[:, 1])
        n = len(chain)
        ends = _on_plane(v, hx, hy, hz)
        entry["rays"] = _lines(np.vstack([v.eye, ends]), [(0, k + 1) for k in range(n)])
        actors[key + "_rays"] = plotter.add_mesh(entry["rays"], color=tint, line_width=1, opacity=0.5,
                                                 pickable=False)
        lift = 0.999 * geo.plane  # just in front of the textured plane
        h = 0.5 * sv.s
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

    what = "" if light is None else f"light {light} ({renderer.scene.lights[light].kind})  "
    plotter.add_text(f"{renderer.scene.name or renderer.scene.source}  [{color}]  {what}"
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
    p.add_argument("--light", type=int, metavar="K",
                   help="show light K's store (the shadows' view) instead of the camera's; "
                        "needs [scene] shadows = true")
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
    if args.light is not None and args.light < 0:
        raise ToolError(f"--light must be >= 0, got {args.light}")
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
    n = scene.camera.samples  # with samples, pixels are those of the sample grid (engine.render)
    w, h = scene.camera.width * n, scene.camera.height * n
    grid = "image" if n == 1 else f"sample grid ({n} x {n} samples per pixel)"
    for x, y in args.pixel:
        if not (0 <= x < w and 0 <= y < h):
            raise ToolError(f"--pixel {x} {y} is outside the {w}x{h} {grid} (x in 0..{w - 1}, y in 0..{h - 1})")
    if args.light is not None:
        n = len(scene.lights)
        if not scene.shadows:
            raise ToolError(f"--light {args.light}: {args.scene} has no shadows: set [scene] shadows = true")
        if args.light >= n:
            raise ToolError(f"--light {args.light}: the scene has {n} light{'' if n == 1 else 's'}"
                            + (f" (0..{n - 1})" if n else ""))

    state = Driver(scene).state(args.frame)
    renderer = Renderer(state, args.hit_test)
    image = renderer.render()
    print(summary(renderer, args.max_points) if args.light is None
          else light_summary(renderer, args.light, args.max_points), flush=True)

    off_screen = bool(args.screenshot)
    if off_screen and sys.platform.startswith("linux") \
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # no display: EGL (a headless GPU or Mesa), unless the caller chose a window class
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    plotter, info = build_plotter(renderer, image, color=args.color, pixels=[tuple(p) for p in args.pixel],
                                  max_points=args.max_points, off_screen=off_screen, window_size=window,
                                  light=args.light)
    if off_screen:
        plotter.screenshot(args.screenshot)
        plotter.close()
        print(f"wrote {args.screenshot}", file=sys.stderr)
    else:
        plotter.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
