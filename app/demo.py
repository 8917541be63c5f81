"""The in-memory demonstration: what the store reads and writes and the simulator records."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from numpy.typing import NDArray

Array = NDArray[Any]


@dataclass
class Demonstration:
    """A recorded demonstration. Times are seconds from ``start_ns`` (absolute log time, ns).

    Quaternions are w, x, y, z (convert at the MCAP/PyBullet boundary only). Stiffness is the
    3x3 translational stiffness in N/m, in the world frame, sampled at its own times.
    """

    t: Array  # (T,) seconds, strictly increasing, t[0] == 0
    position: Array  # (T, 3) metres
    orientation: Array  # (T, 4) unit quaternions w, x, y, z
    stiffness_t: Array | None = None  # (S,) seconds
    stiffness: Array | None = None  # (S, 3, 3) N/m
    joint_t: Array | None = None  # (J,) seconds
    joint_names: list[str] = field(default_factory=list)
    joint_positions: Array | None = None  # (J, n_joints) rad or m
    joint_velocities: Array | None = None
    joint_efforts: Array | None = None
    name: str = "demo"
    robot: str = "panda"
    scene: str = ""
    source: str = "studio"  # studio | simulator | upload | foxglove-protobuf | ros2 | ...
    frame_id: str = "world"
    start_ns: int = 0
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def channels(self) -> list[str]:
        out = ["position", "orientation"]
        if self.stiffness is not None and len(self.stiffness):
            out.append("stiffness")
        if self.joint_positions is not None and len(self.joint_positions):
            out.append("joint_states")
        return out

    def summary(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "duration_s": self.duration_s,
            "n_samples": self.n_samples,
            "channels": self.channels,
            "robot": self.robot,
            "scene": self.scene,
            "source": self.source,
        }


#: longest display name kept (names are labels, never paths)
MAX_LABEL_CHARS = 200
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def clean_label(text: str | None) -> str | None:
    """A display name from outside (a form, a file's metadata): control characters dropped,
    whitespace trimmed, at most :data:`MAX_LABEL_CHARS` characters; None when nothing is left."""
    if text is None:
        return None
    clean = _CONTROL.sub("", str(text)).strip()[:MAX_LABEL_CHARS].strip()
    return clean or None
