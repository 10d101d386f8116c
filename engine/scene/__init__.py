"""The scene: its model (:mod:`engine.scene.model`), the one table of its
fields (:mod:`engine.scene.fields`), the checks (:mod:`engine.scene.checks`,
:mod:`engine.scene.schema`), the TOML loader (:mod:`engine.scene.loader`)
and the timeline (:mod:`engine.scene.timeline`).

The model's names are re-exported here: ``from engine.scene import Scene``.
"""

from engine.scene.model import *  # noqa: F401,F403
from engine.scene.model import __all__  # noqa: F401
