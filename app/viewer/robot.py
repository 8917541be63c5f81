"""The Panda model the viewer draws: pybullet_data's ``franka_panda/panda.urdf`` via yourdfpy.

Loading parses the URDF and its meshes (about 2 s here), so the viewer does it in its own thread.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.sim.robot import HOME_Q, JOINT_NAMES


def panda_urdf_path() -> Path:
    """Where pybullet_data keeps the Panda URDF (the one the simulation loads)."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def load_panda_urdf(path: Path | None = None) -> Any:
    """The Panda as a ``yourdfpy.URDF`` with its visual meshes.

    pybullet_data's URDF names its meshes ``package://...`` relative to the URDF's folder, which
    yourdfpy cannot resolve by itself, hence the filename handler (yourdfpy calls it with a
    keyword argument ``fname``).
    """
    import yourdfpy

    urdf_path = panda_urdf_path() if path is None else Path(path)
    folder = urdf_path.parent

    def resolve(fname: str) -> str:
        return str(folder / fname.replace("package://", ""))

    return yourdfpy.URDF.load(urdf_path, filename_handler=resolve)


def joint_index(actuated: tuple[str, ...] | list[str]) -> NDArray[np.intp]:
    """Index into the simulation's joint vector (:data:`app.sim.robot.JOINT_NAMES`) of each of
    the URDF's ``actuated`` joints (the second finger mimics the first, so the URDF has 8)."""
    missing = [name for name in actuated if name not in JOINT_NAMES]
    if missing:
        raise ValueError(f"actuated: joints unknown to the simulation: {missing}")
    return np.array([JOINT_NAMES.index(name) for name in actuated], dtype=np.intp)


def home_joints() -> NDArray[np.float64]:
    """The simulation's joint vector (9,) at the home posture, fingers open."""
    from app.sim.robot import FINGER_OPEN

    return np.r_[HOME_Q, FINGER_OPEN, FINGER_OPEN].astype(np.float64)
