"""The exact analytic ray tracer of the same scenes, for validation
(:mod:`engine.reference.tracer`; its kernels: :mod:`engine.reference._kernels`)."""

from engine.reference.tracer import (Hit, ReferenceResult, ReferenceTables, build_tables, light_visibility,
                                     ray_color, render_reference, trace_ray)

__all__ = ["Hit", "ReferenceResult", "ReferenceTables", "build_tables", "light_visibility", "ray_color",
           "render_reference", "trace_ray"]
