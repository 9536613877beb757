"""Thermal agents under an intervention, condition by condition: what the thermal
clamping (Fig. 5 b, c) and the heat perturbation (Supp. H) both record.

Both commands run every condition (unclamped or unperturbed first, then each clamp or
kick) as ``runs`` environments of one batched environment per agent, the intervention
a transform that treats each environment's row as its condition's. Both keep the same
arrays, up to each run's first death, and the same description of the agents, so that
:func:`~neural_homeostat.experiments.analysis.results.load_thermal_clamping` and
:func:`~neural_homeostat.experiments.analysis.results.load_perturbation` read one
layout.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

import numpy as np
import torch
from torchrl.envs import Transform

from neural_homeostat.experiments.driving.agent import Agent
from neural_homeostat.experiments.driving.runner import first_episode_mask, record


def thermal_runs(agent: Agent, transforms: Sequence[Transform], n_conditions: int,
                 runs: int, steps: int, seed: int, exploration: str,
                 climate: Optional[str], bar=None, integrator: str = "rk4"
                 ) -> dict[str, np.ndarray]:
    """Records ``n_conditions * runs`` environments (condition-major) for ``steps``,
    stepped with ``integrator`` (the paper's RK4 by default).

    Returns arrays ``(C, R, T)``: ``temperature`` (true, normalised),
    ``temperature_celsius``, ``observed_temperature``, ``nutrient``, ``motor_rms`` and
    ``alive`` (False from a run's first death on; the other arrays hold NaN there).
    """
    overrides = {"climate": climate} if climate else {}
    overrides["integrator"] = integrator
    env = agent.make_env(n_conditions * runs, seed=seed, transforms=transforms,
                         **overrides)
    torch.manual_seed(seed)
    rec = record(env, agent.policy(exploration), steps, bar)
    env.close()
    names = list(agent.interoception_names)
    ti, ni = names.index("temperature"), names.index("nutrient")
    alive = first_episode_mask(rec["done"])  # the ending step still belongs to it
    arrays = {"temperature": rec["interoception"][..., ti],
              "temperature_celsius": rec["temperature_celsius"],
              "observed_temperature": rec["observed"][..., ti],
              "nutrient": rec["interoception"][..., ni],
              "motor_rms": rec["motor_rms"]}
    out = {}
    for key, value in arrays.items():
        value = np.where(alive, value.astype(np.float64), np.nan)
        out[key] = value.T.reshape(n_conditions, runs, steps)
    out["alive"] = alive.T.reshape(n_conditions, runs, steps)
    return out


def thermal_conditions(agents: Sequence[Agent],
                       transform: Callable[[Agent], Transform], n_conditions: int,
                       runs: int, steps: int, seed: int, exploration: str,
                       climate: Optional[str], bar=None, integrator: str = "rk4"
                       ) -> dict[str, np.ndarray]:
    """:func:`thermal_runs` of every agent, its intervention ``transform(agent)``;
    the arrays ``(C, A * R, T)`` hold agent ``a``'s runs at ``a * R`` to ``(a + 1) * R``
    (:func:`agent_fields`' ``agent`` names each column's agent)."""
    parts = [thermal_runs(agent, [transform(agent)], n_conditions, runs, steps, seed,
                          exploration, climate, bar, integrator) for agent in agents]
    return {k: np.concatenate([p[k] for p in parts], axis=1) for k in parts[0]}


def agent_fields(agents: Sequence[Agent], runs: int) -> dict[str, Any]:
    """The arrays that describe the agents beside :func:`thermal_conditions`' data:
    ``agent`` (each run's agent index), ``setpoint_celsius`` and
    ``temperature_range_celsius`` (of the first agent's task; the agents share one
    task) and ``agents`` (their sources)."""
    task = agents[0].task_config
    return {"agent": np.repeat(np.arange(len(agents)), runs),
            "setpoint_celsius": np.asarray((task.temperature_low
                                            + task.temperature_high) / 2),
            "temperature_range_celsius": np.asarray([task.temperature_low,
                                                     task.temperature_high]),
            "agents": np.asarray([str(a.source) for a in agents])}


__all__ = ["agent_fields", "thermal_conditions", "thermal_runs"]
