"""The one way the wrappers merge a user's settings dict over their defaults."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def merge_settings(
    what: str,
    defaults: dict[str, Any],
    given: dict[str, Any] | None,
    accepted: Iterable[str] | None = None,
) -> dict[str, Any]:
    """Return ``defaults`` updated with ``given`` (``None`` means no changes).

    Raises:
        ValueError: ``given`` is not a dict, or has a key outside ``accepted`` (default:
            the keys of ``defaults``), naming ``what`` and the valid keys.
    """
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise ValueError(f"{what} must be a dict, got {type(given).__name__}")
    valid = set(defaults) if accepted is None else set(accepted)
    unknown = sorted(set(given) - valid)
    if unknown:
        raise ValueError(f"unknown {what} keys {unknown}; valid keys are {sorted(valid)}")
    return {**defaults, **given}
