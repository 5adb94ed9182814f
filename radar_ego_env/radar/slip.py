"""Side-slip model: the settings and the pure law, independent of highway-env.

highway-env's kinematic car has exactly zero lateral velocity at the rear axle, so a 2-DOF
(Ackermann) estimator is exact there. The side slip injected here makes the rear axle
drift sideways in turns, like a car on a slippery road:

    vy = -gain * yaw_rate * vx,   |vy| <= max_lateral_speed

(ISO 8855 vehicle frame at the rear axle; ``yaw_rate * vx`` is the lateral acceleration,
m/s²; ``gain`` in s). A positive gain drifts the rear outward of the turn (the car points
further into the turn than it travels), which is what a rear tyre needs to build up lateral
force. With the default gain 0.04 s, a turn at 10 m/s and 15°/s gives vy ≈ -0.1 m/s, the
paper's icy corner. Low-friction patches (discs on the road) use their own, larger gain.

The highway-env side (moving the ego, storing the truth) is
:class:`radar_ego_env.radar.highway.SideSlip`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SideSlipConfig", "slip_lateral_speed"]


def slip_lateral_speed(
    yaw_rate: ArrayLike, vx: ArrayLike, gain: ArrayLike, max_lateral_speed: float
) -> NDArray[np.float64]:
    """Lateral speed (m/s, ISO, left positive) of the rear axle from side slip.

    Args:
        yaw_rate: yaw rate (rad/s, counter-clockwise positive).
        vx: longitudinal speed (m/s) of the rear axle.
        gain: slip gain (s): lateral speed per lateral acceleration.
        max_lateral_speed: cap (m/s) on the magnitude of the result.
    """
    vy = -np.asarray(gain, float) * np.asarray(yaw_rate, float) * np.asarray(vx, float)
    return np.clip(vy, -max_lateral_speed, max_lateral_speed)


def _positive(name: str, value: Any, allow_zero: bool = True) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"side_slip {name!r} must be a number, got {value!r}") from err
    if not math.isfinite(out) or out < 0.0 or (out == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"side_slip {name!r} must be finite and {bound}, got {value!r}")
    return out


@dataclass(frozen=True)
class SideSlipConfig:
    """Validated side-slip settings (the ``radar={"side_slip": {...}}`` dict).

    Attributes:
        gain: slip gain (s) everywhere on the road: ``vy = -gain * yaw_rate * vx``.
            Default 0.04 (≈ 0.1 m/s at 10 m/s and 15°/s, the paper's icy corner).
        patches: explicit low-friction patches, each ``{"center": (x, y), "radius": r,
            "gain": g}`` with the centre in highway-env world coordinates (m, y down),
            radius in m and gain in s. Inside a patch the larger of the two gains applies.
        random_patches: number of extra patches placed at reset at random points on the
            lanes (drawn from the radar's seeded generator). Default 0.
        patch_radius: radius (m) of the random patches. Default 20.
        patch_gain: gain (s) of the random patches. Default 0.15.
        max_lateral_speed: cap (m/s) on the slip's lateral speed. Default 2.
    """

    gain: float = 0.04
    patches: tuple[tuple[float, float, float, float], ...] = ()
    random_patches: int = 0
    patch_radius: float = 20.0
    patch_gain: float = 0.15
    max_lateral_speed: float = 2.0

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Every key with its default value."""
        return {f.name: getattr(cls(), f.name) for f in fields(cls)} | {"patches": []}

    @classmethod
    def from_dict(cls, config: Mapping[str, Any] | None) -> SideSlipConfig:
        """Merge ``config`` over the defaults and validate it.

        Raises:
            ValueError: unknown key or invalid value.
        """
        config = dict(config or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown side_slip key(s) {unknown}; valid keys: {sorted(known)}")
        out: dict[str, Any] = {}
        for name in ("gain", "patch_gain", "max_lateral_speed"):
            if name in config:
                out[name] = _positive(name, config[name])
        if "patch_radius" in config:
            out["patch_radius"] = _positive("patch_radius", config["patch_radius"], False)
        if "random_patches" in config:
            n = config["random_patches"]
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
                raise ValueError(f"side_slip 'random_patches' must be an int >= 0, got {n!r}")
            out["random_patches"] = int(n)
        if "patches" in config:
            out["patches"] = tuple(_parse_patch(p) for p in _as_sequence(config["patches"]))
        return cls(**out)

    def patch_array(self) -> NDArray[np.float64]:
        """Explicit patches as ``(P, 4)``: centre x, centre y (highway-env world, m), radius
        (m), gain (s)."""
        return np.array(self.patches, dtype=float).reshape(-1, 4)


def _as_sequence(value: Any) -> Sequence[Any]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ValueError(f"side_slip 'patches' must be a list of dicts, got {value!r}")
    return value


def _parse_patch(patch: Any) -> tuple[float, float, float, float]:
    if not isinstance(patch, Mapping):
        raise ValueError(f"a side_slip patch must be a dict, got {patch!r}")
    unknown = sorted(set(patch) - {"center", "radius", "gain"})
    if unknown or "center" not in patch:
        raise ValueError(
            f"a side_slip patch needs 'center' and may have 'radius', 'gain'; got {dict(patch)!r}"
        )
    try:
        cx, cy = (float(v) for v in patch["center"])
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"side_slip patch 'center' must be (x, y), got {patch['center']!r}"
        ) from err
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise ValueError(f"side_slip patch 'center' must be finite, got {patch['center']!r}")
    radius = _positive("radius", patch.get("radius", SideSlipConfig.patch_radius), False)
    gain = _positive("gain", patch.get("gain", SideSlipConfig.patch_gain))
    return (cx, cy, radius, gain)
