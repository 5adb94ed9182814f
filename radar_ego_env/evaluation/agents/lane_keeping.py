"""``--policy lane-keeping``: LQR state feedback for ``lane-keeping-v0`` (docs/controllers.md).

:class:`LaneKeepingController` steers on the lane errors and the (estimated) lateral speed
and yaw rate, gains from :func:`lane_keeping_model`, the linearised dynamic bicycle of
highway-env's ``BicycleVehicle``. Re-exported by :mod:`radar_ego_env.evaluation.agents.controllers`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.agents.lqr import lqr_gain, to_unit, wrap_angle, zero_order_hold

__all__ = ["LaneKeepingController", "lane_keeping_model"]

FloatArray = NDArray[np.float64]


def lane_keeping_model(
    speed: float,
    mass: float = 1.0,
    inertia: float = 1.0 / 12.0 * (5.0**2 + 2.0**2),
    front: float = 2.5,
    rear: float = 2.5,
    cornering_front: float = 15.0,
    cornering_rear: float = 15.0,
) -> tuple[FloatArray, FloatArray]:
    """Continuous lateral model ``x' = A x + B delta`` of highway-env's ``BicycleVehicle``.

    State ``(e [m], psi [rad], v [m/s], r [rad/s])``: lateral offset and heading relative
    to a straight lane, lateral speed and yaw rate (highway-env's signs). Linearising the
    tyre forces of ``BicycleVehicle.derivative_func`` (Rajamani 2011, *Vehicle Dynamics
    and Control*, eqs. 2.21-2.28: ``F_yf = 2 C_f (delta - (v + a r) / u)``,
    ``F_yr = -2 C_r (v - b r) / u``) at longitudinal speed ``u``::

        e'   = u psi + v
        psi' = r
        v'   = -2 (C_f + C_r) / (m u) v - (u + 2 (a C_f - b C_r) / (m u)) r + 2 C_f / m delta
        r'   = -2 (a C_f - b C_r) / (I u) v - 2 (a^2 C_f + b^2 C_r) / (I u) r + 2 a C_f / I delta

    The defaults are ``BicycleVehicle``'s (mass 1 kg, ``I = m (L^2 + W^2) / 12``,
    ``a = b = L / 2``, friction 15 N/rad). (highway-env's own ``lateral_lpv_structure``
    writes ``C_f a / I`` for the yaw input; its simulated ``derivative_func`` has ``2 a C_f
    / I``, which is what the controller must match.)
    """
    u = max(float(speed), 1.0)
    m, i_z, a, b = float(mass), float(inertia), float(front), float(rear)
    cf, cr = float(cornering_front), float(cornering_rear)
    yaw_coupling = a * cf - b * cr
    a_matrix = np.array(
        [
            [0.0, u, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -2 * (cf + cr) / (m * u), -u - 2 * yaw_coupling / (m * u)],
            [0.0, 0.0, -2 * yaw_coupling / (i_z * u), -2 * (a * a * cf + b * b * cr) / (i_z * u)],
        ]
    )
    b_matrix = np.array([[0.0], [0.0], [2 * cf / m], [2 * a * cf / i_z]])
    return a_matrix, b_matrix


class LaneKeepingController:
    """LQR state feedback for ``lane-keeping-v0`` on the lane errors, lateral speed, yaw rate.

    Reads the observation dict: ``state`` = (y, heading, lateral speed, yaw rate) and
    ``reference_state`` = (y - lateral offset, lane heading, 0, 0); the errors are
    ``e = state[0] - reference[0]`` (m, the lane-relative offset), ``psi = state[1] -
    reference[1]`` (rad), and ``v = state[2]``, ``r = state[3]`` which a ``RadarEgo`` env
    replaces with the radar estimate. ``derivative`` is never read.

    Law: ``delta = delta_ss - K (x - x_ss)`` with ``K`` the discrete LQR gain (zero-order
    hold at the policy step) of :func:`lane_keeping_model` at ``speed``, costs
    ``(e / 0.5 m)^2 + (psi / 0.1 rad)^2 + (v / 1 m/s)^2 + (r / 0.5 rad/s)^2 + (delta / 0.1
    rad)^2``; ``(x_ss, delta_ss)`` is the model's steady state on a curve of the lane's
    heading rate (difference of ``reference[1]`` over a step, low-passed), so the sine lane
    is followed without a standing offset.

    Args:
        speed: the car's longitudinal speed, m/s (lane-keeping-v0 spawns at 8.3 m/s and has
            no longitudinal control; its observation carries no speed).
        q: diagonal state costs (e, psi, v, r); r_steering: steering cost.
        curvature_time_constant: s, low-pass of the lane heading rate.
        ego_motion: ``"measured"`` (default: ``state[2]``, ``state[3]``, the estimate in a
            RadarEgo env) or ``"model"`` (the *blind* arm: the lateral speed and yaw rate
            its own linear model predicts from the last state and steering command,
            ``x+ = A_d x + B_d delta``, zero at reset; the lane errors still from the
            observation).
    """

    SETTLE_TIME = 6.0
    """s: lane-keeping-v0 starts 4 m off its first lane and switches to the sine lane after
    about 4 s; control metrics are meaningful after this (``control_metrics(skip_steps=)``)."""

    def __init__(
        self,
        speed: float = 8.3,
        q: tuple[float, float, float, float] = (1 / 0.5**2, 1 / 0.1**2, 1.0, 1 / 0.5**2),
        r_steering: float = 1 / 0.1**2,
        curvature_time_constant: float = 0.5,
        ego_motion: str = "measured",
    ) -> None:
        if ego_motion not in ("measured", "model"):
            raise ValueError(f"ego_motion must be 'measured' or 'model', got {ego_motion!r}")
        self.ego_motion = ego_motion
        if not np.isfinite(speed) or speed <= 0:
            raise ValueError(f"speed must be positive, got {speed!r}")
        self.speed = float(speed)
        self.q = np.diag(np.asarray(q, dtype=float))
        self.r_steering = float(r_steering)
        self.curvature_time_constant = float(curvature_time_constant)
        self._env: gym.Env | None = None
        self.gain: FloatArray | None = None

    def reset(self, env: gym.Env, seed: int) -> None:
        """Compute the gain for ``env``'s policy step and steering range."""
        base = env.unwrapped
        action_type = getattr(base, "action_type", None)
        self._steering_range = tuple(getattr(action_type, "steering_range", (-1.047, 1.047)))
        self._dt = 1.0 / float(base.config["policy_frequency"])
        a, b = lane_keeping_model(self.speed)
        self._a, self._b = a, b
        ad, bd = zero_order_hold(a, b, self._dt)
        self.gain = lqr_gain(ad, bd, self.q, np.array([[self.r_steering]]))[0]
        self._env = env
        self._previous_lane_heading: float | None = None
        self._lane_rate = 0.0
        self._ad, self._bd = ad, bd
        self._predicted = np.zeros(2)  # (v m/s, r rad/s) the model predicts for this step

    def _steady_state(self, lane_rate: float) -> tuple[FloatArray, float]:
        """(x_ss, delta_ss) of the linear model turning at ``lane_rate`` (rad/s)."""
        # v' = 0, r' = 0 with r = lane_rate: two equations in (v, delta)
        a, b = self._a, self._b
        lhs = np.array([[a[2, 2], b[2, 0]], [a[3, 2], b[3, 0]]])
        rhs = -np.array([a[2, 3], a[3, 3]]) * lane_rate
        v_ss, delta_ss = np.linalg.solve(lhs, rhs)
        psi_ss = -v_ss / self.speed  # e' = u psi + v = 0
        return np.array([0.0, psi_ss, v_ss, lane_rate]), float(delta_ss)

    def act(self, observation: Any) -> FloatArray:
        """``[steering]`` in [-1, 1]."""
        if self._env is None or self.gain is None:
            raise RuntimeError("LaneKeepingController.act called before reset")
        state = np.asarray(observation["state"], dtype=float).ravel()
        reference = np.asarray(observation["reference_state"], dtype=float).ravel()
        lane_heading = float(reference[1])
        if self._previous_lane_heading is not None:
            change = wrap_angle(lane_heading - self._previous_lane_heading)
            if abs(change) < 0.2:  # larger: the env switched to its next reference lane
                alpha = self._dt / (self._dt + self.curvature_time_constant)
                self._lane_rate += alpha * (change / self._dt - self._lane_rate)
        self._previous_lane_heading = lane_heading
        psi = wrap_angle(state[1] - lane_heading)
        v, r = (state[2], state[3]) if self.ego_motion == "measured" else self._predicted
        x = np.array([state[0] - reference[0], psi, v, r])
        x_ss, delta_ss = self._steady_state(self._lane_rate)
        delta = delta_ss - float(self.gain @ (x - x_ss))
        applied = float(np.clip(delta, *self._steering_range))
        self._predicted = (self._ad @ x + self._bd[:, 0] * applied)[2:]
        return np.array([to_unit(delta, self._steering_range)], dtype=np.float32)
