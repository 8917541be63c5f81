"""Number checks and constants shared by the whole library (written once, used everywhere).

Every check raises ``ValueError`` whose message starts with the caller's argument name, so a
user sees which input is wrong and what was expected.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

TWO_PI = 2.0 * math.pi
#: float64 machine epsilon and smallest normal number
EPS = float(np.finfo(np.float64).eps)
TINY = float(np.finfo(np.float64).tiny)


def is_number(value: Any) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def check_number(value: Any, name: str, *, low: float | None = None, strict: bool = False) -> float:
    """A finite number, optionally ``>= low`` (``> low`` with ``strict``); no coercion."""
    if not is_number(value):
        raise ValueError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if low is not None and (v < low or (strict and v == low)):
        raise ValueError(f"{name}: must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return v


def check_positive(value: Any, name: str) -> float:
    """A positive finite number; anything ``float()`` accepts (numpy scalars, 0-d arrays)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a positive number, got {value!r}") from exc
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name}: expected a positive finite number, got {value!r}")
    return v


def check_int(value: Any, name: str, low: int) -> int:
    """An integer (Python or numpy, not bool) ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


# Input tolerances (declared once; the manifolds and the impedance helpers use these).
#: accepted relative asymmetry |A - A^T| <= SYM_TOL |A| of input matrices
SYM_TOL = 1e-8
#: relative tolerance on negative eigenvalues of a positive semi-definite stiffness
PSD_TOL = 1e-10
#: accepted deviation of |q| from 1 for input quaternions
UNIT_TOL = 1e-6
#: accepted deviation of R^T R from the identity (max abs entry) for input rotation matrices
ORTHO_TOL = 1e-6
