"""The paper's refraction trace (:mod:`engine.trace.refract`), shading
(:mod:`engine.trace.shade`), shadows from light stores
(:mod:`engine.trace.shadow`), the environment and textures."""
