"""Reproduction of the simulation study of Kellner et al. (Section IV): ``radar-ego paper``.

Every estimator (LSQ, wLSQ, ODR in 2 and 3 DOF) runs on the same simulated detections
(common random numbers, also across the two slip variants), sampled through the radar
model's batch (:meth:`radar_ego_env.radar.RadarSensorModel.draw_stationary_batch`), and
each trial's 960 estimates are integrated to the end of the loop with the package's one
integrator (:mod:`radar_ego_env.kinematics`). The paper's five findings are judged with
their Monte-Carlo standard errors: *holds*, *violated* or *undecided at this sample size*.

Modules:

* :mod:`.setup` -- sensors, noise, loop, estimators, the paper's Table I;
* :mod:`.table1` -- the Monte-Carlo trials (per-trial sums) and the table;
* :mod:`.statistics` -- jackknife standard errors over trials;
* :mod:`.findings` -- the five findings, one function each;
* :mod:`.sweeps` -- the Fig. 6 / Fig. 7 sweeps;
* :mod:`.report`, :mod:`.figures` -- ``table1.md`` / JSON files and the PNG figures;
* :mod:`.study` -- :func:`run_paper_study`, the whole study.

Example:
    >>> from radar_ego_env.evaluation.paper import loop_schedule
    >>> loop_schedule().shape  # 8 segments x 6 s x 20 Hz, (yaw_rate, vx, vy)
    (960, 3)
"""

from __future__ import annotations

from radar_ego_env.evaluation.paper.findings import (
    CONFIDENCE,
    HOLDS,
    UNDECIDED,
    VIOLATED,
    Claim,
    Finding,
    check_findings,
)
from radar_ego_env.evaluation.paper.setup import (
    ESTIMATORS,
    PAPER_RADAR_CONFIG,
    PAPER_TABLE1,
    SLIP_VY_MPS,
    SLIPS,
    EstimatorSpec,
    PaperSetup,
    loop_schedule,
    make_estimator,
    paper_radar_model,
    paper_setup,
)
from radar_ego_env.evaluation.paper.study import (
    CHUNK_TRIALS,
    PaperStudyResult,
    check_study_arguments,
    default_sweep_cycles,
    run_paper_study,
)
from radar_ego_env.evaluation.paper.sweeps import (
    SWEEP_CLUTTER,
    SweepPoint,
    SweepResult,
    SweepTask,
    clutter_robustness,
    run_sweep_point,
    sweep_definitions,
)
from radar_ego_env.evaluation.paper.table1 import (
    Table1Row,
    TrialSamples,
    simulate_chunk,
    summarise_table,
    table_crlb,
)

__all__ = [
    "CHUNK_TRIALS",
    "CONFIDENCE",
    "ESTIMATORS",
    "HOLDS",
    "PAPER_RADAR_CONFIG",
    "PAPER_TABLE1",
    "SLIPS",
    "SLIP_VY_MPS",
    "SWEEP_CLUTTER",
    "UNDECIDED",
    "VIOLATED",
    "Claim",
    "EstimatorSpec",
    "Finding",
    "PaperSetup",
    "PaperStudyResult",
    "SweepPoint",
    "SweepResult",
    "SweepTask",
    "Table1Row",
    "TrialSamples",
    "check_findings",
    "check_study_arguments",
    "clutter_robustness",
    "default_sweep_cycles",
    "loop_schedule",
    "make_estimator",
    "paper_radar_model",
    "paper_setup",
    "run_paper_study",
    "run_sweep_point",
    "simulate_chunk",
    "summarise_table",
    "sweep_definitions",
    "table_crlb",
]
