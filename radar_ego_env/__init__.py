"""radar-ego-env: Doppler-radar ego-motion estimation in the loop of highway-env simulations.

Importing the package registers the ``RadarEgo/<base id>`` environments with gymnasium
(idempotently), so ``gymnasium.make("RadarEgo/highway-fast-v0")`` works after
``import radar_ego_env`` and ``gymnasium.make("radar_ego_env:RadarEgo/highway-v0")``
works without it.
"""

from __future__ import annotations

__version__ = "0.1.0"


def _register() -> None:
    try:
        import gymnasium  # noqa: F401
    except ModuleNotFoundError:  # the envs layer is optional for pure estimation users
        return
    # Registration imports only gymnasium (highway-env and the radar load when an env is
    # made), so a real ImportError inside the envs layer is raised, not swallowed.
    from radar_ego_env.envs.registration import register_envs

    register_envs()


_register()
