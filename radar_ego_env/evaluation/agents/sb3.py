"""stable-baselines3 is an optional extra: import it with a message that says how to get it."""

from __future__ import annotations

from types import ModuleType

NORMALIZATION = "vecnormalize.pkl"
"""The ``VecNormalize`` statistics of a ``normalize`` training run, beside ``model.zip``."""

DROPOUT_FILL = 0.0
"""What a hidden ``lat_off`` / ``ang_off`` (a lane-camera dropout) reads for a learned
policy: a network cannot take NaN, so the training envs fill this and
:class:`~radar_ego_env.evaluation.agents.policies.SB3Policy` maps an evaluation's NaN to it."""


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
