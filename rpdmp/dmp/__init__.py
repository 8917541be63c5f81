"""Periodic dynamic movement primitives on manifolds.

Notation used throughout the package:

- ``Y`` a point of the manifold M (position, quaternion, rotation matrix or SPD matrix)
- ``z`` the scaled velocity, a coordinate vector of the tangent space at ``Y``
- ``phi`` the phase in [0, 2 pi), ``Omega = 2 pi / period`` the angular frequency
- ``G`` the goal: the Frechet mean of one demonstrated period
- ``psi_i(phi) = exp(h (cos(phi - c_i) - 1))`` von Mises basis, ``c_i = 2 pi i / N``
- ``f(phi) = sum_i psi_i w_i / sum_i psi_i`` the forcing term, ``r`` the amplitude modulator

    z'   = Omega (alpha_z (beta_z Log_Y(G) - z) + r f(phi))
    Y'   = Omega z
    phi' = Omega
"""

from .periodic import DMPState, NotFittedError, PeriodicDMP

__all__ = ["DMPState", "NotFittedError", "PeriodicDMP"]
