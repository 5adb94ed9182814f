"""highway-env's multi-agent scenarios: the env as seen from each controlled vehicle (adapter).

highway-env controls several vehicles when its config says ``controlled_vehicles: N``; its
``MultiAgentObservation`` then observes a tuple, one entry per controlled vehicle (each
entry an observation type whose ``observer_vehicle`` is that vehicle), and
``MultiAgentAction`` takes a tuple of actions. Everything else in this adapter (the radar
scene, the observation writers, the overlays) works on "the env and its ego"
(``env.unwrapped.vehicle``, ``env.unwrapped.observation_type``).
:class:`ControlledVehicleView` is the env as seen from one controlled vehicle: the same
road, world and viewer, with that vehicle as ``vehicle`` and its own observation type as
``observation_type``; so each controlled vehicle's radars, estimate writer and overlay run
through the very functions the single-agent env uses.
"""

from __future__ import annotations

from typing import Any

from highway_env.envs.common.observation import MultiAgentObservation

__all__ = [
    "ControlledVehicleView",
    "controlled_vehicle_views",
    "is_multi_agent",
    "n_controlled_vehicles",
]


class ControlledVehicleView:
    """A highway-env env as seen from its controlled vehicle number ``index``.

    ``vehicle`` is ``env.controlled_vehicles[index]``, ``observation_type`` and
    ``action_type`` that vehicle's entries of the env's ``MultiAgentObservation`` and
    ``MultiAgentAction`` (the env's own types otherwise), with their spaces; ``road``
    and every other attribute are the env's (read through, never copied: a view made
    after a reset sees the new road). ``unwrapped`` is the view itself, so the adapter's
    functions, which unwrap what they are given, keep the view.

    Args:
        env: a highway-env env (wrappers are unwrapped).
        index: the controlled vehicle, ``0 <= index < len(env.controlled_vehicles)``.
    """

    __slots__ = ("env", "index")

    def __init__(self, env: Any, index: int) -> None:
        self.env = getattr(env, "unwrapped", env)
        self.index = int(index)

    @property
    def unwrapped(self) -> ControlledVehicleView:
        """The view itself (it stands for the unwrapped env)."""
        return self

    @property
    def vehicle(self) -> Any:
        """The controlled vehicle this view is of."""
        return self.env.controlled_vehicles[self.index]

    @property
    def road(self) -> Any:
        """The env's road (all vehicles, every controlled one included)."""
        return self.env.road

    @property
    def observation_type(self) -> Any:
        """This vehicle's observation type (its entry of a ``MultiAgentObservation``)."""
        obs_type = self.env.observation_type
        if isinstance(obs_type, MultiAgentObservation):
            return obs_type.agents_observation_types[self.index]
        return obs_type

    @property
    def action_type(self) -> Any:
        """This vehicle's action type (its entry of a ``MultiAgentAction``)."""
        action_type = self.env.action_type
        agents = getattr(action_type, "agents_action_types", None)
        return action_type if agents is None else agents[self.index]

    @property
    def action_space(self) -> Any:
        """This vehicle's action space (its entry of the env's ``Tuple``)."""
        return self.action_type.space()

    @property
    def observation_space(self) -> Any:
        """This vehicle's observation space (its entry of the env's ``Tuple``)."""
        return self.observation_type.space()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def __repr__(self) -> str:
        return f"ControlledVehicleView({type(self.env).__name__}, index={self.index})"


def is_multi_agent(env: Any) -> bool:
    """Whether ``env`` observes each controlled vehicle (a ``MultiAgentObservation``)."""
    return isinstance(getattr(env, "unwrapped", env).observation_type, MultiAgentObservation)


def n_controlled_vehicles(env: Any) -> int:
    """How many vehicles ``env`` controls: built ones after a reset, else its config's."""
    base = getattr(env, "unwrapped", env)
    built = getattr(base, "controlled_vehicles", None)
    if built:
        return len(built)
    return max(1, int(base.config.get("controlled_vehicles") or 1))


def controlled_vehicle_views(env: Any) -> tuple[ControlledVehicleView, ...]:
    """One :class:`ControlledVehicleView` per controlled vehicle, in the env's order."""
    base = getattr(env, "unwrapped", env)
    return tuple(ControlledVehicleView(base, i) for i in range(len(base.controlled_vehicles)))
