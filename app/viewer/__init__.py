"""The 3D viewer: a viser server in the FastAPI process (see :mod:`app.viewer.server`).

- :mod:`~app.viewer.geometry`: trails, thinning, stiffness ellipsoids, scene outlines (numpy);
- :mod:`~app.viewer.robot`: the Panda URDF from pybullet_data, joint order mapping;
- :mod:`~app.viewer.gui`: the side panel (show demos and models, teaching buttons);
- :mod:`~app.viewer.server`: :class:`ViewerService`, the server and its polling thread.

viser is imported only by ``ViewerService.start()``, never at import of this package.
"""

from .drawn import ViewerUnavailableError
from .server import ViewerService

__all__ = ["ViewerService", "ViewerUnavailableError"]
