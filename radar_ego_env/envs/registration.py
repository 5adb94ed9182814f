"""Registration of the ``RadarEgo/<base id>`` environments with gymnasium.

Every single-agent scenario the *installed* highway-env registers is registered as
``RadarEgo/<base id>``: the base env, built with all the keyword arguments the caller
passes (``config=...``, ``render_mode=...``), wrapped in
:class:`~radar_ego_env.wrappers.RadarSensor` and
:class:`~radar_ego_env.wrappers.EgoMotionObservation`.

How the list is built (:func:`discover_base_env_ids`), from gymnasium's registry, with no
list of names:

* highway-env's ids are the registry entries whose entry point lives in the
  ``highway_env`` package;
* of each id family (same name, different ``-vN``) only the newest version is kept
  (gymnasium calls the older ones "out of date");
* multi-agent scenarios are told apart by what the env is: a spec that adds
  highway-env's ``MultiAgentWrapper``, or a config (the class's ``default_config()``
  updated with the spec's ``config``) with a ``MultiAgentObservation``, a
  ``MultiAgentAction`` or more than one ``controlled_vehicles``
  (:func:`discover_multi_agent_ids`). They are registered too, with radars on every
  controlled vehicle (:class:`~radar_ego_env.wrappers.MultiAgentRadarSensor`,
  :class:`~radar_ego_env.wrappers.MultiAgentEgoMotionObservation`) and the spec's own
  additional wrappers (highway-env's ``MultiAgentWrapper``: per-agent rewards) on top;
  :func:`base_env_ids` lists the single-agent ones, :func:`multi_agent_env_ids` these;
* any env whose observation is a ``MultiAgentObservation`` (a single-agent id given
  ``config={"controlled_vehicles": N, "observation": {"type": "MultiAgentObservation",
  ...}, "action": {"type": "MultiAgentAction", ...}}``, as highway-env accepts it) gets
  the multi-agent wrappers;
* ``max_episode_steps`` is the base spec's.

A new upstream scenario thus gets its ``RadarEgo/`` id without a code change. One whose
base needs an optional highway-env extra (1.12.2's ``random-road-v0`` needs
``highway-env[random-road]``) is registered too; ``gym.make`` then fails with a one-line
:class:`gymnasium.error.DependencyNotInstalled` naming the extra to install.

Cost: gymnasium 1.x does not run the plugin entry point highway-env declares
(``gymnasium.envs.__root__``), so highway-env's ids are in the registry only once
``highway_env`` is imported (about 0.6 s: it loads ``matplotlib.pyplot`` and ``pandas``).
Discovery therefore imports highway-env once, and its result is cached on disk, keyed by the
installed highway-env and gymnasium (:mod:`radar_ego_env.envs._discovery_cache`): later
imports of ``radar_ego_env`` register from the cache without loading highway-env, which
is imported when an env is made. ``register_envs()`` always discovers again.
Registration is idempotent,
so spawned vector-env workers and the ``"radar_ego_env:RadarEgo/highway-v0"`` form work.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
import re
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec, load_env_creator

from radar_ego_env.envs._discovery_cache import load_cached_ids, store_cached_ids

__all__ = [
    "ENV_NAMESPACE",
    "base_env_ids",
    "discover_base_env_ids",
    "discover_multi_agent_ids",
    "make_radar_ego_env",
    "multi_agent_env_ids",
    "radar_ego_id",
    "register_envs",
]

ENV_NAMESPACE = "RadarEgo"

_BASE_PACKAGE = "highway_env"
_BASE_DISTRIBUTION = "highway-env"
_ENTRY_POINT = "radar_ego_env.envs.registration:make_radar_ego_env"

#: ``{base id: max_episode_steps}`` found by the last :func:`register_envs`.
_registered: dict[str, int | None] = {}
#: ``{base id: max_episode_steps}`` of the multi-agent ids found by the last :func:`register_envs`.
_registered_multi_agent: dict[str, int | None] = {}


def _is_base_spec(spec: EnvSpec) -> bool:
    """Whether ``spec`` is one of highway-env's (its entry point lives in ``highway_env``)."""
    entry = spec.entry_point
    module = entry.split(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
    return module == _BASE_PACKAGE or module.startswith(_BASE_PACKAGE + ".")


def _is_multi_agent(spec: EnvSpec) -> bool:
    """Whether the env of ``spec`` controls more than one vehicle (see the module docstring)."""
    from highway_env.envs.common.abstract import MultiAgentWrapper

    for wrapper in spec.additional_wrappers:
        wrapper_class = load_env_creator(wrapper.entry_point)
        if isinstance(wrapper_class, type) and issubclass(wrapper_class, MultiAgentWrapper):
            return True
    creator = load_env_creator(spec.entry_point)
    default_config = getattr(creator, "default_config", None)
    if not callable(default_config):
        return False
    config = {**default_config(), **(spec.kwargs.get("config") or {})}
    observation = (config.get("observation") or {}).get("type")
    action = (config.get("action") or {}).get("type")
    controlled = config.get("controlled_vehicles") or 1
    return (
        observation == "MultiAgentObservation"
        or action == "MultiAgentAction"
        or int(controlled) > 1
    )


def _newest_base_specs() -> list[EnvSpec]:
    """highway-env's specs in gymnasium's registry now, newest of each family, by id."""
    importlib.import_module(_BASE_PACKAGE)
    newest: dict[tuple[str | None, str], EnvSpec] = {}
    for spec in gym.envs.registration.registry.values():
        if not _is_base_spec(spec):
            continue
        family = (spec.namespace, spec.name)
        current = newest.get(family)
        if current is None or (spec.version or 0) > (current.version or 0):
            newest[family] = spec
    return sorted(newest.values(), key=lambda s: s.id)


def discover_base_env_ids() -> dict[str, int | None]:
    """The single-agent highway-env ids in gymnasium's registry now, newest of each family.

    Returns:
        ``{base id: max_episode_steps}`` (the base spec's; ``None`` when the base env
        truncates by itself), sorted by id. Imports highway-env (it registers its ids then).

    Examples:
        >>> ids = discover_base_env_ids()
        >>> "highway-fast-v0" in ids and "intersection-multi-agent-v1" not in ids
        True
        >>> ids["lane-keeping-v0"] == gym.spec("lane-keeping-v0").max_episode_steps
        True
    """
    return {
        spec.id: spec.max_episode_steps
        for spec in _newest_base_specs()
        if not _is_multi_agent(spec)
    }


def discover_multi_agent_ids() -> dict[str, int | None]:
    """The multi-agent highway-env ids in gymnasium's registry now, newest of each family.

    Examples:
        >>> "intersection-multi-agent-v2" in discover_multi_agent_ids()
        True
    """
    specs = _newest_base_specs()
    return {spec.id: spec.max_episode_steps for spec in specs if _is_multi_agent(spec)}


def base_env_ids() -> dict[str, int | None]:
    """``{base id: max_episode_steps}`` of the ``RadarEgo/<base id>`` ids registered.

    The result of the last :func:`register_envs` (which ``import radar_ego_env`` runs),
    so it matches ``gymnasium``'s registry; a copy.

    Examples:
        >>> import radar_ego_env
        >>> all(radar_ego_id(base_id) in gym.registry for base_id in base_env_ids())
        True
    """
    if not _registered:
        register_envs()
    return dict(_registered)


def multi_agent_env_ids() -> dict[str, int | None]:
    """``{base id: max_episode_steps}`` of the multi-agent ``RadarEgo/<base id>`` ids
    registered (radars on every controlled vehicle); a copy.

    Examples:
        >>> import radar_ego_env
        >>> "intersection-multi-agent-v2" in multi_agent_env_ids()
        True
    """
    if not _registered:
        register_envs()
    return dict(_registered_multi_agent)


def radar_ego_id(base_id: str) -> str:
    """Return the registered id ``RadarEgo/<base_id>`` for a highway-env id."""
    return f"{ENV_NAMESPACE}/{base_id}"


def make_radar_ego_env(
    base_id: str,
    radar: dict[str, Any] | None = None,
    estimator: dict[str, Any] | None = None,
    ego_motion: dict[str, Any] | None = None,
    faults: dict[str, Any] | None = None,
    radar_seed: int | None = None,
    per_agent_rewards: bool = True,
    **base_kwargs: Any,
) -> gym.Env:
    """Build a highway-env env with radars and the radar ego-motion observation.

    This is the entry point of every ``RadarEgo/<base id>``. All ``base_kwargs``
    (``config=...``, ``render_mode=...``) go to the base env unchanged.

    Args:
        base_id: highway-env id, e.g. ``"highway-fast-v0"``.
        radar: sensor model settings, see :meth:`radar_ego_env.radar.RadarConfig.default_config`.
        estimator: estimator settings (``dof``, ``solver``, ``sigma_azimuth`` rad,
            ``sigma_velocity`` m/s, ...), see
            :meth:`radar_ego_env.wrappers.EgoMotionObservation.default_estimator_config`.
        ego_motion: observation settings (``mode``, ``extra_features``, ...), see
            :meth:`radar_ego_env.wrappers.EgoMotionObservation.default_ego_motion_config`.
        faults: fault injection, see :meth:`radar_ego_env.wrappers.RadarSensor.default_faults`.
        radar_seed: seed of the radar noise when the env is reset without a seed.
        per_agent_rewards: multi-agent ids: keep the base spec's additional wrappers
            (highway-env's ``MultiAgentWrapper``: ``step`` returns a tuple of per-agent
            rewards and terminations). ``False`` leaves them out: ``step`` returns the
            env's own float reward and bool ``terminated`` (highway-env's cooperative
            form, as its ``intersection-multi-agent-v0``; per-agent values in
            ``info["agents_rewards"]`` / ``info["agents_terminated"]``), which
            gymnasium's vector envs can stack. No effect on an env without such wrappers.
        **base_kwargs: passed to ``gymnasium.make(base_id, ...)``.

    With a multi-agent base (its observation a ``MultiAgentObservation``), ``radar``,
    ``faults``, ``estimator`` and ``ego_motion`` may also be lists of one dict per
    controlled vehicle.

    Returns:
        The wrapped env (``EgoMotionObservation(RadarSensor(base env))``; multi-agent:
        ``MultiAgentEgoMotionObservation(MultiAgentRadarSensor(base env))`` inside the base
        spec's additional wrappers, e.g. highway-env's ``MultiAgentWrapper``).

    Raises:
        ValueError: unknown base id or invalid settings.
        gymnasium.error.DependencyNotInstalled: the base env needs an optional dependency
            that is not installed; the one-line message names the highway-env extra.

    Examples:
        >>> import gymnasium as gym
        >>> import radar_ego_env
        >>> env = gym.make("RadarEgo/highway-fast-v0", config={"vehicles_count": 5})
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape == env.observation_space.shape
        True
        >>> sorted(info["ego_motion"])[:4]
        ['covariance', 'cycles', 'estimate', 'held']
    """
    known = {**base_env_ids(), **multi_agent_env_ids()}
    if base_id not in known:
        raise ValueError(f"unknown base id {base_id!r}; RadarEgo wraps {sorted(known)}")
    from radar_ego_env.highway.multi_agent import is_multi_agent
    from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor

    importlib.import_module(_BASE_PACKAGE)  # registers the base ids (the cache does not)
    try:
        base = _make_base(base_id, base_kwargs)
    except (gym.error.DependencyNotInstalled, ModuleNotFoundError) as err:
        raise gym.error.DependencyNotInstalled(_missing_extra_message(base_id, err)) from None
    # gym.make adds TimeLimit/OrderEnforcing/PassiveEnvChecker to the base; our own
    # registration adds them again on the outside, so build from the bare env here.
    if is_multi_agent(base):
        env = _multi_agent(base, radar, estimator, ego_motion, faults, radar_seed)
        if not per_agent_rewards:
            return env
        for wrapper in gym.spec(base_id).additional_wrappers:  # highway-env's, on top
            env = load_env_creator(wrapper.entry_point)(env, **(wrapper.kwargs or {}))
        return env
    env = RadarSensor(base.unwrapped, radar=radar, faults=faults, seed=radar_seed)
    return EgoMotionObservation(env, estimator=estimator, ego_motion=ego_motion)


def _multi_agent(
    base: gym.Env,
    radar: Any,
    estimator: Any,
    ego_motion: Any,
    faults: Any,
    radar_seed: int | None,
) -> gym.Env:
    """Radars and an estimate on every controlled vehicle (the base spec's own additional
    wrappers go on top: :func:`make_radar_ego_env`)."""
    from radar_ego_env.wrappers import MultiAgentEgoMotionObservation, MultiAgentRadarSensor

    env: gym.Env = MultiAgentRadarSensor(
        base.unwrapped, radar=radar, faults=faults, seed=radar_seed
    )
    return MultiAgentEgoMotionObservation(env, estimator=estimator, ego_motion=ego_motion)


def _make_base(base_id: str, base_kwargs: dict[str, Any]) -> gym.Env:
    """``gym.make(base_id, **base_kwargs)``, for a constructor without ``render_mode`` too.

    Built by :func:`radar_ego_env.highway.make_base_env`, so that merge and roundabout run
    with ``ContinuousAction`` (their rewards assume meta actions; see
    :mod:`radar_ego_env.highway.actions`).
    """
    from radar_ego_env.highway import make_base_env

    render_mode = base_kwargs.get("render_mode")
    if render_mode is None or _accepts_render_mode(base_id):
        return make_base_env(base_id, **base_kwargs)
    # Some constructors (parking-ActionRepeat-v0, parking-parked-v0 in highway-env 1.12)
    # take no render_mode: set it on the env after.
    base = make_base_env(base_id, **{k: v for k, v in base_kwargs.items() if k != "render_mode"})
    base.unwrapped.render_mode = render_mode
    base.unwrapped.config["offscreen_rendering"] = render_mode != "human"
    return base


def _missing_module(err: BaseException) -> str | None:
    """The name of the module whose import failed behind ``err`` (or its causes)."""
    current: BaseException | None = err
    while current is not None:
        if isinstance(current, ModuleNotFoundError) and current.name:
            return current.name.split(".")[0]
        current = current.__cause__ or current.__context__
    return None


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _extra_providing(module: str) -> str | None:
    """The highway-env extra that requires a distribution named like ``module``, if any."""
    try:
        requirements = importlib.metadata.requires(_BASE_DISTRIBUTION) or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for requirement in requirements:
        name = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
        extra = re.search(r"""extra\s*==\s*["']([^"']+)["']""", requirement)
        if name and extra and _normalise(name.group(1)) == _normalise(module):
            return extra.group(1)
    return None


def _missing_extra_message(base_id: str, err: BaseException) -> str:
    """One line: which optional dependency the base env lacks and what to install."""
    module = _missing_module(err)
    extra = _extra_providing(module) if module else None
    if extra is not None:
        return (
            f"{radar_ego_id(base_id)} needs highway-env's optional {extra!r} extra "
            f'(module {module!r} is missing): pip install "{_BASE_DISTRIBUTION}[{extra}]"'
        )
    detail = " ".join(str(err).split())  # upstream's message, on one line
    return f"{radar_ego_id(base_id)}: the base env {base_id} lacks a dependency: {detail}"


def _accepts_render_mode(base_id: str) -> bool:
    """Whether the base env's constructor takes ``render_mode``."""
    creator = load_env_creator(gym.spec(base_id).entry_point)
    parameters = inspect.signature(creator).parameters
    return "render_mode" in parameters or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()
    )


def register_envs(cached: bool = False) -> None:
    """Register ``RadarEgo/<base id>`` for every :func:`discover_base_env_ids` id (idempotent).

    ``import radar_ego_env`` calls it with ``cached=True``: the ids discovered before for
    the installed highway-env and gymnasium are read from an on-disk cache
    (:mod:`radar_ego_env.envs._discovery_cache`), so the import does not load highway-env.
    A call without arguments always discovers (and leaves the cache alone), e.g. after
    registering more highway-env scenarios with gymnasium.
    """
    registry = gym.envs.registration.registry
    discovered = load_cached_ids() if cached else None
    multi_agent = load_cached_ids("multi_agent") if cached else None
    if discovered is None or multi_agent is None:
        discovered = discover_base_env_ids()
        multi_agent = discover_multi_agent_ids()
        if cached:  # only the import's discovery, on the registry as highway-env left it
            store_cached_ids(discovered, multi_agent)
    for base_id, max_steps in {**discovered, **multi_agent}.items():
        env_id = radar_ego_id(base_id)
        if env_id in registry:
            continue
        gym.register(
            id=env_id,
            entry_point=_ENTRY_POINT,
            kwargs={"base_id": base_id},
            max_episode_steps=max_steps,
            disable_env_checker=False,
        )
    _registered.clear()
    _registered.update(discovered)
    _registered_multi_agent.clear()
    _registered_multi_agent.update(multi_agent)
