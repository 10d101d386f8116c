"""Animation: timeline (keys, interpolation), driver (frame loop), video and progress output.

The few names for Python and notebooks::

    import anim
    scene = anim.load("scenes/rolling_ball.toml")    # a .toml file or a .py scene module
    anim.render_frame(scene, 12)                     # a Frame; Jupyter shows it

The command line is ``python -m anim render`` (:mod:`anim.cli`).
"""

from anim.frame import Frame, render_frame
from anim.sceneio import load

__all__ = ["Frame", "load", "render_frame"]
