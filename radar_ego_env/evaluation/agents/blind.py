"""The *blind* arm: the same controller without ego-motion feedback.

``evaluate --arms truth,radar,blind`` drives every episode a third time with the policy's
own model in place of the measured ego motion, on the truth env (so the lane camera,
traffic and conditions are those of the other arms). What each built-in policy uses
instead of the measurement (:data:`BLIND_SOURCES`):

* ``pilot``: slip and yaw rate from its kinematic bicycle and its last steering command
  (``beta = atan(tan(delta) / 2)``, ``r = v sin(beta) / (L / 2)``); speed as wheel
  odometry gives it (the magnitude of the true velocity); through a lane-camera dropout
  it dead-reckons its lane offset with these. On highway-env's kinematic car without
  exogenous disturbances this is exactly the truth, so the blind arm drives as the truth
  arm does (tested).
* ``lane-keeping``: lateral speed and yaw rate predicted by its linear dynamic bicycle
  from the last state and steering command (zero at reset).

Other policies (meta-action ``controller``, ``idle``, ``random``, a ``model.zip``) have
no model of their own motion to drive on; the blind arm is refused for them.
"""

from __future__ import annotations

from radar_ego_env.evaluation.agents.policies import Policy

__all__ = ["BLIND_SOURCES", "blind_policy", "check_blind_supported"]

BLIND_SOURCES: dict[str, str] = {
    "pilot": "own kinematic model: slip and yaw rate of its last steering command; "
    "speed from wheel odometry",
    "lane-keeping": "own linear dynamic bicycle: lateral speed and yaw rate predicted from "
    "its last state and steering command",
}
"""What each policy that has a blind arm uses in place of the measured ego motion."""


def check_blind_supported(policy: str) -> None:
    """Raise ``ValueError`` (one line) unless ``policy`` has a blind arm."""
    if policy not in BLIND_SOURCES:
        raise ValueError(
            f"the blind arm needs a policy with a model of its own motion "
            f"({', '.join(BLIND_SOURCES)}); {policy!r} has none"
        )


def blind_policy(policy: str, target_speed: float | None = None) -> Policy:
    """The policy ``policy`` driving on its own model (:data:`BLIND_SOURCES`);
    ``target_speed`` m/s as :func:`~radar_ego_env.evaluation.agents.policies.make_policy`."""
    check_blind_supported(policy)
    from radar_ego_env.evaluation.agents.controllers import LaneKeepingController, PilotController
    from radar_ego_env.evaluation.agents.policies import check_target_speed

    check_target_speed(policy, target_speed)
    if policy == "pilot":
        speed = {} if target_speed is None else {"target_speed": float(target_speed)}
        return PilotController(ego_motion="model", **speed)
    return LaneKeepingController(ego_motion="model")
