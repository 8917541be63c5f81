"""Former home of the MCAP codecs, kept so existing imports work: see :mod:`app.mcap`."""

from app.mcap import *  # noqa: F403
from app.mcap import __all__  # noqa: F401
