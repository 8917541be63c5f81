"""Former name of :mod:`app.recordings`, kept so that ``from app.mcap import ...`` still works.

New code imports :mod:`app.recordings`.
"""

from app.recordings import *  # noqa: F403
from app.recordings import __all__ as __all__
