"""Back-projection (:mod:`engine.store.raster`), the persistent point store
(:mod:`engine.store.pointstore`), the mesh pool of every surface's triangles
(:mod:`engine.store.meshpool`) and the memory estimate
(:mod:`engine.store.budget`)."""
