"""Behaviour of one agent over a long stretch (SPEC 6; Fig. 3 bottom, Fig. 5 a).

    python -m neural_homeostat.experiments.trace run=runs/.../12-00-00_trp_shaped
    python -m neural_homeostat.experiments.trace run=PATH steps=40000 seed=1

One environment runs ``steps`` control steps (the paper's 40,000 by default, about
2 minutes on one laptop core). A death resets the environment and the trace goes on;
the figure marks each death. Writes into ``out``:

- ``trace.npz``: per step the true interoception, the torso position, the meals per
  colour, the actions, their motor RMS, the reward, the episode ends, and for the
  thermal task the core temperature in Celsius (see
  :func:`~neural_homeostat.experiments.analysis.results.load_trace`);
- ``meals.csv``: one row per ball eaten (step, colour, position);
- ``trace.png``: the trajectory with meals marked by colour, and the interoception over
  time (temperature in Celsius for the thermal task).
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results
from neural_homeostat.experiments.driving.agent import load_agent
from neural_homeostat.experiments.driving.runner import record

FIGURE_FILE = "trace.png"


@dataclasses.dataclass
class TraceConfig:
    """One agent's interoception and trajectory over a long run."""

    run: str = "???"
    """A run directory or a checkpoint file."""
    steps: int = 40000
    """Control steps to record (20 per second of simulated time)."""
    seed: int = 0
    """Seed of the environment and of the action sampling."""
    exploration: str = "random"
    """random (sampled actions), mean or mode."""
    integrator: str = "rk4"
    """MuJoCo's integrator of the environments (``env.physics.integrator``'s names):
    rk4, the paper's physics, whatever the agent trained on."""
    out: str = "results/trace"
    """Output folder."""
    progress: bool = True
    """Show a progress bar."""


def meals_table(trace: dict[str, np.ndarray], kinds: Sequence[str]) -> pd.DataFrame:
    """One row per ball eaten: step, colour and the torso position, in metres.

    ``trace`` holds ``eaten`` (T, n_kinds) and ``torso_xy`` (T, 2)."""
    eaten, xy = trace["eaten"], trace["torso_xy"]
    rows = []
    for t, k in zip(*np.nonzero(eaten)):
        for _ in range(int(eaten[t, k])):
            rows.append({"step": int(t), "kind": kinds[k],
                         "x": float(xy[t, 0]), "y": float(xy[t, 1])})
    return pd.DataFrame(rows, columns=["step", "kind", "x", "y"])


def run_trace(cfg: TraceConfig) -> dict[str, Any]:
    """Records the trace of ``cfg.run``; writes and returns it."""
    common.positive("steps", cfg.steps)
    clock = common.Stopwatch()
    agent = load_agent(cfg.run)
    out = common.prepare_out(cfg.out)
    env = agent.make_env(1, seed=cfg.seed, integrator=cfg.integrator)
    torch.manual_seed(cfg.seed)
    with common.progress(cfg.steps, f"trace {agent.name}", cfg.progress) as bar:
        raw = record(env, agent.policy(cfg.exploration), cfg.steps, bar)
    arena = float(agent.task_config.wall_distance) - 0.5
    food_xy, food_kind = env.base_env.food_xy[0], env.base_env.task.food_kind
    env.close()
    trace = {key: value[:, 0] for key, value in raw.items()}
    trace.update(
        kinds=np.asarray(agent.kinds), interoception_names=np.asarray(
            agent.interoception_names), task=np.asarray(agent.task),
        reward_name=np.asarray(agent.reward.name), arena_half_width=np.asarray(arena),
        final_food_xy=food_xy, food_kind=food_kind)
    if agent.task == "thermal":
        trace["temperature_range_celsius"] = np.asarray(
            [agent.task_config.temperature_low, agent.task_config.temperature_high])
    np.savez_compressed(out / results.TRACE_FILE, **trace)
    meals_table(trace, agent.kinds).to_csv(out / results.MEALS_FILE, index=False)
    data = results.load_trace(out)
    plots.save(plots.trace_figure(data), out / FIGURE_FILE)
    deaths = int(trace["done"].sum())
    common.write_command(out, "trace", cfg, clock.seconds, [agent], deaths=deaths)
    return data


def main(argv: Sequence[str]) -> None:
    cfg = common.check_options(parse_args(TraceConfig, argv))
    common.single_thread()
    data = run_trace(cfg)
    meals = data["meals"]["kind"].value_counts().to_dict()
    print(f"{data['task']}/{data['reward_name']}: {len(data['done'])} steps, "
          f"{int(data['done'].sum())} death(s), meals {meals or 'none'}")
    print(f"results: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
