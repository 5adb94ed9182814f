"""Run one episode of a policy on the truth or on the radar estimate, and record every cycle.

The *truth* run drives the base highway-env id (``RadarEgo/highway-fast-v0`` ->
``highway-fast-v0``) with the same ``config`` and seed, so the policy sees the simulator's
own ego features. The *radar* run drives ``RadarEgo/<id>``, whose observation carries the
radar estimate; every radar cycle the env publishes in ``info`` (the per-sub-step ones
too) is recorded as one row of an :class:`EpisodeRecord`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.metrics import label_confusion
from radar_ego_env.evaluation.policies import make_policy

__all__ = [
    "CycleTap",
    "EpisodeRecord",
    "RunSettings",
    "base_env_id",
    "cycles_from_info",
    "episode_seeds",
    "make_env",
    "run_episode",
    "validate_env_id",
]

FloatArray = NDArray[np.float64]

RADAR_PREFIX = "RadarEgo/"


def base_env_id(env_id: str) -> str:
    """The highway-env id under a ``RadarEgo/`` id (``"radar_ego_env:"`` prefix allowed)."""
    name = env_id.split(":", 1)[1] if ":" in env_id else env_id
    return name[len(RADAR_PREFIX) :] if name.startswith(RADAR_PREFIX) else name


def radar_env_id(env_id: str) -> str:
    """The ``RadarEgo/<base id>`` id for a base or RadarEgo id."""
    return RADAR_PREFIX + base_env_id(env_id)


def validate_env_id(env_id: str) -> str:
    """Return the RadarEgo id for ``env_id`` or raise ``ValueError`` if it is not registered.

    Accepts ``"highway-fast-v0"``, ``"RadarEgo/highway-fast-v0"`` and
    ``"radar_ego_env:RadarEgo/highway-fast-v0"``.
    """
    import radar_ego_env  # noqa: F401  (registers the RadarEgo ids)

    full = radar_env_id(env_id)
    if full not in gym.envs.registration.registry:
        known = sorted(
            k[len(RADAR_PREFIX) :]
            for k in gym.envs.registration.registry
            if k.startswith(RADAR_PREFIX)
        )
        hint = f"; known: {', '.join(known)}" if known else ""
        raise ValueError(f"unknown environment id {env_id!r}{hint}")
    return full


@dataclass(frozen=True)
class RunSettings:
    """Everything needed to rebuild an episode in a worker process (picklable).

    Attributes:
        env_id: ``RadarEgo/<base id>`` (a base id is accepted too).
        policy: ``"idle"``, ``"random"``, ``"controller"`` or a path to ``model.zip``.
        config: highway-env ``config`` dict, the same for the truth and radar runs.
        radar: ``radar=`` settings of the RadarEgo env (None: defaults).
        estimator: ``estimator=`` settings (None: defaults).
        ego_motion: ``ego_motion=`` settings (None: defaults).
        faults: ``faults=`` fault injection of the radars (None: none).
        max_steps: optional cap on policy steps per episode.
    """

    env_id: str
    policy: str = "controller"
    config: dict[str, Any] | None = None
    radar: dict[str, Any] | None = None
    estimator: dict[str, Any] | None = None
    ego_motion: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    max_steps: int | None = None


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Deterministic, independent per-episode seeds derived from one master ``seed``."""
    if episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    children = np.random.SeedSequence(int(seed)).spawn(int(episodes))
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def make_env(settings: RunSettings, mode: str, render_mode: str | None = None) -> gym.Env:
    """Build the env of one run: ``mode="truth"`` the base id, ``"radar"`` the RadarEgo id."""
    import highway_env  # noqa: F401  (registers the base ids)

    import radar_ego_env  # noqa: F401  (registers the RadarEgo ids)

    kwargs: dict[str, Any] = {}
    if settings.config is not None:
        kwargs["config"] = dict(settings.config)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    if mode == "truth":
        return gym.make(base_env_id(settings.env_id), **kwargs)
    if mode != "radar":
        raise ValueError(f"mode must be 'truth' or 'radar', got {mode!r}")
    for name in ("radar", "estimator", "ego_motion", "faults"):
        value = getattr(settings, name)
        if value is not None:
            kwargs[name] = dict(value)
    return gym.make(radar_env_id(settings.env_id), **kwargs)


def _cycle_list(block: Any) -> list[dict[str, Any]]:
    """Split an info block into per-cycle dicts (it may hold a list of sub-step cycles)."""
    if not isinstance(block, Mapping):
        return []
    for key in ("cycles", "substeps", "sub_steps", "history"):
        cycles = block.get(key)
        if isinstance(cycles, list | tuple) and cycles and isinstance(cycles[0], Mapping):
            return [dict(c) for c in cycles]
    return [dict(block)]


def cycles_from_info(info: dict[str, Any]) -> list[dict[str, Any]]:
    """Per-cycle records ``{time, estimate, truth, covariance, valid, stationary, label}``.

    Reads ``info["ego_motion"]`` (estimate / truth ``(3,)``, covariance ``(3, 3)``, valid)
    and ``info["radar"]`` (label, and the estimator's stationary mask either there or in
    ``info["ego_motion"]``). When the env publishes one entry per simulation sub-step
    (lists under ``cycles``), every one is returned, oldest first.
    """
    motions = _cycle_list(info.get("ego_motion"))
    radars = _cycle_list(info.get("radar"))
    if len(radars) != len(motions):
        # Pair each motion cycle with its own radar cycle if counts match; else only the last.
        radars = [radars[-1]] * len(motions) if radars else [{}] * len(motions)
        if len(motions) > 1:
            motions, radars = motions[-1:], radars[-1:]
    records = []
    for motion, radar in zip(motions, radars, strict=True):
        if "estimate" not in motion or "truth" not in motion:
            continue
        stationary = motion.get("stationary", radar.get("stationary"))
        label = radar.get("label")
        records.append(
            {
                "time": motion.get("time", radar.get("time")),
                "estimate": np.asarray(motion["estimate"], dtype=float).reshape(3),
                "truth": np.asarray(motion["truth"], dtype=float).reshape(3),
                "covariance": np.asarray(
                    motion.get("covariance", np.full((3, 3), np.nan)), dtype=float
                ).reshape(3, 3),
                "valid": bool(motion.get("valid", True)),
                "stationary": None if stationary is None else np.asarray(stationary, dtype=bool),
                "label": None if label is None else np.asarray(label),
            }
        )
    return records


@dataclass
class EpisodeRecord:
    """One episode of one run.

    Attributes:
        seed: the episode seed (same for the truth and radar runs).
        mode: ``"truth"`` or ``"radar"``.
        episode_return: sum of rewards.
        collided: whether the ego crashed.
        mean_speed: mean true ego speed over policy steps, m/s.
        steps: policy steps taken.
        seconds: wall time of the episode, s.
        time: ``(C,)`` simulated time of each radar cycle, s (radar run only).
        dt: ``(C,)`` duration each cycle's motion is held for dead reckoning, s.
        estimate, truth: ``(C, 3)`` (yaw_rate rad/s, vx m/s, vy m/s).
        covariance: ``(C, 3, 3)`` reported covariance.
        valid: ``(C,)`` estimator success flags.
        confusion: ``(C, 4)`` TP, FP, FN, TN of the stationary mask against labels.
        detections: ``(C,)`` number of detections.
        cycle_seconds: ``(C,)`` estimator wall time per radar cycle, s (nan if unknown).
    """

    seed: int
    mode: str
    episode_return: float = 0.0
    collided: bool = False
    mean_speed: float = float("nan")
    steps: int = 0
    seconds: float = 0.0
    time: FloatArray = field(default_factory=lambda: np.zeros(0))
    dt: FloatArray = field(default_factory=lambda: np.zeros(0))
    estimate: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    truth: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    covariance: FloatArray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    valid: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    confusion: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int64))
    detections: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cycle_seconds: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def cycles(self) -> int:
        """Number of radar cycles recorded."""
        return int(self.time.shape[0])


def _frequencies(env: gym.Env) -> tuple[float, float]:
    config = getattr(env.unwrapped, "config", {}) or {}
    return float(config.get("simulation_frequency", 15)), float(config.get("policy_frequency", 1))


class _RecordingEstimator:
    """Transparent proxy of an estimator that keeps its last batch result and its run time."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last: Any = None
        self.seconds = 0.0

    def estimate_batch(self, *args: Any, **kwargs: Any) -> Any:
        tic = time.perf_counter()
        result = self.inner.estimate_batch(*args, **kwargs)
        self.seconds = time.perf_counter() - tic
        self.last = result
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class CycleTap:
    """Reads every radar cycle of a step (the sub-step ones too) from a RadarEgo env.

    ``info`` carries only the latest cycle. The ``RadarSensor`` wrapper keeps all cycles
    of the last step in ``step_cycles`` (detections, labels, true motion) and the
    ``EgoMotionObservation`` wrapper estimates them in one ``estimate_batch`` call; the
    tap keeps that batch result through a transparent proxy of the wrapper's estimator
    (re-installed after every reset, which may rebuild the estimator). If the wrappers are
    not found, :meth:`step_rows` falls back to the latest cycle from ``info``.
    """

    def __init__(self, env: gym.Env) -> None:
        self.observation_wrapper = None
        self.radar_sensor = None
        current: Any = env
        while isinstance(current, gym.Wrapper):
            if hasattr(current, "radar_sensor") and hasattr(current, "estimator"):
                self.observation_wrapper = current
            if hasattr(current, "step_cycles") and self.radar_sensor is None:
                self.radar_sensor = current
            current = current.env
        self._proxy: _RecordingEstimator | None = None

    def install(self) -> None:
        """Wrap the current estimator of the env (call after each reset)."""
        wrapper = self.observation_wrapper
        if wrapper is None:
            return
        if not isinstance(wrapper.estimator, _RecordingEstimator):
            wrapper.estimator = _RecordingEstimator(wrapper.estimator)
        self._proxy = wrapper.estimator
        self._proxy.last = None

    def step_rows(self, info: dict[str, Any]) -> tuple[list[dict[str, Any]], float]:
        """Per-cycle rows of the last step and the estimator time per cycle (s, or nan)."""
        proxy, sensor = self._proxy, self.radar_sensor
        batch = proxy.last if proxy is not None else None
        cycles = list(getattr(sensor, "step_cycles", []) or [])
        if batch is None or not cycles or len(batch) != len(cycles):
            return cycles_from_info(info), float("nan")
        proxy.last = None
        rows = []
        states = np.asarray(batch.state, dtype=float)
        covariances = np.asarray(batch.covariance, dtype=float)
        valid = np.asarray(batch.valid, dtype=bool)
        for b, cycle in enumerate(cycles):
            n = len(cycle)
            rows.append(
                {
                    "time": None,
                    "estimate": states[b].copy(),
                    "truth": np.asarray(cycle.ego_state, dtype=float).reshape(3).copy(),
                    "covariance": covariances[b].copy(),
                    "valid": bool(valid[b]) and bool(np.all(np.isfinite(states[b]))),
                    "stationary": np.asarray(batch.stationary[b], dtype=bool)[:n].copy(),
                    "label": np.asarray(cycle.label).copy(),
                }
            )
        return rows, proxy.seconds / len(cycles)


def run_episode(
    settings: RunSettings,
    seed: int,
    mode: str,
    frame_callback: Any = None,
    render_mode: str | None = None,
) -> EpisodeRecord:
    """Run one episode and return its record.

    Args:
        settings: env, policy and configuration.
        seed: episode seed, passed to ``env.reset`` and the policy.
        mode: ``"truth"`` (base env) or ``"radar"`` (RadarEgo env, every cycle recorded).
        frame_callback: optional ``f(env, info)`` called after reset and each step
            (the demo uses it to grab frames).
        render_mode: passed to the env (``"rgb_array"`` for frames).

    Returns:
        The :class:`EpisodeRecord`.
    """
    from radar_ego_env.envs.vehicle_classes import guard_for_config

    # highway-env's intersection envs leave IDM parameters on the shared vehicle class for
    # the rest of the process: run the episode under highway-env's pristine values (those
    # of a fresh worker process) and give the caller's back afterwards.
    with guard_for_config(settings.config):
        return _run_episode(settings, seed, mode, frame_callback, render_mode)


def _run_episode(
    settings: RunSettings,
    seed: int,
    mode: str,
    frame_callback: Any,
    render_mode: str | None,
) -> EpisodeRecord:
    env = make_env(settings, mode, render_mode=render_mode)
    policy = make_policy(settings.policy)
    record = EpisodeRecord(seed=int(seed), mode=mode)
    rows: list[dict[str, Any]] = []
    cycle_seconds: list[float] = []
    speeds: list[float] = []
    tap = CycleTap(env) if mode == "radar" else None
    start = time.perf_counter()
    try:
        observation, info = env.reset(seed=int(seed))
        policy.reset(env, int(seed))
        sim_f, policy_f = _frequencies(env)
        if tap is not None:
            tap.install()
            first = cycles_from_info(info)
            rows.extend(first)
            cycle_seconds.extend([np.nan] * len(first))
        if frame_callback is not None:
            frame_callback(env, info)
        done = False
        while not done:
            action = policy.act(observation)
            observation, reward, terminated, truncated, info = env.step(action)
            record.episode_return += float(reward)
            record.steps += 1
            record.collided = record.collided or bool(info.get("crashed", False))
            speeds.append(float(getattr(env.unwrapped.vehicle, "speed", np.nan)))
            if tap is not None:
                new, per_cycle = tap.step_rows(info)
                rows.extend(new)
                cycle_seconds.extend([per_cycle] * len(new))
            if frame_callback is not None:
                frame_callback(env, info)
            done = terminated or truncated
            if settings.max_steps is not None and record.steps >= settings.max_steps:
                done = True
    finally:
        env.close()
    record.seconds = time.perf_counter() - start
    record.mean_speed = float(np.mean(speeds)) if speeds else float("nan")
    if rows:
        _fill_cycles(record, rows, np.asarray(cycle_seconds, dtype=float), sim_f, policy_f)
    return record


def _fill_cycles(
    record: EpisodeRecord,
    rows: list[dict[str, Any]],
    cycle_seconds: FloatArray,
    simulation_frequency: float,
    policy_frequency: float,
) -> None:
    times = [row["time"] for row in rows]
    if all(t is not None for t in times):
        t = np.asarray(times, dtype=float)
    else:
        # One cycle per published entry; a step publishes one per sub-step or one per step.
        # The reset cycle at t = 0, then one cycle per sub-step (or per step).
        per_step = (len(rows) - 1) / max(record.steps, 1)
        period = 1.0 / simulation_frequency if per_step > 1.5 else 1.0 / policy_frequency
        t = np.arange(len(rows)) * period
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    record.time = t
    record.dt = np.clip(dt, 0.0, None)
    record.estimate = np.stack([row["estimate"] for row in rows])
    record.truth = np.stack([row["truth"] for row in rows])
    record.covariance = np.stack([row["covariance"] for row in rows])
    record.valid = np.array([row["valid"] for row in rows], dtype=bool)
    confusion = np.zeros((len(rows), 4), dtype=np.int64)
    detections = np.zeros(len(rows), dtype=np.int64)
    for i, row in enumerate(rows):
        if row["label"] is None:
            continue
        detections[i] = row["label"].size
        if row["stationary"] is not None and row["stationary"].size == row["label"].size:
            c = label_confusion(row["stationary"], row["label"])
            confusion[i] = (c.true_positive, c.false_positive, c.false_negative, c.true_negative)
    record.confusion = confusion
    record.detections = detections
    record.cycle_seconds = cycle_seconds
