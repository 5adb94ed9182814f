"""``radar-ego demo``: one short episode with the radar estimator in the loop.

Runs ``RadarEgo/highway-fast-v0`` (12 s, the built-in controller) with the env's default
radar and estimator, renders every radar cycle (the demo sets ``policy_frequency`` to the
``simulation_frequency`` so each rendered frame shows the detections of its own cycle),
and writes to ``./radar-ego-demo/``:

* ``radar_view.gif`` (or ``.mp4``): the rendered scene with the radars' fields of view,
  the detections (green: used as stationary, red: rejected) and the true / estimated
  velocity arrows;
* ``estimate_vs_truth.png``: (yaw_rate, vx, vy) estimate with its +-2 sigma band against
  the truth over time;
* ``metrics.json``: the numbers of the summary table.

A multi-agent scenario (``RadarEgo/intersection-multi-agent-v2``, or a config with a
``MultiAgentObservation``) runs the policy on every controlled vehicle (its own instance
on its own observation entry, :mod:`~radar_ego_env.evaluation.loop.multi_agent`); the
animation shows every vehicle's detections, ``estimate_vs_truth_vehicle<k>.png`` is one
figure per vehicle and ``metrics.json`` holds ``{"vehicles": [...], "pooled": {...}}``.

Example:
    >>> import tempfile
    >>> from radar_ego_env.evaluation.demo import run_demo
    >>> summary = run_demo(out=tempfile.mkdtemp(), config={"duration": 2}, animation=None)
    >>> "vx" in summary.table
    True
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.closed_loop import radar_metrics, run_metrics, to_jsonable
from radar_ego_env.evaluation.loop.multi_agent import (
    is_multi_agent_run,
    multi_agent_metrics,
    run_multi_agent_episode,
)
from radar_ego_env.evaluation.loop.rollout import run_episode
from radar_ego_env.evaluation.report.tables import format_number, text_table

__all__ = [
    "DEMO_CONFIG",
    "BlankFrameWarning",
    "DemoSummary",
    "demo_config",
    "format_demo_table",
    "is_blank_frame",
    "run_demo",
]

DEMO_CONFIG: dict[str, Any] = {
    "duration": 12,
    "policy_frequency": 5,
    # a larger view than highway-env's 600 x 150 so the detections can be told apart
    "screen_width": 960,
    "screen_height": 320,
    "scaling": 7.0,
}
"""highway-env config of the demo (merged under the user's ``config``)."""


@dataclass
class DemoSummary:
    """What :func:`run_demo` produced.

    Attributes:
        metrics: driving and estimation metrics of the episode (see ``radar_metrics``).
        table: the printed summary table.
        paths: written files by name (``animation``, ``figure``, ``metrics``).
        seconds: wall time of the episode including rendering, s.
    """

    metrics: dict[str, Any]
    table: str
    paths: dict[str, Path] = field(default_factory=dict)
    seconds: float = 0.0


class BlankFrameWarning(UserWarning):
    """Rendered frames came out blank (the scene was not drawn)."""


def is_blank_frame(frame: np.ndarray, fraction: float = 0.5) -> bool:
    """Whether a rendered RGB frame shows no scene.

    Blank means a single colour, or pure black over at least ``fraction`` of the pixels:
    highway-env paints a grey background and the road (no pure black anywhere), so a black
    frame with at most the radar overlays (legend and numbers boxes, fields of view,
    detections: about a quarter of the demo's frame) drawn on it is what SDL's ``dummy``
    video driver produces.
    """
    pixels = np.asarray(frame).reshape(-1, np.asarray(frame).shape[-1])
    if pixels.size == 0 or bool(np.all(pixels == pixels[0])):
        return True
    return float(np.mean(np.all(pixels[:, :3] == 0, axis=1))) >= fraction


def demo_config(config: dict[str, Any] | None) -> dict[str, Any]:
    """The demo's highway-env config: ``config`` over :data:`DEMO_CONFIG`."""
    return {**DEMO_CONFIG, **(config or {})}


def _blank_hint() -> str:
    driver = os.environ.get("SDL_VIDEODRIVER")
    if driver == "dummy":
        return (
            "SDL_VIDEODRIVER=dummy is set, which makes highway-env skip drawing the scene; "
            "unset it (rendering works headless without it)"
        )
    return "the scene was not drawn; check the SDL_VIDEODRIVER environment variable"


class _FrameGrabber:
    """Collects ``env.render()`` frames after reset and every step; warns once if blank."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.frames: list[np.ndarray] = []
        self.warned = False

    def __call__(self, env: Any, info: dict[str, Any]) -> None:
        if not self.enabled:
            return
        frame = env.render()
        if frame is None:
            return
        frame = np.asarray(frame, dtype=np.uint8)
        if not self.warned and not self.frames and is_blank_frame(frame):
            self.warned = True
            warnings.warn(
                f"the rendered frames are blank: {_blank_hint()}", BlankFrameWarning, stacklevel=2
            )
        self.frames.append(frame)


def _fmt(value: Any, spec: str) -> str:
    return format_number(value, spec)


def format_demo_table(record: Any, metrics: dict[str, Any]) -> str:
    """A plain-text summary: estimate vs truth, label quality, time per cycle."""
    valid = record.valid
    error = record.estimate[valid] - record.truth[valid]
    std = np.sqrt(np.clip(np.diagonal(record.covariance[valid], axis1=1, axis2=2), 0, None))
    names = (("yaw_rate", "rad/s", ".5f"), ("vx", "m/s", ".4f"), ("vy", "m/s", ".4f"))
    lines = [
        f"RadarEgo demo: {record.cycles} radar cycles over {record.steps} steps "
        f"({_fmt(metrics.get('valid_fraction'), '.1%')} valid), seed {record.seed}",
        "",
    ]
    has = error.shape[0] > 0
    state_rows = [
        [
            name,
            unit,
            _fmt(float(np.mean(record.truth[:, i])), spec),
            _fmt(float(np.mean(error[:, i])) if has else None, spec),
            _fmt(metrics.get(f"{name}_rmse"), spec),
            _fmt(float(np.mean(std[:, i])) if has else None, spec),
        ]
        for i, (name, unit, spec) in enumerate(names)
    ]
    header = ["state", "unit", "mean truth", "bias", "RMSE", "mean 1σ"]
    lines.append(text_table(header, state_rows, widths=[10, 7, 12, 12, 12, 12], left=2))
    seconds = metrics.get("seconds_per_cycle")
    crashed = " (crashed)" if metrics.get("collision_rate") else ""
    rows = [
        (f"NEES (mean, {metrics.get('nees_dof')} DOF)", _fmt(metrics.get("nees"), ".2f")),
        ("drift (end error / distance)", f"{_fmt(metrics.get('drift_percent'), '.3f')} %"),
        ("stationary precision", _fmt(metrics.get("stationary_precision"), ".4f")),
        ("stationary recall", _fmt(metrics.get("stationary_recall"), ".4f")),
        ("detections per cycle", _fmt(metrics.get("detections_per_cycle"), ".1f")),
        (
            "estimator time per cycle",
            f"{_fmt(None if seconds is None else 1e3 * seconds, '.2f')} ms",
        ),
        (
            "episode return / mean speed",
            f"{_fmt(metrics.get('episode_return'), '.2f')} / "
            f"{_fmt(metrics.get('mean_speed'), '.1f')} m/s{crashed}",
        ),
    ]
    lines.append("")
    lines.append(text_table([], rows, widths=[31, 0], left=2))
    return "\n".join(lines)


def _write_animation(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write the animation to a temporary file beside ``path``, then rename it, so that a
    Ctrl-C (or a failure) while encoding never leaves a partial GIF or MP4 at ``path``."""
    import imageio.v2 as imageio

    temporary = path.with_name(f".{path.stem}.partial{os.getpid()}{path.suffix}")
    try:
        if path.suffix == ".mp4":
            try:
                imageio.mimsave(temporary, frames, fps=fps, macro_block_size=1)
            except (ImportError, ValueError, RuntimeError) as err:
                raise ValueError(
                    f"cannot write MP4 ({err}); install imageio-ffmpeg or use --format gif"
                ) from err
        else:
            imageio.mimsave(temporary, frames, duration=1000.0 / fps, loop=0)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def run_demo(
    env_id: str = "RadarEgo/highway-fast-v0",
    policy: str = "controller",
    seed: int = 0,
    out: str | Path = "radar-ego-demo",
    config: dict[str, Any] | None = None,
    radar: dict[str, Any] | None = None,
    estimator: dict[str, Any] | None = None,
    ego_motion: dict[str, Any] | None = None,
    faults: dict[str, Any] | None = None,
    animation: str | None = "gif",
    setup: Any = None,
) -> DemoSummary:
    """Run the demo episode and write its animation, figure and metrics.

    Args:
        env_id: RadarEgo env id.
        policy: ``idle``, ``random``, ``controller`` or a ``model.zip``.
        seed: episode seed.
        out: output directory (created).
        config: highway-env config merged over :data:`DEMO_CONFIG`.
        radar, estimator, ego_motion, faults: RadarEgo settings (None: defaults).
        animation: ``"gif"``, ``"mp4"`` or None (no rendering).
        setup: the :class:`~radar_ego_env.evaluation.runtime.setup.RunSetup` of
            ``radar-ego demo`` (made with :data:`DEMO_CONFIG` under the config; checked
            already: not again). Without it the settings are checked here
            (:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run`).

    Returns:
        The :class:`DemoSummary`.

    Raises:
        ValueError: unknown env id, policy or animation format.
    """
    if setup is None:
        from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run

        request = RunRequest(
            "demo", env_id, policy=policy, config=demo_config(config), radar=radar,
            estimator=estimator, ego_motion=ego_motion, faults=faults, animation=animation,
        )  # fmt: skip
        setup = prepare_run(request)
    settings = setup.settings
    full_id = settings.env_id
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    grabber = _FrameGrabber(enabled=animation is not None)
    if is_multi_agent_run(settings):
        return _run_multi_agent_demo(settings, seed, out, grabber, animation)
    start = time.perf_counter()
    record = run_episode(
        settings,
        seed,
        "radar",
        frame_callback=grabber,
        render_mode="rgb_array" if animation is not None else None,
    )
    seconds = time.perf_counter() - start
    if not record.cycles:
        raise ValueError(f"{full_id} published no radar cycles in info['ego_motion']")
    metrics = {**run_metrics([record]), **radar_metrics([record])}
    paths: dict[str, Path] = {}
    if grabber.frames:
        fps = float(settings.config.get("policy_frequency", 5))
        paths["animation"] = _write_animation(grabber.frames, out / f"radar_view.{animation}", fps)
    from radar_ego_env.evaluation.report.figures import plot_state_over_time

    paths["figure"] = plot_state_over_time(record, out / "estimate_vs_truth.png")
    paths["metrics"] = out / "metrics.json"
    paths["metrics"].write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    return DemoSummary(metrics, format_demo_table(record, metrics), paths, seconds)


def _run_multi_agent_demo(
    settings: Any, seed: int, out: Path, grabber: _FrameGrabber, animation: str | None
) -> DemoSummary:
    """The demo of a multi-agent scenario: every controlled vehicle on its own radars."""
    start = time.perf_counter()
    records = run_multi_agent_episode(
        settings,
        seed,
        frame_callback=grabber,
        render_mode="rgb_array" if animation is not None else None,
    )
    seconds = time.perf_counter() - start
    if not all(record.cycles for record in records):
        raise ValueError(f"{settings.env_id} published no radar cycles for some vehicle")
    metrics = multi_agent_metrics(records)
    paths: dict[str, Path] = {}
    if grabber.frames:
        fps = float(settings.config.get("policy_frequency", 5))
        paths["animation"] = _write_animation(grabber.frames, out / f"radar_view.{animation}", fps)
    from radar_ego_env.evaluation.report.figures import plot_state_over_time

    tables = []
    for k, (record, vehicle) in enumerate(zip(records, metrics["vehicles"], strict=True)):
        figure = out / f"estimate_vs_truth_vehicle{k}.png"
        paths[f"figure_vehicle{k}"] = plot_state_over_time(record, figure)
        tables.append(f"vehicle {k}\n" + format_demo_table(record, vehicle))
    pooled = ", ".join(
        f"{name} {_fmt(metrics['pooled'].get(f'{name}_rmse'), '.4f')}"
        for name in ("yaw_rate", "vx", "vy")
    )
    tables.append(f"pooled over {len(records)} vehicles: RMSE {pooled}")
    paths["metrics"] = out / "metrics.json"
    paths["metrics"].write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    return DemoSummary(metrics, "\n\n".join(tables), paths, seconds)
