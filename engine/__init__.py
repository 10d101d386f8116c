"""The renderer: scenes of parametric surfaces to images, by the discrete-point
refraction trace (Wang & Pang, 2003).  Imports nothing else of the project."""
