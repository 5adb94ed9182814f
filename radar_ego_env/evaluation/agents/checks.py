"""Input checks of the built-in policies: one clear error before any episode."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["require_positive"]


def require_positive(named_values: Iterable[tuple[str, float]]) -> None:
    """Raise ``ValueError`` naming the first ``(name, value)`` that is not a finite number
    above zero."""
    for name, value in named_values:
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a positive number, got {value!r}")
