"""highway-env's class-level traffic parameters, set to their pristine values for a run.

highway-env's ``IntersectionEnv._make_vehicles`` tunes the IDM model of its traffic by
assigning to the shared *class* of ``config["other_vehicles_type"]`` (``IDMVehicle`` by
default): ``DISTANCE_WANTED = 7``, ``COMFORT_ACC_MAX = 6``, ``COMFORT_ACC_MIN = -3``. It does
so at construction (highway-env resets in ``__init__``) and at every reset, and never
undoes it: every env created later in the same process (highway, merge, ...) drives its
traffic with the intersection parameters. A run then depends on what ran before it in
the process; a freshly spawned worker process starts from the class bodies' values.

RadarEgo envs leave this alone (their traffic under a seed is exactly the base env's, in
the same process). :class:`VehicleClassGuard` is for code that promises results
independent of the process, such as :func:`radar_ego_env.evaluation.run_episode`::

    with VehicleClassGuard():
        ...  # make, reset and step envs: traffic as in a fresh process
    # the classes hold again what they held before the block

An intersection env made inside the block still runs with its own tuning; it does not
leak out of the block.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

__all__ = ["PARAMETERS", "VehicleClassGuard", "guard_for_config", "pristine_values"]

#: The class attributes highway-env (1.12) assigns on a vehicle class at env reset.
PARAMETERS: tuple[str, ...] = ("DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN")

_BEHAVIOR_MODULE = "highway_env.vehicle.behavior"

#: ``{class: {name: value}}``: the class's own (``vars``) entries of :data:`PARAMETERS`;
#: a name absent from the inner dict is inherited.
ClassState = dict[type, dict[str, Any]]

_PRISTINE: ClassState | None = None


def _own_values(cls: type) -> dict[str, Any]:
    return {name: vars(cls)[name] for name in PARAMETERS if name in vars(cls)}


def pristine_values() -> ClassState:
    """highway-env's own values of :data:`PARAMETERS` on its behaviour classes.

    Read from a fresh execution of ``highway_env.vehicle.behavior`` (new class objects,
    used only to read their class bodies), so they are the values a new process starts
    with even if an intersection env already overwrote the real classes in this one.
    """
    global _PRISTINE
    if _PRISTINE is None:
        real = importlib.import_module(_BEHAVIOR_MODULE)
        spec = importlib.util.find_spec(_BEHAVIOR_MODULE)
        fresh = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(fresh)
        state: ClassState = {}
        for name, cls in vars(real).items():
            copy = vars(fresh).get(name)
            if isinstance(cls, type) and cls.__module__ == _BEHAVIOR_MODULE and copy is not None:
                state[cls] = _own_values(copy)
        _PRISTINE = state
    return {cls: dict(values) for cls, values in _PRISTINE.items()}


def _read(classes: Any) -> ClassState:
    return {cls: _own_values(cls) for cls in classes}


def _write(state: ClassState) -> None:
    for cls, values in state.items():
        for name in PARAMETERS:
            if name in values:
                setattr(cls, name, values[name])
            elif name in vars(cls):
                delattr(cls, name)


class VehicleClassGuard:
    """Context manager: highway-env's pristine traffic class attributes inside the block.

    On entry the behaviour classes get :func:`pristine_values`; on exit they get back the
    values they held before entry (whatever envs inside the block set is dropped).
    Re-entrant and nestable.

    Args:
        extra_classes: vehicle classes to guard besides highway-env's behaviour classes
            (e.g. a custom ``other_vehicles_type``); their values at construction of the
            guard count as their pristine ones.
    """

    def __init__(self, extra_classes: tuple[type, ...] = ()) -> None:
        self.pristine = pristine_values()
        for cls in extra_classes:
            self.pristine.setdefault(cls, _own_values(cls))
        self._outer: list[ClassState] = []

    def __enter__(self) -> VehicleClassGuard:
        self._outer.append(_read(self.pristine))
        _write(self.pristine)
        return self

    def __exit__(self, *exc: object) -> None:
        _write(self._outer.pop())


def guard_for_config(config: Any) -> VehicleClassGuard:
    """A guard for envs with this highway-env ``config`` (``None`` for the defaults).

    A custom ``other_vehicles_type`` class (not one of highway-env's) is guarded too.
    """
    path = config.get("other_vehicles_type") if isinstance(config, dict) else None
    if not isinstance(path, str):
        return VehicleClassGuard()
    from highway_env import utils

    cls = utils.class_from_path(path)
    return VehicleClassGuard(() if cls.__module__ == _BEHAVIOR_MODULE else (cls,))
