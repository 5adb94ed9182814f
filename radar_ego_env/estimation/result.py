"""Result objects of the ego-motion estimator (immutable, scipy ``OptimizeResult`` style)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BatchEgoMotionResult",
    "BlockEstimate",
    "EgoMotionResult",
    "EstimateStatus",
    "status_reason",
]


class EstimateStatus(IntEnum):
    """Why a cycle's estimate is (in)valid: the machine-readable ``status`` beside the
    human ``reason`` (as SciPy's ``status`` beside ``message``). When several apply, the
    lowest non-zero code wins."""

    OK = 0
    TOO_FEW_DETECTIONS = 1  #: fewer usable detections than dof + 1
    SINGLE_POSITION = 2  #: 3-DOF, all usable detections from one radar position
    NO_MINIMAL_SAMPLE = 3  #: RANSAC could solve no minimal sample (degenerate geometry)
    TOO_FEW_INLIERS = 4  #: fewer stationary detections than ``min_inliers``
    INLIERS_SINGLE_POSITION = 5  #: 3-DOF, the stationary detections from one position
    UNOBSERVABLE = 6  #: the final fit's normal matrix is (nearly) singular
    INNOVATION_GATE = 7  #: asynchronous filter: the fit is inconsistent with the prediction


STATE_NAMES = ("yaw_rate", "vx", "vy")
STATE_UNITS = ("rad/s", "m/s", "m/s")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, repr=False)
class EgoMotionResult:
    """The vehicle's motion estimated from one radar cycle.

    Attributes:
        state: ``[yaw_rate (rad/s), vx (m/s), vy (m/s)]`` of the reference point (rear axle)
            in the vehicle frame; ``vy`` is 0 for ``dof=2``; NaN where ``valid`` is False.
        covariance: ``3 x 3`` covariance of ``state`` in the same order (vy row and column
            zero for ``dof=2``); NaN where ``valid`` is False.
        stationary: bool mask over the input detections, True for those the final model
            explains as stationary (never True for NaN/inf or masked detections).
        valid: False when this cycle cannot determine the motion; ``reason`` says why.
        reason: ``"ok"`` or a sentence saying why the cycle is invalid.
        residuals: ``v_D + R(theta) s`` per detection (m/s) at the final state; NaN for
            ignored detections.
        n_inliers: number of detections used by the final fit.
        n_detections: number of usable (finite, unmasked) detections in the cycle.
        ransac_iterations: RANSAC hypotheses drawn (0 without outlier rejection).
        solver_iterations: Gauss-Newton iterations of ODR (1 for LSQ, 2 for wLSQ).
        dof: 2 (Ackermann, vy = 0) or 3.
        solver: ``"lsq"``, ``"wlsq"`` or ``"odr"``.
        status: :class:`EstimateStatus` (``OK`` when valid), the code behind ``reason``.
        standstill: True when the stationary detections show no motion (zero-velocity
            detection): then ``state`` is exactly 0 and ``covariance`` the bound at rest.
        kernel: which implementation ran, ``"numba"`` (compiled) or ``"numpy"`` (reference).
    """

    state: NDArray[np.float64]
    covariance: NDArray[np.float64]
    stationary: NDArray[np.bool_]
    valid: bool
    reason: str
    residuals: NDArray[np.float64]
    n_inliers: int
    n_detections: int
    ransac_iterations: int
    solver_iterations: int
    dof: int
    solver: str
    status: EstimateStatus = EstimateStatus.OK
    standstill: bool = False
    kernel: str = "numpy"

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", EstimateStatus(self.status))
        for name in ("state", "covariance", "stationary", "residuals"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def yaw_rate(self) -> float:
        """Yaw rate, rad/s (counter-clockwise positive)."""
        return float(self.state[0])

    @property
    def vx(self) -> float:
        """Longitudinal velocity of the reference point, m/s."""
        return float(self.state[1])

    @property
    def vy(self) -> float:
        """Lateral velocity of the reference point, m/s (0 for dof=2)."""
        return float(self.state[2])

    @property
    def std(self) -> NDArray[np.float64]:
        """Standard deviations ``[rad/s, m/s, m/s]`` from the diagonal of ``covariance``."""
        return np.sqrt(np.diag(self.covariance))

    def __repr__(self) -> str:
        head = (
            f"EgoMotionResult(dof={self.dof}, solver={self.solver!r}, kernel={self.kernel!r}, "
            f"valid={self.valid}"
        )
        if not self.valid:
            return f"{head}, status={self.status.name}, reason={self.reason!r})"
        if self.standstill:
            head += ", standstill=True"
        std = self.std
        parts = [
            f"{n}={v:+.5g}±{s:.2g} {u}"
            for n, v, s, u in zip(STATE_NAMES, self.state, std, STATE_UNITS, strict=True)
        ]
        return (
            f"{head},\n  " + ", ".join(parts) + f",\n  inliers={self.n_inliers}/"
            f"{self.n_detections}, ransac_iterations={self.ransac_iterations}, "
            f"solver_iterations={self.solver_iterations})"
        )


#: ``reason`` of the invalid cycles whose sentence has no numbers in it, by status code
_REASONS = {
    2: "3-DOF needs detections from at least two radars at different positions: "
    "one radar only sees its own velocity",
    3: "degenerate geometry: no minimal sample could be solved",
    5: "the stationary detections come from a single radar position (3-DOF)",
    6: "degenerate geometry: the motion is not observable from these detections",
}


def status_reason(code: int, dof: int, n_usable: int, n_inliers: int, min_inliers: int) -> str:
    """The ``reason`` sentence of the estimator's status ``code`` (0: ``"ok"``)."""
    if code == 0:
        return "ok"
    if code == 1:
        return f"too few usable detections: {n_usable} (dof={dof} needs at least {dof + 1})"
    if code == 4:
        return f"too few stationary detections: {n_inliers} inliers (need {min_inliers})"
    return _REASONS[code]


def _trusted_result(**fields: Any) -> EgoMotionResult:
    """An :class:`EgoMotionResult` of ``fields`` that already have their types (``status``
    an :class:`EstimateStatus`, the arrays read-only ndarrays), without the dataclass's
    ``__init__``: the compiled single estimate's hot path, where the checked constructor
    took half of the Python around the kernel."""
    result = object.__new__(EgoMotionResult)
    result.__dict__.update(fields)
    return result


@dataclass(frozen=True, repr=False)
class BatchEgoMotionResult:
    """Results of :meth:`EgoMotionEstimator.estimate_batch`: the fields of
    :class:`EgoMotionResult` with a leading axis over ``B`` cycles.

    ``result[b]`` returns the :class:`EgoMotionResult` of cycle ``b`` (its per-detection
    arrays keep the padded length ``N``; padded entries are not stationary and NaN).
    """

    state: NDArray[np.float64]  # (B, 3)
    covariance: NDArray[np.float64]  # (B, 3, 3)
    stationary: NDArray[np.bool_]  # (B, N)
    valid: NDArray[np.bool_]  # (B,)
    reason: tuple[str, ...]  # (B,)
    residuals: NDArray[np.float64]  # (B, N)
    n_inliers: NDArray[np.int64]  # (B,)
    n_detections: NDArray[np.int64]  # (B,)
    ransac_iterations: NDArray[np.int64]  # (B,)
    solver_iterations: NDArray[np.int64]  # (B,)
    dof: int
    solver: str
    status: NDArray[np.int64] | None = None  # (B,) EstimateStatus codes
    standstill: NDArray[np.bool_] | None = None  # (B,)
    kernel: str = "numpy"

    def __post_init__(self) -> None:
        b = int(np.shape(self.state)[0])
        if self.status is None:
            code = np.where(self.valid, EstimateStatus.OK, EstimateStatus.UNOBSERVABLE)
            object.__setattr__(self, "status", code.astype(np.int64))
        if self.standstill is None:
            object.__setattr__(self, "standstill", np.zeros(b, dtype=bool))
        for name in (
            "status",
            "standstill",
            "state",
            "covariance",
            "stationary",
            "valid",
            "residuals",
            "n_inliers",
            "n_detections",
            "ransac_iterations",
            "solver_iterations",
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    def __len__(self) -> int:
        return int(self.state.shape[0])

    def __getitem__(self, b: int) -> EgoMotionResult:
        b = range(len(self))[b]  # bounds check, negative indices
        return EgoMotionResult(
            state=self.state[b],
            covariance=self.covariance[b],
            stationary=self.stationary[b],
            valid=bool(self.valid[b]),
            reason=self.reason[b],
            residuals=self.residuals[b],
            n_inliers=int(self.n_inliers[b]),
            n_detections=int(self.n_detections[b]),
            ransac_iterations=int(self.ransac_iterations[b]),
            solver_iterations=int(self.solver_iterations[b]),
            dof=self.dof,
            solver=self.solver,
            status=EstimateStatus(int(self.status[b])),
            standstill=bool(self.standstill[b]),
            kernel=self.kernel,
        )

    def __iter__(self):
        return (self[b] for b in range(len(self)))

    @property
    def yaw_rate(self) -> NDArray[np.float64]:
        """Yaw rates, rad/s, shape (B,)."""
        return self.state[:, 0]

    @property
    def vx(self) -> NDArray[np.float64]:
        """Longitudinal velocities, m/s, shape (B,)."""
        return self.state[:, 1]

    @property
    def vy(self) -> NDArray[np.float64]:
        """Lateral velocities, m/s, shape (B,)."""
        return self.state[:, 2]

    @property
    def std(self) -> NDArray[np.float64]:
        """Standard deviations, shape (B, 3)."""
        return np.sqrt(np.diagonal(self.covariance, axis1=1, axis2=2))

    def __repr__(self) -> str:
        n_valid = int(np.count_nonzero(self.valid))
        return (
            f"BatchEgoMotionResult(cycles={len(self)}, valid={n_valid}, dof={self.dof}, "
            f"solver={self.solver!r}, kernel={self.kernel!r}, "
            f"standstill={int(np.count_nonzero(self.standstill))}, "
            f"mean_inliers={float(np.mean(self.n_inliers)):.1f})"
        )


class BlockEstimate(NamedTuple):
    """The estimates of a block of ``B`` cycles (the fields of
    :class:`BatchEgoMotionResult` but ``reason``, which is made from ``status``)."""

    state: NDArray[np.float64]
    covariance: NDArray[np.float64]
    stationary: NDArray[np.bool_]
    valid: NDArray[np.bool_]
    status: NDArray[np.int64]
    residuals: NDArray[np.float64]
    n_inliers: NDArray[np.int64]
    n_detections: NDArray[np.int64]
    ransac_iterations: NDArray[np.int64]
    solver_iterations: NDArray[np.int64]
    standstill: NDArray[np.bool_]
