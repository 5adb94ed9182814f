"""Estimator-in-the-loop evaluation, agent training, the demo and the paper study.

* :func:`evaluate` / :func:`write_outputs`: a policy driving on the truth and on the radar
  estimate, same seeds; ``metrics.json``, ``cycles.csv`` and figures.
* :func:`make_policy`: ``"idle"``, ``"random"``, ``"controller"`` or an SB3 ``model.zip``.
* :func:`train`: PPO / DQN with highway-env's hyperparameters (needs stable-baselines3).
* :func:`run_demo`: the ``radar-ego demo`` episode.
* :mod:`~radar_ego_env.evaluation.metrics.estimation`: RMSE, NEES, dead reckoning, drift, labels.
* ``radar_ego_env.evaluation.paper``: the paper's simulation study.
"""

from __future__ import annotations

from radar_ego_env.evaluation.agents.policies import (
    BUILTIN_POLICIES,
    IdlePolicy,
    RandomPolicy,
    SB3Policy,
    SpeedLaneKeepingController,
    make_policy,
)
from radar_ego_env.evaluation.loop.closed_loop import (
    EvaluationResult,
    evaluate,
    radar_metrics,
    run_metrics,
    write_outputs,
)
from radar_ego_env.evaluation.loop.rollout import (
    EpisodeRecord,
    RunSettings,
    episode_seeds,
    run_episode,
)
from radar_ego_env.evaluation.metrics.estimation import (
    LabelConfusion,
    dead_reckon,
    drift_percent,
    label_confusion,
    nees,
    pose_drift_percent,
    precision_recall,
    rmse,
)

__all__ = [
    "BUILTIN_POLICIES",
    "EpisodeRecord",
    "EvaluationResult",
    "IdlePolicy",
    "LabelConfusion",
    "RandomPolicy",
    "RunSettings",
    "SB3Policy",
    "SpeedLaneKeepingController",
    "dead_reckon",
    "drift_percent",
    "episode_seeds",
    "evaluate",
    "label_confusion",
    "make_policy",
    "nees",
    "pose_drift_percent",
    "precision_recall",
    "radar_metrics",
    "rmse",
    "run_demo",
    "run_episode",
    "run_metrics",
    "train",
    "write_outputs",
]


def __getattr__(name: str):
    if name == "train":
        from radar_ego_env.evaluation.training.train import train

        return train
    if name == "run_demo":
        from radar_ego_env.evaluation.demo import run_demo

        return run_demo
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
