"""Test runs of a trained agent (SPEC 6): episodes with stochastic actions, capped.

    python -m neural_homeostat.experiments.evaluate run=runs/2025-01-01/12-00-00_trp_shaped
    python -m neural_homeostat.experiments.evaluate run=PATH episodes=10 max_steps=60000

``run`` is a run directory or a checkpoint file. All episodes run together in one
batched environment; each counts until its first end (death, physics error or the
cap), exactly as the in-training evaluation
(:func:`neural_homeostat.training.evaluate.evaluate`) does. Writes into ``out``:

- ``eval.json``: the ``eval/`` statistics (mean/median/min/max of length and return,
  mean ||x^i||, balls eaten per colour, how episodes ended) and every episode;
- ``episodes.csv``: one row per episode; ``stats.csv``: the table printed at the end;
- ``eval.png``: episode lengths and meals per episode;
- ``command.json``: the arguments and the wall time.

A surviving agent makes every episode run to the cap: 10 x 60,000 steps take about
14 minutes on one core (measured: 2 minutes for an untrained agent, whose episodes end
near 7,000 steps); ``max_steps`` sets the cap.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results
from neural_homeostat.experiments.driving.agent import load_agent
from neural_homeostat.training import EvalResult, run_episodes

FIGURE_FILE = "eval.png"


@dataclasses.dataclass
class EvaluateConfig:
    """Test episodes of a trained agent: statistics as a table, JSON and a figure."""

    run: str = "???"
    """A run directory or a checkpoint file."""
    episodes: int = 10
    """Test episodes, run together in one batched environment."""
    max_steps: int = 60000
    """Cap on an episode, in control steps (the paper's 60,000)."""
    seed: int = 0
    """Seed of the environments and of the action sampling."""
    exploration: str = "random"
    """random (sampled actions, the paper's), mean or mode."""
    integrator: str = "rk4"
    """MuJoCo's integrator of the environments (``env.physics.integrator``'s names):
    rk4, the paper's physics, whatever the agent trained on."""
    out: str = "results/evaluate"
    """Output folder."""
    progress: bool = True
    """Show a progress bar."""


class _Ticking(TensorDictModuleBase):
    """The policy, ticking a progress bar once per batched step."""

    def __init__(self, policy: TensorDictModuleBase, bar) -> None:
        super().__init__()
        self.policy, self.bar = policy, bar
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.bar.update(1)
        return self.policy(tensordict)


def stats_table(result: EvalResult) -> pd.DataFrame:
    """Mean, median, min and max of the per-episode statistics (rows) over episodes."""
    columns = {"length": result.lengths, "return": result.returns,
               "intero_norm": result.intero_norm}
    for k, kind in enumerate(result.kinds):
        columns[f"eaten_{kind}"] = result.eaten[:, k]
    rows = {name: {"mean": float(np.mean(v)), "median": float(np.median(v)),
                   "min": float(np.min(v)), "max": float(np.max(v))}
            for name, v in columns.items()}
    return pd.DataFrame.from_dict(rows, orient="index")


def evaluate_agent(cfg: EvaluateConfig) -> dict[str, Any]:
    """Runs the test episodes of ``cfg.run``; writes and returns the results."""
    common.positive("episodes", cfg.episodes)
    common.positive("max_steps", cfg.max_steps)
    clock = common.Stopwatch()
    agent = load_agent(cfg.run)
    out = common.prepare_out(cfg.out)
    env = agent.make_env(cfg.episodes, seed=cfg.seed, max_episode_steps=cfg.max_steps,
                         integrator=cfg.integrator)
    torch.manual_seed(cfg.seed)
    with common.progress(cfg.max_steps, f"evaluate {agent.name}", cfg.progress) as bar:
        result = run_episodes(env, _Ticking(agent.policy(cfg.exploration), bar),
                              cfg.max_steps, agent.kinds,
                              agent.task_config.viability_bound)
    env.close()
    payload = {"agent": str(agent.source), "task": agent.task,
               "reward": agent.reward.name, "iteration": agent.iteration,
               "episodes_run": cfg.episodes, "max_steps": cfg.max_steps,
               "exploration": cfg.exploration, "integrator": cfg.integrator,
               "seed": cfg.seed,
               "metrics": result.metrics(), "episodes": result.episodes()}
    common.write_json(out / results.EVAL_FILE, payload)
    episodes = pd.DataFrame([{**{k: v for k, v in e.items() if k != "eaten"},
                              **{f"eaten_{k}": n for k, n in e["eaten"].items()}}
                             for e in result.episodes()])
    episodes.index.name = "episode"
    episodes.to_csv(out / results.EPISODES_FILE)
    table = stats_table(result)
    table.to_csv(out / results.STATS_FILE, index_label="statistic")
    plots.save(plots.eval_figure(results.load_eval(out)), out / FIGURE_FILE)
    common.write_command(out, "evaluate", cfg, clock.seconds, [agent])
    return payload


def main(argv: Sequence[str]) -> None:
    cfg = common.check_options(parse_args(EvaluateConfig, argv))
    common.single_thread()
    payload = evaluate_agent(cfg)
    data = results.load_eval(cfg.out)
    m = payload["metrics"]
    print(f"{payload['task']}/{payload['reward']} iteration {payload['iteration']}: "
          f"{cfg.episodes} episodes capped at {cfg.max_steps} steps; deaths "
          f"{m['eval/deaths']:.0f}, physics errors {m['eval/physics_errors']:.0f}, "
          f"capped {m['eval/capped']:.0f}")
    print(data["stats"].to_string(float_format=lambda v: f"{v:.4g}"))
    print(f"results: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
