"""Developer tools around the engine: the pyvista inspector, benchmarks, reports."""
