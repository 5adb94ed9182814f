"""The pilot's model of its car: highway-env's kinematic bicycle, and what it cannot predict.

* :func:`kinematic_lateral_model`: the exact small-angle discretisation of the kinematic
  bicycle in lane errors, the model of the pilot's LQR.
* :func:`delivered_steering`: the road-wheel steering angle a measured yaw rate implies
  in that bicycle (its inverse model).
* :class:`SteeringEffectivenessEstimator`: the fraction of the commanded road-wheel
  steering the car delivers (understeer in a curve or on a low-friction surface: less
  than 1), estimated online from the measured yaw rate against the yaw rate the model
  predicts for the last command, so that the pilot can compensate it. Only a measured
  yaw rate carries this: the blind pilot has none and runs without the estimator.

Conventions: highway-env's (y down, heading turning toward +y); angles in rad, rates in
rad/s, speeds in m/s.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.agents.checks import require_positive

__all__ = [
    "VEHICLE_LENGTH",
    "SteeringEffectivenessEstimator",
    "delivered_steering",
    "kinematic_heading_rate",
    "kinematic_lateral_model",
]

FloatArray = NDArray[np.float64]

#: highway-env's vehicle length (m): the kinematic bicycle has lf = lr = LENGTH / 2.
VEHICLE_LENGTH = 5.0


def kinematic_lateral_model(speed: float, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact small-angle discretisation of highway-env's kinematic bicycle in lane errors.

    State ``(e [m], psi [rad], b [rad])``: lateral offset and heading relative to a straight
    lane, and the slip angle ``beta`` held during the last step; input the new ``beta``
    (held for ``dt``). ``Vehicle.step``: ``e' = v sin(psi + beta)``,
    ``psi' = v sin(beta) / (L / 2)``; linearised and integrated exactly over the step,
    ``e+ = e + v dt psi + v (dt + rho dt^2 / 2) beta``, ``psi+ = psi + rho dt beta``
    (``rho = 2 v / L``), ``b+ = beta``.
    """
    v = max(float(speed), 1.0)
    rho = 2.0 * v / VEHICLE_LENGTH
    a = np.array([[1.0, v * dt, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    b = np.array([[v * (dt + 0.5 * rho * dt * dt)], [rho * dt], [1.0]])
    return a, b


def kinematic_heading_rate(steering: float, speed: float) -> float:
    """Heading rate (rad/s) of the kinematic bicycle at road-wheel ``steering`` (rad) and
    ``speed`` (m/s): ``v sin(beta) / (L / 2)`` with ``beta = atan(tan(delta) / 2)``."""
    beta = math.atan(0.5 * math.tan(steering))
    return max(float(speed), 0.0) * math.sin(beta) / (0.5 * VEHICLE_LENGTH)


def delivered_steering(heading_rate: float, speed: float) -> float:
    """Road-wheel steering (rad) that gives ``heading_rate`` (rad/s) at ``speed`` (m/s) in
    the kinematic bicycle: the inverse of :func:`kinematic_heading_rate`
    (``beta = asin(r L / 2v)``, ``delta = atan(2 tan beta)``; ``|beta|`` capped at 1.5 rad)."""
    ratio = float(heading_rate) * 0.5 * VEHICLE_LENGTH / max(float(speed), 1e-9)
    beta = math.asin(float(np.clip(ratio, -1.0, 1.0)))
    return math.atan(2.0 * math.tan(float(np.clip(beta, -1.5, 1.5))))


class SteeringEffectivenessEstimator:
    """The steering effectiveness ``k`` (delivered over commanded road-wheel angle), online.

    Understeer (tyres at cornering slip, a low-friction surface) makes the car turn less
    than the kinematic bicycle predicts for the commanded steering: it delivers
    ``k delta`` with ``k < 1``. Each policy step gives one sample: the steering
    ``delta_a`` applied during the last step, and the steering ``delta_m =
    delivered_steering(r, v)`` its measured yaw rate ``r`` at speed ``v`` implies. ``k`` is
    their weighted least-squares ratio with exponential forgetting and a prior:

        S_aa <- lam S_aa + w delta_a^2,   S_am <- lam S_am + w delta_a delta_m,
        k = (S_am + 1 / s0^2) / (S_aa + 1 / s0^2),   lam = tau / (tau + dt)

    with ``w = (v / (sigma_r L))^2`` the inverse variance of ``delta_m`` (a yaw-rate error
    ``sigma_r`` is worth ``sigma_r L / v`` rad of steering) and the prior ``k = 1 +- s0``:
    the Bayesian estimate of ``k`` from the samples of the last ``tau`` seconds. A sample
    counts only when the heading rate the model predicts for ``delta_a`` is at least
    ``min_snr`` times ``sigma_r``: below, one sample fixes ``k`` to no better than
    +-1 / min_snr, and disturbances the model lacks (a crosswind gust, a yaw-rate bias)
    would read as an effectiveness. So straight ahead the estimate relaxes to the prior
    (``k = 1``, the pilot steers as without it), in a curve the data decide. The pilot
    commands ``delta_wanted / k``, so that the car delivers the steering it wants, at once
    for every steering (understeer scales the lateral force, it does not add to it).

    Closed form (tested): with the same sample each step (``delta_a``, ``delta_m = k
    delta_a``, weight ``w``) from zero information, ``S_aa = w delta_a^2 (1 - lam^n) /
    (1 - lam)`` and ``k_n = (k S_aa + 1/s0^2) / (S_aa + 1/s0^2)``.

    Parameters (physics, not fitted to an evaluation):

    * ``time_constant`` 1 s: the memory must be shorter than the surfaces it must tell
      apart (a 60 m friction patch at 20 m/s lasts 3 s) and long enough to average the
      yaw-rate noise: ``(tau + dt) / dt`` = 6 samples at 5 Hz; the same 1 s as the pilot's
      slip low-pass against the same sensor.
    * ``yaw_rate_sigma`` 0.05 rad/s: the yaw-rate error at a policy step the design
      assumes (the default radars': 0.057 rad/s RMSE on highway-fast, docs/driving.md).
    * ``prior_sigma`` 0.5: ``k`` between dry road (1) and half grip (0.5) at one sigma.
    * ``min_snr`` 2: a sample counts from a predicted heading rate of 0.1 rad/s (a lane
      change at 20 m/s peaks near it, a 25 m curve at 10 m/s gives 0.4 rad/s).
    * ``bounds`` (0.25, 2): the compensation amplifies the steering at most 4 x.

    Raises:
        ValueError: a non-positive time constant, sigma or SNR, or bounds not
            ``0 < low < 1 < high``.
    """

    def __init__(
        self,
        time_constant: float = 1.0,
        yaw_rate_sigma: float = 0.05,
        prior_sigma: float = 0.5,
        min_snr: float = 2.0,
        bounds: tuple[float, float] = (0.25, 2.0),
    ) -> None:
        require_positive(
            (
                ("time_constant", time_constant),
                ("yaw_rate_sigma", yaw_rate_sigma),
                ("prior_sigma", prior_sigma),
                ("min_snr", min_snr),
            )
        )
        if not 0.0 < bounds[0] < 1.0 < bounds[1]:
            raise ValueError(f"bounds must satisfy 0 < low < 1 < high, got {bounds!r}")
        self.time_constant = float(time_constant)
        self.yaw_rate_sigma = float(yaw_rate_sigma)
        self.prior_information = 1.0 / float(prior_sigma) ** 2
        self.min_snr = float(min_snr)
        self.bounds = (float(bounds[0]), float(bounds[1]))
        self.reset()

    def reset(self) -> None:
        """Forget the samples (a new episode: the prior ``k = 1``)."""
        self._s_aa = 0.0
        self._s_am = 0.0
        self.effectiveness = 1.0

    def _forget(self, dt: float) -> float:
        lam = self.time_constant / (self.time_constant + dt)
        self._s_aa *= lam
        self._s_am *= lam
        return lam

    def update(self, heading_rate: float, speed: float, applied: float, dt: float) -> float:
        """One sample: ``heading_rate`` (rad/s) and ``speed`` (m/s) measured over the last
        ``dt`` s, during which the road-wheel steering ``applied`` (rad) was commanded;
        returns the new ``k``. Below 1 m/s the yaw rate says nothing: only forgetting."""
        self._forget(dt)
        if (
            speed >= 1.0
            and math.isfinite(heading_rate)
            and math.isfinite(applied)
            and abs(kinematic_heading_rate(applied, speed)) >= self.min_snr * self.yaw_rate_sigma
        ):
            weight = (speed / (self.yaw_rate_sigma * VEHICLE_LENGTH)) ** 2
            measured = delivered_steering(heading_rate, speed)
            self._s_aa += weight * applied * applied
            self._s_am += weight * applied * measured
        return self._estimate()

    def hold(self, dt: float) -> float:
        """A step without a usable measurement: only forgetting (toward the prior over
        ``time_constant``); returns ``k``."""
        self._forget(dt)
        return self._estimate()

    def _estimate(self) -> float:
        k = (self._s_am + self.prior_information) / (self._s_aa + self.prior_information)
        self.effectiveness = float(np.clip(k, *self.bounds))
        return self.effectiveness
