"""A pixel's store sequence and refraction chain as text (paper, section 2).

The inspector (``tools.inspect``) prints it for the pixels it draws; the
preview shows it for the pixel clicked.  The chain itself is the engine's
(:meth:`engine.render.Renderer.trace_pixel`); this module only words it.
"""

from __future__ import annotations

__all__ = ["pixel_report", "surface_opacity", "vec_text"]


def surface_opacity(renderer, sid: int) -> float:
    """The opacity t of surface ``sid``'s material in ``renderer``'s tables."""
    from engine.trace.shade import M_OPACITY

    return renderer.materials[renderer.mat_of[sid], M_OPACITY]


def vec_text(v) -> str:
    """A 3-vector as ``(+x.xxxx, +y.yyyy, +z.zzzz)``."""
    return "(" + ", ".join(f"{c:+.4f}" for c in v) + ")"


def pixel_report(renderer, x: int, y: int, colour, chain) -> str:
    """The store sequence that holds sample (x, y) and the chain its trace found.

    The sequence is that of store pixel (x // step, y // step) plus the
    guard band, ``step`` the renderer's ``store_step`` (1, or N with
    adaptive anti-aliasing, whose store holds the base samples only).

    Parameters
    ----------
    renderer : engine.render.Renderer
        In the state that was traced.
    x, y : int
        A pixel of the renderer's sample grid (the image pixel itself with
        one sample per pixel).
    colour, chain
        What ``renderer.trace_pixel(x, y)`` returned.

    Returns
    -------
    str
        One line for the pixel, a table of its sequence (depth, surface,
        opacity, face, normal) and a table of the chain's points (surface,
        opacity, hit-test threshold, the store pixel whose sequence held it
        less the guard band, position).
    """
    v, st, step = renderer.store_view, renderer.store, renderer.store_step
    ids = [s.id for s in renderer.scene.surfaces]
    si, sj = x // step + v.guard_x, y // step + v.guard_y
    seq = st.sequence(si, sj)
    lines = [f"pixel ({x}, {y}) [store ({si}, {sj})]: colour ({colour[0]:.4f}, {colour[1]:.4f}, "
             f"{colour[2]:.4f}), sequence of {seq.size} point(s)"]
    lines.append("  #  z          surface         opacity  face   normal")
    for k, h in enumerate(seq):
        face = "front" if st.flags[h] & 1 else "back"
        lines.append(f"  {k:<2} {st.z[h]:<10.5f} {st.sid[h]:>2} {ids[st.sid[h]]:<12} "
                     f"{surface_opacity(renderer, st.sid[h]):<8.3f} {face:<6} {vec_text(st.nrm[h])}")
    lines.append(f"  chain of {len(chain)} point(s):")
    lines.append("  #  surface         opacity  threshold   found in pixel  position")
    for k, c in enumerate(chain):
        found = f"({c.pixel[0] - v.guard_x}, {c.pixel[1] - v.guard_y})"
        lines.append(f"  {k:<2} {c.surface:>2} {c.surface_id:<12} {c.opacity:<8.3f} {c.threshold:<11.6f} "
                     f"{found:<15} {vec_text(c.position)}")
    return "\n".join(lines)
