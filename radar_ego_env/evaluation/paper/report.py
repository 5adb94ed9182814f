"""The study's files: ``table1.json``, ``table1.md``, ``sweeps.json`` and ``study.json``.

JSON is strict (``allow_nan=False``): a non-finite number (e.g. an undefined standard
error with a single trial) is written as ``null``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation.loop.closed_loop import to_jsonable
from radar_ego_env.evaluation.paper.findings import HOLDS, Finding
from radar_ego_env.evaluation.paper.setup import PAPER_TABLE1, SLIPS
from radar_ego_env.evaluation.paper.sweeps import ClutterRobustness
from radar_ego_env.evaluation.paper.table1 import Table1Row

__all__ = ["format_value", "write_json", "write_table1_md"]


def write_json(path: Path, value: Any) -> Path:
    """Write ``value`` as indented strict JSON (NaN and inf as ``null``); return the path."""
    path.write_text(json.dumps(to_jsonable(value), indent=2, allow_nan=False), encoding="utf-8")
    return path


def format_value(value: float | None, digits: int = 2) -> str:
    """A number as Table I prints it (an em dash for a missing paper value)."""
    if value is None:
        return "—"
    if value != value:
        return "n/a"
    if value == 0 or 1e-2 <= abs(value) < 1e3:
        return f"{value:.{digits + 1}g}" if abs(value) < 1 else f"{value:.{digits}f}"
    return f"{value:.1e}"


def _header(meta: dict[str, Any]) -> list[str]:
    return [
        "# Table I: ours vs. Kellner et al. (std (bias))",
        "",
        f"{meta['trials']} trials x {meta['cycles_per_trial']} cycles, seed {meta['seed']}, "
        f"estimator: {meta['estimator_source']}, kernel {meta.get('kernel', '?')}, "
        "outlier rejection off. "
        "d in m, yaw rate in deg/s, speed in m/s; bias = signed mean for yaw rate and speed, "
        "|mean end error| for d; d std = RMS radius of the end points about their mean.",
        "",
        "Mounts (x m, y m, yaw deg): "
        + ", ".join(
            f"({m['x_m']:.2f}, {m['y_m']:.2f}, {m['yaw_deg']:.0f})" for m in meta["setup"]["mounts"]
        ),
        "",
    ]


def _table(rows: Sequence[Table1Row], crlb: dict[str, dict[str, float]]) -> list[str]:
    fmt = format_value
    lines: list[str] = []
    for vy in SLIPS:
        lines += [
            f"## vy = {vy} m/s in the turns",
            "",
            "| estimator | d ours | d paper | yaw rate ours | yaw rate paper "
            "| speed ours | speed paper |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in (r for r in rows if r.vy == vy):
            p = PAPER_TABLE1[(vy, r.estimator)]
            cells = [r.estimator]
            for k, (std, bias) in enumerate(
                (
                    (r.d_std, r.d_bias),
                    (r.yaw_rate_std, r.yaw_rate_bias),
                    (r.speed_std, r.speed_bias),
                )
            ):
                cells.append(f"{fmt(std)} ({fmt(bias)})")
                cells.append(f"{fmt(p[2 * k])} ({fmt(p[2 * k + 1])})")
            lines.append("| " + " | ".join(cells) + " |")
        for dof in (2, 3):
            c = crlb[f"{dof}_{vy}"]
            lines.append(
                f"| CRLB {dof} DOF | | | {fmt(c['yaw_rate_std'])} | | {fmt(c['speed_std'])} | |"
            )
        lines.append("")
    return lines


def _findings(findings: Sequence[Finding], n_trials: int) -> list[str]:
    confidence = findings[0].confidence if findings else 0.999
    lines = [
        "## The paper's findings",
        "",
        f"Each finding is judged on confidence intervals that hold simultaneously with "
        f"{confidence:.1%} probability (two-sided Student t with {n_trials - 1} degrees of "
        "freedom on jackknife standard errors over the trials, Bonferroni over the "
        "finding's intervals; paired comparisons share each trial's detections). "
        "*holds*: every comparison decided in favour; *violated*: one decided against "
        "(exit status 1); *undecided at this sample size*: the intervals still straddle a "
        "threshold (not a failure; more trials decide it).",
        "",
        "| finding | verdict | confidence | intervals | t critical |",
        "|---|---|---|---|---|",
    ]
    for f in findings:
        verdict = "undecided at this sample size" if f.verdict == "undecided" else f.verdict
        lines.append(
            f"| {f.name} | **{verdict}** | {f.confidence:.1%} | {f.intervals} | {f.critical:.2f} |"
        )
    lines.append("")
    for f in findings:
        mark = "x" if f.verdict == HOLDS else "!" if f.violated else " "
        lines.append(f"- [{mark}] {f.name} ({f.verdict}): {f.reason}")
        for claim in (c for c in f.claims if c.verdict != HOLDS):
            lines.append(
                f"  - {claim.verdict}: {claim.text}: {claim.value:.4g} "
                f"in [{claim.lower:.4g}, {claim.upper:.4g}]"
            )
    lines.append("")
    return lines


def _robustness(robustness: ClutterRobustness) -> list[str]:
    return [
        "## Beyond the paper: clutter robustness (ODR3 with outlier rejection)",
        "",
        *(
            f"- {n} clutter + 100 stationary: yaw-rate std {r:.2f}x the clean case"
            for n, r in robustness.std_ratio.items()
        ),
        f"- within 1.5x at 330 clutter (the paper: 2x): {robustness.holds}",
        "",
    ]


def write_table1_md(
    path: Path,
    rows: Sequence[Table1Row],
    findings: Sequence[Finding],
    crlb: dict[str, dict[str, float]],
    meta: dict[str, Any],
    robustness: ClutterRobustness | None = None,
) -> Path:
    """Our Table I beside the paper's, the CRLB, the verdicts and the clutter robustness."""
    lines = _header(meta) + _table(rows, crlb) + _findings(findings, int(meta["trials"]))
    if meta.get("interrupted"):
        lines += [f"**Interrupted**: {meta['trials']} of {meta['trials_requested']} trials.", ""]
    if robustness is not None:
        lines += _robustness(robustness)
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
