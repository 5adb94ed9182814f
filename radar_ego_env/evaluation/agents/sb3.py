"""stable-baselines3 is an optional extra: import it with a message that says how to get it."""

from __future__ import annotations

from types import ModuleType


def import_sb3() -> ModuleType:
    """Return the ``stable_baselines3`` module.

    Raises:
        ValueError: it is not installed (the CLI prints this as a one-line error).
    """
    try:
        import stable_baselines3
    except ModuleNotFoundError as err:
        raise ValueError(
            "stable-baselines3 is not installed; install the train extra: "
            "pip install torch --index-url https://download.pytorch.org/whl/cpu && "
            'pip install -e ".[train]" (in a checkout of radar-ego-env)'
        ) from err
    return stable_baselines3
