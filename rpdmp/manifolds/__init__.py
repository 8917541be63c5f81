"""Manifolds for periodic DMPs: R^n, S^3 (unit quaternions), SO(3) and SPD(m)."""

from __future__ import annotations

from typing import Any

from .base import Manifold
from .euclidean import Euclidean
from .quaternion import UnitQuaternion
from .so3 import SO3
from .spd import SPD

_REGISTRY: dict[str, type[Manifold]] = {
    "Euclidean": Euclidean,
    "UnitQuaternion": UnitQuaternion,
    "SO3": SO3,
    "SPD": SPD,
}


def manifold_from_dict(d: dict[str, Any]) -> Manifold:
    """Rebuild a manifold from :meth:`Manifold.to_dict`."""
    if not isinstance(d, dict) or d.get("type") not in _REGISTRY:
        raise ValueError(
            f"manifold: unknown manifold description {d!r}; "
            f"expected type one of {sorted(_REGISTRY)}"
        )
    kind = d["type"]
    if kind == "Euclidean":
        return Euclidean(int(d["n"]))
    if kind == "SPD":
        return SPD(int(d["m"]))
    return _REGISTRY[kind]()


__all__ = ["SO3", "SPD", "Euclidean", "Manifold", "UnitQuaternion", "manifold_from_dict"]
