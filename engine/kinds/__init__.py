"""The surface kinds: their geometry, tessellation and mesh files."""
