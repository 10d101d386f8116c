"""The benchmark's glass scene in Mitsuba 3, for ``python -m tools.bench --mitsuba``.

Mitsuba is an optional extra (``pip install mitsuba``; its ``llvm_ad_rgb``
variant also needs the system's libLLVM, found by DrJit itself or named by
``DRJIT_LIBLLVM_PATH``).  :func:`mitsuba_dict` writes an engine
:class:`engine.scene.Scene` with Mitsuba's Python dict API: the same camera,
lights and background, and every surface as the triangles the engine
back-projects, with diffuse surfaces (checkers as Mitsuba's checkerboard
texture) and glass as a smooth dielectric.  The two renderers shade
differently (Mitsuba path-traces), so only their times compare, not their
pixels.
"""

from __future__ import annotations

import os
import time

import numpy as np

#: The Mitsuba variant compared against: the vectorised JIT on the CPU.
VARIANT = "llvm_ad_rgb"


def load_mitsuba(variant: str = VARIANT):
    """``(mitsuba module, None)`` with ``variant`` set, or ``(None, reason)``
    when it cannot be had (not installed, or the variant does not load)."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        return None, f"Mitsuba is not installed ({exc}); it is an optional extra: pip install mitsuba"
    try:
        mi.set_variant(variant)
    except Exception as exc:  # noqa: BLE001 - DrJit reports a missing libLLVM in several ways
        return None, (f"Mitsuba's {variant} variant does not load ({exc}); it needs the system's libLLVM "
                      "(apt-get install libllvm19, or DRJIT_LIBLLVM_PATH naming it)")
    return mi, None


def _bsdf(material):
    """A Mitsuba BSDF dict for an engine material: diffuse (with its checker),
    a dielectric where it is transparent, blended where it is partly so."""
    if material.checker is not None:
        cu, cv = material.checker.checks
        reflectance = {"type": "checkerboard", "color0": {"type": "rgb", "value": list(material.color)},
                       "color1": {"type": "rgb", "value": list(material.checker.color)},
                       "to_uv": _scale(cu / 2.0, cv / 2.0)}
    else:
        reflectance = {"type": "rgb", "value": list(material.color)}
    diffuse = {"type": "diffuse", "reflectance": reflectance}
    glass = {"type": "dielectric", "int_ior": float(material.ior)}
    if material.opacity >= 1.0:
        return {"type": "twosided", "bsdf": diffuse}
    if material.opacity <= 0.0:
        return glass
    return {"type": "blendbsdf", "weight": float(1.0 - material.opacity),
            "bsdf_0": {"type": "twosided", "bsdf": diffuse}, "bsdf_1": glass}


def _scale(su, sv):
    import mitsuba as mi
    return mi.ScalarTransform4f().scale([su, sv, 1.0])


def write_ply(path, mesh) -> None:
    """A binary PLY of an engine :class:`engine.kinds.surfaces.Mesh` (float32
    positions, normals and (u, v); int32 triangles), as Mitsuba's ``ply`` reads it."""
    v = np.empty(mesh.pos.shape[0], [("p", "<f4", 3), ("n", "<f4", 3), ("uv", "<f4", 2)])
    v["p"], v["n"], v["uv"] = mesh.pos, mesh.nrm, mesh.uv
    f = np.empty(mesh.tris.shape[0], [("k", "u1"), ("t", "<i4", 3)])
    f["k"], f["t"] = 3, mesh.tris
    props = "".join(f"property float {c}\n" for c in ("x", "y", "z", "nx", "ny", "nz", "u", "v"))
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {v.size}\n{props}"
            f"element face {f.size}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(path, "wb") as out:
        out.write(head.encode("ascii"))
        out.write(v.tobytes())
        out.write(f.tobytes())


def mitsuba_dict(scene, folder, integrator_depth: int | None = None) -> dict:
    """The Mitsuba scene dict of an engine scene: its camera, lights and
    background, and each visible surface as the triangles the engine
    back-projects (:func:`engine.store.raster.surface_mesh`, written as a PLY
    file into ``folder``, which must outlive ``mitsuba.load_dict``)."""
    from engine.store.raster import surface_mesh

    cam = scene.camera
    d = {"type": "scene",
         "integrator": {"type": "path", "max_depth": int(integrator_depth or scene.max_depth + 1)},
         "sensor": {"type": "perspective", "fov": float(cam.fov), "fov_axis": "x",
                    "to_world": _look_at(cam.eye, cam.look_at, cam.up),
                    "film": {"type": "hdrfilm", "width": int(cam.width), "height": int(cam.height),
                             "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": 1}},
         "background": {"type": "constant", "radiance": {"type": "rgb", "value": list(scene.background)}}}
    for k, light in enumerate(scene.lights):
        value = [float(c) * float(light.intensity) for c in light.color]
        if light.kind == "directional":
            d[f"light{k}"] = {"type": "directional", "direction": list(map(float, light.direction)),
                              "irradiance": {"type": "rgb", "value": value}}
        else:
            d[f"light{k}"] = {"type": "point", "position": list(map(float, light.position)),
                              "intensity": {"type": "rgb", "value": value}}
    for k, s in enumerate(scene.surfaces):
        if not s.visible:
            continue
        path = os.path.join(folder, f"surface{k}.ply")
        write_ply(path, surface_mesh(s))
        d[f"surface{k}"] = {"type": "ply", "filename": path, "face_normals": False, "bsdf": _bsdf(s.material)}
    return d


def _look_at(eye, target, up):
    import mitsuba as mi
    return mi.ScalarTransform4f().look_at(origin=list(map(float, eye)), target=list(map(float, target)),
                                          up=list(map(float, up)))


def render_ms(mi, loaded, spp: int = 1) -> float:
    """Milliseconds of one Mitsuba render of the ``loaded`` scene at ``spp``,
    its image evaluated (DrJit is lazy)."""
    import drjit as dr
    t = time.perf_counter()
    img = mi.render(loaded, spp=spp)
    dr.eval(img)
    dr.sync_thread()
    return 1e3 * (time.perf_counter() - t)


__all__ = ["VARIANT", "load_mitsuba", "mitsuba_dict", "render_ms", "write_ply"]
