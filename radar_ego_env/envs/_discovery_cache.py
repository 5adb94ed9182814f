"""A small on-disk cache of :func:`~radar_ego_env.envs.registration.discover_base_env_ids`.

Discovery must import highway-env (about 0.6 s: it loads ``matplotlib.pyplot`` and
``pandas``), which a user of the estimator alone, or of recorded data, should not pay at
``import radar_ego_env``. The ids only change when the installed highway-env or gymnasium
changes, so the discovered ``{base id: max_episode_steps}`` is kept in a JSON file keyed by
what could change it: both distributions' versions and the size and modification time of
highway-env's ``__init__.py`` (where it registers its scenarios). A stale or unreadable file
is simply discovered again; the cache never decides anything the registry would not.

Location: ``$RADAR_EGO_ENV_CACHE_DIR``, else ``$XDG_CACHE_HOME/radar-ego-env``, else
``~/.cache/radar-ego-env``. ``RADAR_EGO_ENV_NO_CACHE=1`` turns it off (discovery runs at
every import).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["cache_key", "load_cached_ids", "store_cached_ids"]

_FORMAT = 1


def _cache_dir() -> Path:
    explicit = os.environ.get("RADAR_EGO_ENV_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "radar-ego-env"


def cache_key() -> str | None:
    """What the discovered ids depend on, as a short hash; ``None`` if it cannot be known."""
    try:
        spec = importlib.util.find_spec("highway_env")
        origin = spec.origin if spec is not None else None
        if origin is None:
            return None
        stat = os.stat(origin)
        parts = [
            str(_FORMAT),
            importlib.metadata.version("highway-env"),
            importlib.metadata.version("gymnasium"),
            origin,
            str(stat.st_size),
            str(stat.st_mtime_ns),
        ]
    except (OSError, ValueError, ImportError, importlib.metadata.PackageNotFoundError):
        return None
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:16]


def _path(key: str) -> Path:
    return _cache_dir() / f"base-env-ids-{key}.json"


def load_cached_ids(field: str = "ids") -> dict[str, int | None] | None:
    """The cached ``{base id: max_episode_steps}`` for the installed versions, or ``None``.

    ``field="multi_agent"``: the multi-agent ids stored beside them (``None`` for a file
    written without them: discovery runs again).
    """
    if os.environ.get("RADAR_EGO_ENV_NO_CACHE"):
        return None
    key = cache_key()
    if key is None:
        return None
    try:
        data = json.loads(_path(key).read_text())
    except (OSError, ValueError):
        return None
    ids = data.get(field) if isinstance(data, dict) else None
    if not isinstance(ids, dict) or (field == "ids" and not ids):
        return None
    if not all(isinstance(k, str) and (v is None or isinstance(v, int)) for k, v in ids.items()):
        return None
    return dict(ids)


def store_cached_ids(
    ids: dict[str, int | None], multi_agent: dict[str, int | None] | None = None
) -> None:
    """Write ``ids`` (and the ``multi_agent`` ids) for the installed versions (atomically;
    silently skipped if unwritable)."""
    if os.environ.get("RADAR_EGO_ENV_NO_CACHE"):
        return
    key = cache_key()
    if key is None or not ids:
        return
    path = _path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            "w", dir=path.parent, prefix=".tmp-", suffix=".json", delete=False
        ) as handle:
            content: dict[str, Any] = {"ids": ids}
            if multi_agent is not None:
                content["multi_agent"] = multi_agent
            json.dump(content, handle, indent=1, sort_keys=True)
        os.replace(handle.name, path)
    except OSError:
        try:
            os.unlink(handle.name)  # type: ignore[possibly-undefined]
        except (OSError, NameError):
            pass
