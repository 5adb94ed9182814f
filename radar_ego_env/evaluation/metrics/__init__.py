"""Metrics of evaluation runs: estimation quality (RMSE, NEES, drift, labels), control
quality of an episode, and the paired statistics that compare two arms."""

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
    "LabelConfusion",
    "dead_reckon",
    "drift_percent",
    "label_confusion",
    "nees",
    "pose_drift_percent",
    "precision_recall",
    "rmse",
]
