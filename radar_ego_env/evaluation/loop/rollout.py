"""Run one episode of a policy on the truth or on the radar estimate, and record every cycle.

The *truth* run drives the base highway-env id (``RadarEgo/highway-fast-v0`` ->
``highway-fast-v0``) with the same ``config`` and seed, its observation written by
:class:`~radar_ego_env.wrappers.TrueEgoMotionObservation` (the radar run's writer and
extra features, with the true motion), so the two runs observe the same features.
The *radar* run drives ``RadarEgo/<id>``, whose observation carries the
radar estimate; every radar cycle the env publishes in ``info`` (each radar's own cycles
with the default timing, one of all radars per sub-step with ``"substep"``) is recorded
as one row of an :class:`EpisodeRecord`. Both runs are wrapped in
:class:`~radar_ego_env.wrappers.ControlProbe`; its ``info["control"]`` of every step gives
the episode's control metrics (:mod:`~radar_ego_env.evaluation.metrics.control`). Like
gymnasium's ``RecordEpisodeStatistics``, the recording reads ``info`` only.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.agents.policies import make_policy
from radar_ego_env.evaluation.metrics.estimation import label_confusion

__all__ = [
    "EpisodeRecord",
    "RunSettings",
    "base_env_id",
    "check_conditions",
    "control_metrics_of",
    "cycles_from_info",
    "episode_seeds",
    "is_multi_agent_run",
    "make_env",
    "run_episode",
    "validate_env_id",
]

FloatArray = NDArray[np.float64]

RADAR_PREFIX = "RadarEgo/"
POLICY_KEYS: tuple[str, ...] = ("lateral_reference", "lane_change_active")
"""Per-step attributes of a policy recorded beside ``info["control"]`` (the pilot's
lateral reference, m from the starting lane centre, and whether a lane change is on)."""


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
        policy: ``"idle"``, ``"random"``, ``"controller"``, ``"pilot"``,
            ``"lane-keeping"`` or a path to ``model.zip`` (``evaluate`` configures the env
            for ``pilot``:
            :func:`~radar_ego_env.evaluation.agents.policy_setup.configure_for_policy`).
        config: highway-env ``config`` dict, the same for the truth and radar runs.
        radar: ``radar=`` settings of the RadarEgo env (None: defaults).
        estimator: ``estimator=`` settings (None: defaults).
        ego_motion: ``ego_motion=`` settings (None: defaults).
        faults: ``faults=`` fault injection of the radars (None: none).
        max_steps: optional cap on policy steps per episode.
        conditions: driving-condition presets applied in every arm
            (:mod:`~radar_ego_env.evaluation.conditions`: ``"lane-dropout"``,
            ``"low-friction"``, ``"curves"``); empty: none.
        target_speed: m/s the ``pilot`` or the meta-action ``controller`` holds (None:
            the policy's default, 20 m/s for the pilot, 10 m/s for the pilot on the
            racetracks, 25 m/s for the controller;
            :func:`~radar_ego_env.evaluation.agents.policies.make_policy`).
    """

    env_id: str
    policy: str = "controller"
    config: dict[str, Any] | None = None
    radar: dict[str, Any] | None = None
    estimator: dict[str, Any] | None = None
    ego_motion: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    max_steps: int | None = None
    conditions: tuple[str, ...] = ()
    target_speed: float | None = None


ARMS: tuple[str, ...] = ("truth", "radar", "blind")
"""The arms an episode can be driven in: on the truth, on the radar estimate, and blind
(the same policy on its own model, :mod:`~radar_ego_env.evaluation.agents.blind`)."""


def is_multi_agent_run(settings: RunSettings) -> bool:
    """Whether ``settings`` make a multi-agent env (a multi-agent id, or a config with a
    ``MultiAgentObservation``): one record per controlled vehicle
    (:mod:`~radar_ego_env.evaluation.loop.multi_agent`)."""
    from radar_ego_env.envs import multi_agent_env_ids

    observation = (settings.config or {}).get("observation") or {}
    if "type" in observation:
        return observation["type"] == "MultiAgentObservation"
    return base_env_id(settings.env_id) in multi_agent_env_ids()


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Deterministic, independent per-episode seeds derived from one master ``seed``."""
    if episodes <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    children = np.random.SeedSequence(int(seed)).spawn(int(episodes))
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def make_env(settings: RunSettings, mode: str, render_mode: str | None = None) -> gym.Env:
    """Build the env of one run: ``mode="truth"`` (and ``"blind"``) the base id, ``"radar"``
    the RadarEgo id; wrapped in :class:`~radar_ego_env.evaluation.conditions.
    DrivingConditions` when ``settings.conditions`` names presets."""
    import radar_ego_env  # noqa: F401  (registers the RadarEgo ids)
    from radar_ego_env import highway
    from radar_ego_env.wrappers import ControlProbe, TrueEgoMotionObservation

    highway.register_base_ids()
    kwargs: dict[str, Any] = {}
    if settings.config is not None:
        kwargs["config"] = dict(settings.config)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    if mode in ("truth", "blind"):  # blind: the truth env, the policy on its own model
        base = highway.make_base_env(base_env_id(settings.env_id), **kwargs)  # gym.make
        env = ControlProbe(TrueEgoMotionObservation(base, ego_motion=settings.ego_motion))
    elif mode == "radar":
        for name in ("radar", "estimator", "ego_motion", "faults"):
            value = getattr(settings, name)
            if value is not None:  # a dict, or a list of one per controlled vehicle
                kwargs[name] = dict(value) if isinstance(value, Mapping) else list(value)
        env = ControlProbe(gym.make(radar_env_id(settings.env_id), **kwargs))
    else:
        raise ValueError(f"mode must be one of {', '.join(ARMS)}, got {mode!r}")
    if settings.conditions:
        from radar_ego_env.evaluation.conditions import DrivingConditions

        env = DrivingConditions(env, settings.conditions)
    return env


def check_conditions(settings: RunSettings) -> None:
    """Build the truth env of ``settings`` with its driving conditions and reset it, so
    that a condition the env cannot take fails before any work, with one line.

    Raises:
        ValueError: an unknown preset, or what the conditions need (e.g. curved lanes).
    """
    if not settings.conditions:
        return
    from radar_ego_env.evaluation.conditions import parse_conditions

    parse_conditions(settings.conditions)
    env = make_env(settings, "truth")
    try:
        env.reset(seed=0)
    finally:
        env.close()


def cycles_from_info(info: dict[str, Any]) -> list[dict[str, Any]]:
    """Per-cycle records ``{time, estimate, truth, covariance, valid, stationary, label, pose,
    true_pose, seconds}`` of one step, oldest first, read from ``info`` only.

    Reads ``info["ego_motion"]["cycles"]`` (an :class:`~radar_ego_env.wrappers.info.
    EgoMotionStep`) and ``info["radar"]["truth"]`` (labels, true poses): one record per
    radar cycle of the step (one at reset). ``seconds`` is the estimator's time per
    cycle. Without those entries (a plain env) the list is empty.
    """
    motion = info.get("ego_motion")
    radar = info.get("radar")
    if not isinstance(motion, Mapping) or not isinstance(radar, Mapping):
        return []
    step = motion.get("cycles")
    truths = radar.get("truth")
    if step is None or truths is None or len(step) != len(truths):
        return []
    seconds = float(step.estimator_seconds) / max(len(step), 1)
    return [
        {
            "time": float(step.time[b]),
            "estimate": np.asarray(step.estimate[b], dtype=float),
            "truth": np.asarray(step.truth[b], dtype=float),
            "covariance": np.asarray(step.covariance[b], dtype=float),
            "valid": bool(step.valid[b]),
            "stationary": np.asarray(step.stationary[b], dtype=bool),
            "label": np.asarray(truths[b].label),
            "pose": np.asarray(step.pose[b], dtype=float),
            "true_pose": np.asarray(truths[b].pose, dtype=float),
            "seconds": seconds,
        }
        for b in range(len(step))
    ]


@dataclass
class EpisodeRecord:
    """One episode of one run.

    Attributes:
        seed: the episode seed (same for the truth and radar runs).
        mode: ``"truth"``, ``"radar"`` or ``"blind"``.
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
        pose: ``(C, 3)`` the wrapper's dead-reckoned body-centre pose after each cycle, ISO
            world ``(x m, y m, yaw rad)``: what the policy observes in odometry mode.
        true_pose: ``(C, 3)`` the true body-centre pose at each cycle, ISO world.
        ego_mode: the ``ego_motion`` mode of the radar run (``"velocity"``/``"odometry"``).
        ended_offroad: the env ended the episode with the ego off the road (a scenario that
            terminates there, e.g. racetrack's ``terminate_off_road``): it left the road
            for good, however short the off-road time recorded before the end.
        control: the episode's control metrics (:data:`~radar_ego_env.evaluation.
            control_metrics.CONTROL_METRICS`), from ``info["control"]`` of every step.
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
    pose: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    true_pose: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    ego_mode: str = ""
    ended_offroad: bool = False
    control: dict[str, float] = field(default_factory=dict)

    @property
    def cycles(self) -> int:
        """Number of radar cycles recorded."""
        return int(self.time.shape[0])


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
        mode: ``"truth"`` (base env), ``"radar"`` (RadarEgo env, every cycle recorded) or
            ``"blind"`` (base env, the policy on its own model).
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
    if mode == "blind":
        from radar_ego_env.evaluation.agents.blind import blind_policy

        policy = blind_policy(settings.policy, target_speed=settings.target_speed)
    else:
        policy = make_policy(settings.policy, target_speed=settings.target_speed)
    record = EpisodeRecord(seed=int(seed), mode=mode)
    rows: list[dict[str, Any]] = []
    speeds: list[float] = []
    control: dict[str, list[float]] = {}
    start = time.perf_counter()
    try:
        observation, info = env.reset(seed=int(seed))
        policy.reset(env, int(seed))
        if mode == "radar":
            rows.extend(cycles_from_info(info))
            record.ego_mode = str(info.get("ego_motion", {}).get("mode", ""))
        if frame_callback is not None:
            frame_callback(env, info)
        done = False
        while not done:
            action = policy.act(observation)
            observation, reward, terminated, truncated, info = env.step(action)
            record.episode_return += float(reward)
            record.steps += 1
            record.collided = record.collided or bool(info.get("crashed", False))
            speeds.append(_speed(env, info))
            for key, value in (info.get("control") or {}).items():
                control.setdefault(key, []).append(float(value))
            for key in POLICY_KEYS:  # what the policy aimed at (the lane-change reference)
                if hasattr(policy, key):
                    control.setdefault(key, []).append(float(getattr(policy, key)))
            if mode == "radar":
                rows.extend(cycles_from_info(info))
            if frame_callback is not None:
                frame_callback(env, info)
            done = terminated or truncated
            if terminated and not truncated:  # the env ended it: off the road for good?
                on_road = (info.get("control") or {}).get("on_road", 1.0)
                record.ended_offroad = not bool(on_road)
            if settings.max_steps is not None and record.steps >= settings.max_steps:
                done = True
        record.control = control_metrics_of(env, policy, control)
    finally:
        env.close()
    record.seconds = time.perf_counter() - start
    record.mean_speed = float(np.mean(speeds)) if speeds else float("nan")
    if rows:
        _fill_cycles(record, rows)
    return record


def control_metrics_of(env: Any, policy: Any, steps: dict[str, list[float]]) -> dict:
    """The episode's control metrics from its per-step ``info["control"]`` values (``env``
    for its policy frequency, ``policy`` for its options)."""
    from radar_ego_env import highway
    from radar_ego_env.evaluation.metrics.control import control_metrics, metric_options

    _, policy_frequency = highway.frequencies(env)
    return control_metrics(steps, **metric_options(policy, policy_frequency))


def _speed(env: gym.Env, info: dict[str, Any]) -> float:
    """The ego's true speed (m/s): highway-env's ``info["speed"]``, else from the adapter."""
    if "speed" in info:
        return float(info["speed"])
    from radar_ego_env import highway

    return highway.ego_speed(env)


def _fill_cycles(record: EpisodeRecord, rows: list[dict[str, Any]]) -> None:
    t = np.array([row["time"] for row in rows], dtype=float)
    # Each cycle's motion is held until the next cycle; the last one for one more period.
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    record.time = t
    record.dt = np.clip(dt, 0.0, None)
    record.estimate = np.stack([row["estimate"] for row in rows])
    record.truth = np.stack([row["truth"] for row in rows])
    record.covariance = np.stack([row["covariance"] for row in rows])
    record.valid = np.array([row["valid"] for row in rows], dtype=bool)
    record.pose = np.stack([row["pose"] for row in rows])
    record.true_pose = np.stack([row["true_pose"] for row in rows])
    confusion = np.zeros((len(rows), 4), dtype=np.int64)
    detections = np.zeros(len(rows), dtype=np.int64)
    for i, row in enumerate(rows):
        detections[i] = row["label"].size
        if row["stationary"].size == row["label"].size:
            c = label_confusion(row["stationary"], row["label"])
            confusion[i] = (c.true_positive, c.false_positive, c.false_negative, c.true_negative)
    record.confusion = confusion
    record.detections = detections
    record.cycle_seconds = np.array([row["seconds"] for row in rows], dtype=float)


def fill_cycles(record: EpisodeRecord, rows: list[dict[str, Any]]) -> None:
    """Fill ``record``'s per-cycle arrays from :func:`cycles_from_info` rows (in order)."""
    if rows:
        _fill_cycles(record, rows)
