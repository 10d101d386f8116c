"""Where the validation module's names went (kept for old imports).

The primitives are :mod:`engine._checks`, the table of fields
:mod:`engine.fields`, the checks of whole scenes :mod:`engine.schema` and the
keyed states they visit :func:`engine.timeline.states`.
"""

from engine._checks import SceneError, Where, one_line, show  # noqa: F401
from engine.fields import GEOMETRY_CHECKS  # noqa: F401
from engine.schema import check_scene  # noqa: F401
from engine.timeline import states  # noqa: F401
