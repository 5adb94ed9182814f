"""Control-law helpers of the built-in controllers: LQR gains, discretisation, units.

Example:
    >>> import numpy as np
    >>> k = lqr_gain(np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    >>> round(float(k[0, 0]), 6)  # scalar DARE: p = (1 + 5 ** 0.5) / 2, k = p / (1 + p)
    0.618034
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import linalg

__all__ = ["lqr_gain", "to_unit", "wrap_angle", "zero_order_hold"]

FloatArray = NDArray[np.float64]


def lqr_gain(
    a: FloatArray,
    b: FloatArray,
    q: FloatArray,
    r: FloatArray,
    s: FloatArray | None = None,
) -> FloatArray:
    """Discrete-time LQR gain ``K`` (``u = -K x``) minimising sum x'Qx + u'Ru + 2x'Su.

    Solves the discrete algebraic Riccati equation with ``scipy.linalg.solve_discrete_are``
    and returns ``K = (R + B'PB)^-1 (B'PA + S')``.
    """
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    q, r = np.atleast_2d(q), np.atleast_2d(r)
    s = np.zeros((a.shape[0], b.shape[1])) if s is None else np.atleast_2d(s)
    p = linalg.solve_discrete_are(a, b, q, r, s=s)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a + s.T)


def zero_order_hold(a: FloatArray, b: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """``(A_d, B_d)`` of ``x' = A x + B u`` with ``u`` held over ``dt`` (matrix exponential)."""
    n, m = a.shape[0], b.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a * dt, b * dt
    phi = linalg.expm(block)
    return phi[:n, :n], phi[:n, n:]


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi), rad."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def to_unit(value: float, bounds: tuple) -> float:
    """``value`` in ``bounds`` mapped to highway-env's action scale [-1, 1] (clipped)."""
    low, high = float(bounds[0]), float(bounds[1])
    return float(np.clip(-1.0 + 2.0 * (value - low) / (high - low), -1.0, 1.0))
