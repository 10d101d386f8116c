"""The renderer: scenes of parametric surfaces to images, by the discrete-point
refraction trace (Wang & Pang, 2003).  Imports nothing else of the project.

``engine.__version__`` (``from engine import __version__``) is the version
of the installed distribution :data:`DISTRIBUTION`, the one place it is read
(``--version``, the tools), or ``"0+unknown"`` when the code runs from a
folder that was never pip-installed.
"""

#: The distribution's name, as in ``pip install discrete-refraction``.
DISTRIBUTION = "discrete-refraction"
_UNKNOWN = "0+unknown"


def __getattr__(name: str) -> str:
    # read on first use: importlib.metadata costs about 20 ms, every render would pay it
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib import metadata

    try:
        version = metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        version = _UNKNOWN
    globals()["__version__"] = version  # later look-ups find the attribute itself
    return version
