"""One run setup for every command: :func:`prepare_run` checks a run once, before any output.

``radar-ego evaluate``, ``sweep``, ``train``, ``demo`` and ``paper`` describe their run as a
:class:`RunRequest` (env id, policy, env settings, backend, workers, output folder, and
what the command adds: the sweep's ``--vary``, the algorithm of ``train``, ...) and call
:func:`prepare_run`, which checks everything a user can get wrong, in this order, and only
then touches ``--out``:

1. counts, the backend (Ray installed; ``--ray-address`` reachable);
2. the env id, the highway-env ``config`` and the RadarEgo settings (the radar env is
   built once, :func:`~radar_ego_env.evaluation.runtime.preflight.check_env`);
3. the policy (an unknown name, a missing or unloadable ``model.zip``: loaded once), the
   env configured for it (the pilot's ``ContinuousAction`` and body-frame features,
   :func:`~radar_ego_env.evaluation.agents.policy_setup.configure_for_policy`) and one
   step of the truth env with it (a scenario that cannot run the policy, a model trained
   on another observation layout); for ``train`` the algorithm, its hyperparameters and
   that it can act in the env; for ``sweep`` every key and every point of the grid;
4. the output folder: a file, a non-empty folder without ``--overwrite``, a folder that
   holds a *different* run (its stored settings,
   :class:`~radar_ego_env.evaluation.runtime.progress_store.RunStore`) are refused; the
   same run resumes.

The :class:`RunSetup` it returns carries the settings as configured and the checks'
results; the library functions (:func:`~radar_ego_env.evaluation.loop.closed_loop.evaluate`,
``train``, ``run_demo``, ``run_paper_study``) take it and do not check again. Given plain
settings instead, they run the same checks themselves, through the functions
:func:`prepare_run` is made of
(:func:`~radar_ego_env.evaluation.agents.policy_setup.prepare_policy`,
:func:`~radar_ego_env.evaluation.training.train.prepare_training`), without an output
folder.

Example:
    >>> setup = prepare_run(RunRequest("evaluate", "highway-fast-v0", policy="pilot"))
    >>> setup.settings.env_id, setup.settings.config["action"]["type"]
    ('RadarEgo/highway-fast-v0', 'ContinuousAction')
    >>> prepare_run(RunRequest("evaluate", "highway-fast-v0", policy="kamikaze"))
    Traceback (most recent call last):
    ...
    ValueError: unknown policy 'kamikaze': use one of idle, random, controller, pilot, ...
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation.loop.rollout import RunSettings
from radar_ego_env.evaluation.runtime.outdir import OUTPUTS, only_outputs, prepare_out_dir
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore, RunStore, canonical

__all__ = ["COMMANDS", "ENV_SETTINGS", "RunRequest", "RunSetup", "prepare_run"]

COMMANDS: tuple[str, ...] = ("evaluate", "sweep", "train", "demo", "paper")
"""The commands :func:`prepare_run` prepares."""

ENV_SETTINGS: tuple[str, ...] = ("radar", "estimator", "ego_motion", "faults")
"""The RadarEgo settings of a run (keyword arguments of ``gym.make``)."""

_WHAT = {"evaluate": "an interrupted run", "sweep": "a sweep", "train": "a training run"}


@dataclass(frozen=True)
class RunRequest:
    """A run as the user asks for it (the CLI's options, or a script's arguments).

    Attributes:
        command: one of :data:`COMMANDS`.
        env_id: RadarEgo or base highway-env id (None for ``paper``: no env).
        policy: ``idle``, ``random``, ``controller``, ``pilot``, ``lane-keeping`` or a
            ``model.zip`` (``train``: unused, the policy is learned).
        config: highway-env ``config``.
        radar, estimator, ego_motion, faults: the RadarEgo settings (None: defaults).
        max_steps: cap on policy steps per episode.
        conditions: driving-condition presets in every arm (``evaluate``, ``sweep``;
            :mod:`~radar_ego_env.evaluation.conditions`).
        arms: ``evaluate``, ``sweep``: the arms driven under the same seeds (``truth`` and
            ``radar``, optionally ``blind``).
        target_speed: m/s the ``pilot`` or ``controller`` holds (None: its default;
            another policy is refused).
        workers: worker processes (positive).
        backend: ``"process"`` or ``"ray"``; ``address`` the Ray cluster.
        out: the output folder (None: the caller writes nothing).
        overwrite: replace a previous run's outputs in ``out``.
        resume: ``train`` only: continue the run in ``out`` (the others resume the same
            run by default).
        identity: what else makes two runs the same run (episodes and seed of a sweep,
            the seed of a training run, ...), compared with the run stored in ``out``.
        vary: ``sweep``: the parsed ``--vary`` options.
        algo, observation, hyperparameters, tensorboard: ``train``: the SB3 algorithm,
            ``"radar"`` or ``"truth"``, overrides, whether TensorBoard logs are written.
        animation: ``demo``: ``"gif"``, ``"mp4"`` or None.
    """

    command: str
    env_id: str | None = "RadarEgo/highway-fast-v0"
    policy: str = "controller"
    config: dict[str, Any] | None = None
    radar: dict[str, Any] | None = None
    estimator: dict[str, Any] | None = None
    ego_motion: dict[str, Any] | None = None
    faults: dict[str, Any] | None = None
    max_steps: int | None = None
    conditions: tuple[str, ...] = ()
    arms: tuple[str, ...] = ("truth", "radar")
    target_speed: float | None = None
    workers: int = 1
    backend: str = "process"
    address: str | None = None
    out: str | Path | None = None
    overwrite: bool = False
    resume: bool = False
    identity: Mapping[str, Any] = field(default_factory=dict)
    vary: Sequence[Any] = ()
    algo: str | None = None
    observation: str = "radar"
    hyperparameters: Mapping[str, Any] | None = None
    tensorboard: bool = False
    animation: str | None = None

    @classmethod
    def for_settings(cls, command: str, settings: RunSettings, **options: Any) -> RunRequest:
        """The request of a library call given :class:`RunSettings` (and ``options``)."""
        fields_ = ("env_id", "policy", "config", *ENV_SETTINGS, "max_steps", "conditions")
        fields_ += ("target_speed",)
        values = {name: getattr(settings, name) for name in fields_}
        return cls(command, **{**values, **options})

    def env_kwargs(self) -> dict[str, Any]:
        """The RadarEgo settings that are set, as ``gym.make`` keyword arguments."""
        return {name: getattr(self, name) for name in ENV_SETTINGS if getattr(self, name)}


@dataclass(frozen=True)
class RunSetup:
    """A checked run, ready to start (from :func:`prepare_run`).

    Attributes:
        request: what was asked for.
        settings: the run's settings, the env id resolved and the env configured for the
            policy (``train``: the training envs' settings).
        out: the output folder, existing and ready (None without one).
        resume: whether ``out`` holds this run, interrupted, to continue.
        store: the run's store in ``out`` (None without ``out`` or for ``demo``); a
            :class:`~radar_ego_env.evaluation.runtime.progress_store.ProgressStore` for
            ``evaluate``.
        points: ``sweep``: the grid's points, every one checked.
        spaces: ``train``: ``{"policy_class", "observation_space", "action_space"}``.
        replaced: names of a previous run's outputs that were removed from ``out``.
    """

    request: RunRequest
    settings: RunSettings | None
    out: Path | None = None
    resume: bool = False
    store: RunStore | None = None
    points: list[Any] = field(default_factory=list)
    spaces: dict[str, Any] = field(default_factory=dict)
    replaced: list[str] = field(default_factory=list)

    @property
    def backend(self) -> dict[str, Any]:
        """``{"backend": ..., "address": ...}`` for the runner."""
        return {"backend": self.request.backend, "address": self.request.address}


def _positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def _check_run(request: RunRequest) -> None:
    from radar_ego_env.evaluation.runtime.runner import check_backend

    if request.command not in COMMANDS:
        raise ValueError(f"unknown command {request.command!r}; valid: {', '.join(COMMANDS)}")
    if request.command == "train":
        from radar_ego_env.evaluation.agents.sb3 import import_sb3

        import_sb3()  # the train extra missing: the install hint before anything else
    _positive("workers", request.workers)
    if request.max_steps is not None:
        _positive("max_steps", request.max_steps)
    if request.address is not None and request.backend != "ray":
        raise ValueError("--ray-address needs --backend ray")
    check_backend(request.backend, request.address)


def _check_train(request: RunRequest, full_id: str) -> tuple[RunSettings, dict[str, Any]]:
    from radar_ego_env.evaluation.training.train import prepare_training

    return prepare_training(
        str(request.algo),
        full_id,
        request.config,
        request.env_kwargs(),
        request.observation,
        request.hyperparameters,
        tensorboard=request.tensorboard,
        conditions=tuple(request.conditions),
    )


def _check_policy(request: RunRequest, full_id: str) -> RunSettings:
    from radar_ego_env.evaluation.agents.policy_setup import prepare_policy
    from radar_ego_env.evaluation.loop.arms import check_arms
    from radar_ego_env.evaluation.loop.rollout import check_conditions

    settings = RunSettings(
        env_id=full_id,
        policy=request.policy,
        config=request.config,
        max_steps=request.max_steps,
        conditions=tuple(request.conditions),
        target_speed=request.target_speed,
        **request.env_kwargs(),
    )
    settings = prepare_policy(settings)
    check_arms(request.arms, settings.policy)  # blind needs a policy with a model
    check_conditions(settings)  # an env the conditions cannot act on: one line
    return settings


def _check_multi_agent(request: RunRequest) -> None:
    """A multi-agent scenario runs under ``evaluate`` and ``demo`` (a built-in policy per
    vehicle, arms truth and radar, no driving conditions); ``sweep`` and ``train`` refuse it."""
    from radar_ego_env.evaluation.loop.multi_agent import (
        MULTI_AGENT_ARMS,
        MULTI_AGENT_POLICIES,
        is_multi_agent_run,
    )

    probe = RunSettings(str(request.env_id), policy=request.policy, config=request.config)
    if not is_multi_agent_run(probe):
        return
    if request.command not in ("evaluate", "demo"):
        raise ValueError(
            f"{request.command} drives single-agent envs; {request.env_id} is multi-agent "
            f"(radars on every controlled vehicle): run it with radar-ego evaluate or demo"
        )
    if probe.policy not in MULTI_AGENT_POLICIES:
        raise ValueError(
            f"--policy {probe.policy} cannot drive a multi-agent scenario: each vehicle "
            f"takes one of {', '.join(MULTI_AGENT_POLICIES)}"
        )
    extra = [arm for arm in request.arms if arm not in MULTI_AGENT_ARMS]
    if request.command == "evaluate" and extra:
        raise ValueError(
            f"--arms {','.join(request.arms)}: a multi-agent evaluation drives the arms "
            f"{','.join(MULTI_AGENT_ARMS)} (the {extra[0]} arm needs a policy with a model of "
            f"its own motion, which {', '.join(MULTI_AGENT_POLICIES)} have not)"
        )
    if request.conditions:
        raise ValueError(
            f"--conditions {','.join(request.conditions)}: driving conditions act on one ego "
            f"vehicle; {request.env_id} is multi-agent (run it without --conditions)"
        )


def _check_animation(animation: str | None) -> None:
    if animation not in (None, "gif", "mp4"):
        raise ValueError(f"animation must be 'gif', 'mp4' or None, got {animation!r}")
    if animation == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError(
                "an MP4 animation needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                "use the GIF format instead"
            ) from None


def _identity(request: RunRequest, settings: RunSettings | None) -> Any:
    if request.command == "evaluate":
        return settings
    base = {"settings": settings, **dict(request.identity)}
    if request.command == "sweep":
        base["vary"] = {v.key: list(v.values) for v in request.vary}
    if request.command == "train":
        base.update(algo=request.algo, observation=request.observation,
                    hyperparameters=request.hyperparameters)  # fmt: skip
    return base


def _model_summary(out: Path) -> str:
    import json

    try:
        meta = json.loads((out / "training.json").read_text())
    except (OSError, ValueError):
        return f"a trained model ({out / 'model.zip'})"
    state = ", interrupted" if meta.get("interrupted") else ""
    return f"a trained model ({out / 'model.zip'}, {meta.get('timesteps_trained')} steps{state})"


def _decide_resume(request: RunRequest, store: RunStore, announce: Callable[[str], None]) -> bool:
    """Whether the run in ``out`` is resumed; refuse a different run (one line)."""
    out = store.root.parent
    if not out.is_dir() or not any(out.iterdir()):
        if request.resume:
            raise ValueError(f"--resume: --out {out} holds no run to continue")
        return False
    if request.overwrite:
        announce(f"--overwrite: replacing the previous run's outputs in {out}")
        return False
    command = request.command
    if command == "train" and (store.exists() or (out / "model.zip").is_file()):
        if not request.resume:
            raise ValueError(
                f"--out {out} holds {_model_summary(out)}; pass --resume to continue training "
                "it, --overwrite to replace it, or choose another --out"
            )
        if not store.exists():
            return True  # a model saved without a store: its training.json tells the rest
    elif command == "train" and request.resume:
        raise ValueError(f"--resume: --out {out} holds no model.zip to continue")
    if not store.exists():
        return False  # prepare_out_dir refuses a non-empty folder without a run in it
    if not store.matches():
        stored = store.stored() or {}
        what = _WHAT[command]
        if stored.get("command") not in (None, command):
            what = f"a {stored['command']} run"
        differ = _differences(stored.get("settings"), canonical(store.settings))
        shown = ", ".join(differ[:4]) + (", ..." if len(differ) > 4 else "")
        raise ValueError(
            f"--out {out} holds {what} with other settings ({shown or 'another command'}); "
            "run it with those settings to resume it, pass --overwrite to replace it, or "
            "choose another --out"
        )
    return True


def _differences(stored: Any, new: Any, prefix: str = "") -> list[str]:
    """The dotted keys whose values differ between two JSON trees (``settings.`` dropped)."""
    if isinstance(stored, dict) and isinstance(new, dict):
        keys = sorted(set(stored) | set(new))
        out: list[str] = []
        for key in keys:
            name = key if not prefix or prefix == "settings" else f"{prefix}.{key}"
            out += _differences(stored.get(key), new.get(key), name)
        return out
    return [] if stored == new else [prefix or "settings"]


def _prepare_out(
    request: RunRequest, settings: RunSettings | None, announce: Callable[[str], None]
) -> tuple[Path, bool, RunStore | None, list[str]]:
    out = Path(str(request.out))
    outputs = OUTPUTS[request.command]
    keep = [Path(request.policy)] if str(request.policy).endswith(".zip") else []
    if request.command in ("demo", "paper"):  # a re-run replaces the command's own files
        previous = only_outputs(out, outputs) if request.command == "demo" else []
        if request.command == "paper":
            from radar_ego_env.evaluation.runtime.outdir import existing_outputs

            previous = existing_outputs(out, outputs)
        overwrite = request.overwrite or bool(previous) or request.command == "paper"
        prepare_out_dir(out, overwrite=overwrite, outputs=outputs, keep=keep)
        if request.command == "demo":
            return out, False, None, previous
        study = RunStore(out, "paper", dict(request.identity))  # the interrupted study
        resume = study.matches() and not request.overwrite
        if not resume:
            study.clear()  # another study's trials: replaced, as its files are
        study.start()
        return out, resume, study, previous
    identity = _identity(request, settings)
    store: RunStore
    if request.command == "evaluate":
        assert settings is not None
        store = ProgressStore(out, settings)
    else:
        store = RunStore(out, request.command, identity)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory; choose a directory path")
    resume = _decide_resume(request, store, announce)
    prepare_out_dir(out, overwrite=request.overwrite, resume=resume, outputs=outputs, keep=keep)
    if request.command != "evaluate":  # evaluate's store starts with its first episode
        store.start()
    return out, resume, store, []


def prepare_run(request: RunRequest, announce: Callable[[str], None] | None = None) -> RunSetup:
    """Check the run ``request`` describes, once, and prepare its output folder.

    Args:
        request: the run.
        announce: called with one line when ``out`` is replaced (``--overwrite``);
            default: print it.

    Returns:
        The :class:`RunSetup`.

    Raises:
        ValueError: the first thing wrong, as one line, before ``out`` is touched.
    """
    from radar_ego_env.evaluation.runtime.preflight import check_env
    from radar_ego_env.evaluation.runtime.warmup import warm_up_kernels

    say = announce or (lambda line: print(line, flush=True))
    _check_run(request)
    settings: RunSettings | None = None
    points: list[Any] = []
    spaces: dict[str, Any] = {}
    if request.command == "demo":
        _check_animation(request.animation)
    if request.env_id is not None:
        warm_up_kernels()  # a first run on this machine: its kernels compiled on two cores
        full_id = check_env(request.env_id, request.config, request.env_kwargs())
        _check_multi_agent(request)
        if request.command == "train":
            settings, spaces = _check_train(request, full_id)
        else:
            settings = _check_policy(request, full_id)
    if request.command == "sweep":
        from radar_ego_env.evaluation.sweep.grid import sweep_points, validate_points

        if settings is None or not request.vary:
            raise ValueError("a sweep needs an env and at least one --vary")
        points = sweep_points(settings, list(request.vary))
        validate_points(points, list(request.vary))  # every key and point, up front
    out, resume, store, replaced = None, False, None, []
    if request.out is not None:
        out, resume, store, replaced = _prepare_out(request, settings, say)
    return RunSetup(request, settings, out, resume, store, points, spaces, replaced)
