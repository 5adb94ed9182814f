"""The grid of a degradation sweep: ``--vary KEY=V1,V2,...``, its keys and its points.

See :mod:`radar_ego_env.evaluation.sweep.run`.

Example:
    >>> from radar_ego_env.evaluation.loop.rollout import RunSettings
    >>> base = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config={"duration": 2})
    >>> points = sweep_points(base, [parse_vary("radar.sigma_velocity=0.1,1")])
    >>> [p.settings.radar for p in points]
    [{'sigma_velocity': 0.1}, {'sigma_velocity': 1}]
"""

from __future__ import annotations

import copy
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

from radar_ego_env.evaluation.loop.closed_loop import to_jsonable
from radar_ego_env.evaluation.loop.rollout import RunSettings

__all__ = [
    "SECTIONS",
    "SweepPoint",
    "Vary",
    "parse_vary",
    "sweep_points",
    "validate_key",
    "validate_points",
]

SECTIONS: tuple[str, ...] = ("config", "radar", "faults", "estimator", "ego_motion")
"""Valid prefixes of a ``--vary`` key (``RunSettings`` fields)."""


@dataclass(frozen=True)
class Vary:
    """One ``--vary KEY=V1,V2,...``: a dotted setting and its values, in order."""

    key: str
    values: tuple[Any, ...]

    @property
    def section(self) -> str:
        """The ``RunSettings`` field the key belongs to (``"radar"``, ``"config"``...)."""
        return self.key.split(".", 1)[0]


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets and quotes (``[0,1],[2]`` -> two items)."""
    parts, depth, quote, current = [], 0, False, []
    for char in text:
        if char == '"':
            quote = not quote
        elif not quote and char in "[{":
            depth += 1
        elif not quote and char in "]}":
            depth -= 1
        if char == "," and depth == 0 and not quote:
            parts.append("".join(current))
            current = []
        else:
            current.append(char)
    parts.append("".join(current))
    return parts


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_vary(text: str) -> Vary:
    """Parse ``KEY=V1,V2,...`` (values: JSON, else the string itself).

    Raises:
        ValueError: no ``=``, an empty key, no values, an empty or repeated value.

    Examples:
        >>> parse_vary("estimator.solver=lsq,odr")
        Vary(key='estimator.solver', values=('lsq', 'odr'))
        >>> parse_vary("faults.dropout_sensors=[],[0,1]").values
        ([], [0, 1])
    """
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(
            f"--vary expects KEY=V1,V2,... (e.g. radar.sigma_velocity=0.1,1), got {text!r}"
        )
    items = [item.strip() for item in _split_top_level(rest)]
    if not rest.strip() or any(not item for item in items):
        raise ValueError(f"--vary {key}: expected comma-separated values, got {rest!r}")
    values = tuple(_parse_value(item) for item in items)
    shown = [json.dumps(v, sort_keys=True) for v in values]
    if len(set(shown)) != len(shown):
        raise ValueError(f"--vary {key}: a value is repeated in {rest!r}")
    return Vary(key, values)


def _settings_class(section: str) -> Any:
    if section == "radar":
        from radar_ego_env.radar import RadarConfig

        return RadarConfig
    if section == "faults":
        from radar_ego_env.radar.faults import FaultSettings

        return FaultSettings
    if section == "estimator":
        from radar_ego_env.estimation.settings import EstimatorSettings

        return EstimatorSettings
    from radar_ego_env.wrappers.settings import EgoMotionSettings

    return EgoMotionSettings


def _check_prefix(key: str) -> None:
    section, _, rest = key.partition(".")
    if section not in SECTIONS or not rest:
        raise ValueError(
            f"unknown --vary key {key!r}: it must start with one of "
            f"{', '.join(s + '.' for s in SECTIONS)} followed by a setting"
        )


def _unknown(key: str, part: str, section: str, valid: Sequence[str]) -> str:
    import difflib

    close = difflib.get_close_matches(part, list(valid), n=1)
    hint = f"did you mean {section}.{close[0]}? " if close else ""
    return f"unknown --vary key {key!r}; {hint}valid {section} keys: {', '.join(valid)}"


def validate_key(key: str, env_id: str) -> None:
    """Check a dotted ``--vary`` key against the settings it names.

    Raises:
        ValueError: one line naming the bad part and the valid keys.
    """
    _check_prefix(key)
    section, _, rest = key.partition(".")
    parts = rest.split(".")
    if section == "config":
        from radar_ego_env.evaluation.runtime.preflight import base_default_config

        defaults = base_default_config(env_id)
        if defaults and parts[0] not in defaults:
            raise ValueError(_unknown(key, parts[0], "config", sorted(defaults)))
        if len(parts) > 1 and defaults and not isinstance(defaults[parts[0]], Mapping):
            raise ValueError(f"unknown --vary key {key!r}: config {parts[0]!r} has no sub-keys")
        return
    from radar_ego_env.settings import Settings

    cls, path = _settings_class(section), section
    for i, part in enumerate(parts):
        if part not in cls.keys():
            raise ValueError(_unknown(key, part, path, cls.keys()))
        if i < len(parts) - 1:
            default = getattr(cls(), part)
            if not isinstance(default, Settings):
                raise ValueError(f"unknown --vary key {key!r}: {path}.{part} has no sub-keys")
            cls, path = type(default), f"{path}.{part}"


def _set_dotted(target: dict[str, Any], parts: Sequence[str], value: Any) -> None:
    for part in parts[:-1]:
        inner = target.get(part)
        target[part] = dict(inner) if isinstance(inner, Mapping) else {}
        target = target[part]
    target[parts[-1]] = copy.deepcopy(value)


@dataclass(frozen=True)
class SweepPoint:
    """One point of the grid: ``values`` (dotted key -> value) and the settings it runs."""

    index: int
    values: dict[str, Any]
    settings: RunSettings

    @property
    def label(self) -> str:
        """``key=value, ...`` for messages."""
        return ", ".join(f"{k}={json.dumps(v)}" for k, v in self.values.items())

    def settings_dict(self) -> dict[str, Any]:
        """The JSON form of :attr:`settings` (compared on resume)."""
        return to_jsonable(asdict(self.settings))


def sweep_points(base: RunSettings, varies: Sequence[Vary]) -> list[SweepPoint]:
    """Every point of the grid (cartesian product, the first ``--vary`` varying slowest)."""
    if not varies:
        raise ValueError("a sweep needs at least one --vary KEY=V1,V2,...")
    keys = [v.key for v in varies]
    for key in keys:
        _check_prefix(key)
    if len(set(keys)) != len(keys):
        raise ValueError(f"--vary: a key is given twice ({', '.join(keys)})")
    points = []
    for index, combination in enumerate(itertools.product(*(v.values for v in varies))):
        sections: dict[str, dict[str, Any]] = {}
        for vary, value in zip(varies, combination, strict=True):
            if vary.section not in sections:
                sections[vary.section] = dict(getattr(base, vary.section) or {})
            _set_dotted(sections[vary.section], vary.key.split(".")[1:], value)
        settings = replace(base, **sections)
        values = {vary.key: value for vary, value in zip(varies, combination, strict=True)}
        points.append(SweepPoint(index, values, settings))
    return points


def validate_points(points: Sequence[SweepPoint], varies: Sequence[Vary]) -> str:
    """Check every key and every point's settings before any episode.

    Returns:
        The RadarEgo env id.

    Raises:
        ValueError: an unknown key (naming the valid keys), or the settings' own
            ``ValueError`` for a bad value, prefixed by the point (``--vary ...``).
    """
    from radar_ego_env.evaluation.loop.rollout import validate_env_id
    from radar_ego_env.evaluation.runtime.preflight import check_env, validate_config

    env_id = validate_env_id(points[0].settings.env_id)
    for vary in varies:
        validate_key(vary.key, env_id)
    for point in points:
        s = point.settings
        try:
            for section in SECTIONS[1:]:
                value = getattr(s, section)
                if value is not None:
                    _settings_class(section).from_dict(value)
            validate_config(env_id, s.config)
            kwargs = {n: getattr(s, n) for n in SECTIONS[1:] if getattr(s, n) is not None}
            check_env(env_id, s.config, kwargs)
        except ValueError as err:
            raise ValueError(f"--vary {point.label}: {err}") from None
    return env_id
