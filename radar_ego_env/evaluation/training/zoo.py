"""Read an rl-zoo3 hyperparameter file for ``radar-ego train --zoo FILE``: one source for both.

The package ships ``hyperparams/ppo.yml`` (:data:`SHIPPED`), the file of the trained-agent
matrix (docs/agents.md). ``rl_zoo3.train --conf-file`` and ``radar-ego train --zoo`` read the
same entry: the hyperparameters, ``n_envs``, ``n_timesteps``, ``normalize``, the
``env_kwargs`` (``config`` and the RadarEgo settings), the driving conditions of its
:class:`~radar_ego_env.evaluation.conditions.DrivingConditions` ``env_wrapper`` and the
reward (:class:`~radar_ego_env.evaluation.training.rewards.LaneCentringReward` listed there:
``"lane-centring"``; ``ComfortLaneCentringReward``: ``"lane-centring-comfort"``).
"""

from __future__ import annotations

import ast
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["SHIPPED", "ZooEntry", "read_zoo_file"]

SHIPPED = "ppo.yml"
"""``--zoo ppo.yml`` (a bare name) reads the shipped file of that name."""

_WRAPPER = "radar_ego_env.evaluation.conditions.DrivingConditions"
_REWARDS = {
    "radar_ego_env.evaluation.training.rewards.LaneCentringReward": "lane-centring",
    "radar_ego_env.evaluation.training.rewards.ComfortLaneCentringReward": "lane-centring-comfort",
}
_NOT_CONSTRUCTOR = ("n_envs", "n_timesteps", "normalize", "env_wrapper", "env_kwargs", "policy")


class ZooEntry(dict):
    """The settings of one env's entry: keys ``hyperparameters``, ``config``, ``env_kwargs``
    (the RadarEgo settings besides ``config``), ``conditions``, ``reward``, ``normalize``,
    ``n_envs``, ``timesteps`` (``None`` where the file says nothing)."""


def _policy_kwargs(text: Any) -> Any:
    """rl-zoo3 writes ``policy_kwargs`` as Python source (``"dict(net_arch=...)"``)."""
    if not isinstance(text, str):
        return text
    tree = ast.parse(text, mode="eval").body
    if not (isinstance(tree, ast.Call) and getattr(tree.func, "id", None) == "dict"):
        raise ValueError(f"policy_kwargs must be dict(...), got {text!r}")

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "dict":
            return {k.arg: value(k.value) for k in node.keywords}
        return ast.literal_eval(node)

    return value(tree)


def read_zoo_file(path: str | Path, env_id: str) -> ZooEntry:
    """The entry of ``env_id`` (``RadarEgo/<id>`` or the base id) in the rl-zoo3 file ``path``.

    Raises:
        ValueError: the file is missing or has no entry for the env, or a wrapper other
            than the driving conditions (one line).
    """
    import yaml

    from radar_ego_env.evaluation.loop.rollout import base_env_id

    text_path = Path(path)
    if not text_path.is_file() and str(path) == SHIPPED:
        text = resources.files(__package__).joinpath(f"hyperparams/{SHIPPED}").read_text()
    elif text_path.is_file():
        text = text_path.read_text()
    else:
        raise ValueError(f"--zoo: no such file {path}")
    entries = yaml.safe_load(text) or {}
    base = base_env_id(env_id)
    entry = entries.get(f"RadarEgo/{base}", entries.get(base))
    if entry is None:
        raise ValueError(
            f"--zoo {path} has no entry for RadarEgo/{base} (it has {', '.join(entries)})"
        )
    conditions: list[str] = []
    reward = "scenario"
    for wrapper in entry.get("env_wrapper") or []:
        ((name, kwargs),) = (wrapper if isinstance(wrapper, dict) else {wrapper: {}}).items()
        if name in _REWARDS:
            reward = _REWARDS[name]
        elif name == _WRAPPER:
            conditions += list((kwargs or {}).get("conditions") or [])
        else:
            known = ", ".join([_WRAPPER, *_REWARDS])
            raise ValueError(f"--zoo: radar-ego train applies {known}, not {name}")
    hyperparameters = {k: v for k, v in entry.items() if k not in _NOT_CONSTRUCTOR}
    if "policy_kwargs" in hyperparameters:
        hyperparameters["policy_kwargs"] = _policy_kwargs(hyperparameters["policy_kwargs"])
    env_kwargs = dict(entry.get("env_kwargs") or {})
    timesteps = entry.get("n_timesteps")
    return ZooEntry(
        hyperparameters=hyperparameters,
        config=env_kwargs.pop("config", None),
        env_kwargs=env_kwargs,
        conditions=tuple(conditions),
        normalize=bool(entry.get("normalize", False)),
        reward=reward,
        n_envs=entry.get("n_envs"),
        timesteps=None if timesteps is None else int(float(timesteps)),
    )
