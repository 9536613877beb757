"""Heat perturbation of a thermal agent (Supp. H): does it return to the setpoint?

    python -m neural_homeostat.experiments.perturbation run=THERMAL_RUN
    python -m neural_homeostat.experiments.perturbation run=PATH delta_celsius=[3,-3] at_step=1500

Each condition adds (or removes) heat from the body once, ``at_step`` control steps
into the run, through
:class:`~neural_homeostat.experiments.driving.transforms.HeatPerturbation`; the
unperturbed condition runs beside them. ``delta_celsius`` gives the size of each kick
as the change of core temperature it causes at once (joules = delta x the body's heat
capacity, 714.78 J/K by default); the joules are recorded too. ``runs`` runs per condition and
agent, ``steps`` control steps each, all batched in one environment (the default,
3 x 5 runs x 4,000 steps, takes a minute or two on a laptop). Writes into ``out``:

- ``perturbation.npz``: real temperature (normalised and in Celsius), nutrient and
  motor RMS per condition, run and step (NaN after a run's death);
- ``perturbation.csv``: per condition the temperature just before and after the kick,
  at the end, and the share of the kick undone by the end;
- ``perturbation.png``: temperature against time with the kick and the setpoint marked,
  and motor activity.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.composer.tasks.thermal import heat_model
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results
from neural_homeostat.experiments.driving.agent import Agent, load_agents
from neural_homeostat.experiments.driving.thermal import agent_fields, thermal_conditions
from neural_homeostat.experiments.driving.transforms import HeatPerturbation

FIGURE_FILE = "perturbation.png"


@dataclasses.dataclass
class PerturbationConfig:
    """Heat added to or removed from a thermal agent's body mid-episode."""

    run: str = "???"
    """One or more thermal run directories or checkpoints, comma-separated."""
    delta_celsius: Tuple[float, ...] = (2.0, -2.0)
    """Each condition's kick, as the immediate change of core temperature in Celsius."""
    at_step: int = 1000
    """Control step of the run after which the heat is added."""
    runs: int = 5
    """Runs per condition and agent."""
    steps: int = 4000
    """Control steps per run (200 s)."""
    climate: Optional[str] = None
    """random, cloudy or sunny; None keeps the agents' training setting."""
    seed: int = 0
    """Seed of the environments and of the action sampling."""
    exploration: str = "random"
    """random (sampled actions), mean or mode."""
    integrator: str = "rk4"
    """MuJoCo's integrator of the environments (``env.physics.integrator``'s names):
    rk4, the paper's physics, whatever the agent trained on."""
    out: str = "results/perturbation"
    """Output folder."""
    progress: bool = True
    """Show a progress bar."""


def condition_label(delta: float) -> str:
    if delta == 0:
        return "unperturbed"
    return f"{'heated' if delta > 0 else 'cooled'} ({delta:+.1f} C)"


def perturbation(cfg: PerturbationConfig) -> dict[str, Any]:
    """Runs the perturbation conditions on ``cfg.run``; writes and returns the data."""
    common.positive("runs", cfg.runs)
    common.positive("steps", cfg.steps)
    if not 1 <= cfg.at_step < cfg.steps:
        raise ValueError(f"at_step must lie in [1, steps), got {cfg.at_step}")
    clock = common.Stopwatch()
    agents = load_agents(cfg.run, task="thermal")
    out = common.prepare_out(cfg.out)
    deltas = [0.0, *[float(d) for d in cfg.delta_celsius]]
    capacity = float(heat_model(agents[0].task_config).heat_capacity)
    joules = np.asarray(deltas) * capacity

    def kick(_agent: Agent) -> HeatPerturbation:
        """Condition ``c``'s runs get ``joules[c]`` at ``at_step``."""
        return HeatPerturbation(cfg.at_step, np.repeat(joules, cfg.runs))

    with common.progress(cfg.steps * len(agents), "perturbation", cfg.progress) as bar:
        arrays = thermal_conditions(agents, kick, len(deltas), cfg.runs, cfg.steps,
                                    cfg.seed, cfg.exploration, cfg.climate, bar,
                                    cfg.integrator)
    np.savez_compressed(
        out / results.PERTURBATION_FILE, **arrays, delta_celsius=np.asarray(deltas),
        joules=joules, labels=np.asarray([condition_label(d) for d in deltas]),
        at_step=np.asarray(cfg.at_step), heat_capacity=np.asarray(capacity),
        **agent_fields(agents, cfg.runs))
    data = results.load_perturbation(out)
    results.perturbation_summary(data).to_csv(out / results.PERTURBATION_TABLE, index=False)
    plots.save(plots.perturbation_figure(data), out / FIGURE_FILE)
    common.write_command(out, "perturbation", cfg, clock.seconds, agents)
    return data


def main(argv: Sequence[str]) -> None:
    cfg = common.check_options(parse_args(PerturbationConfig, argv))
    common.single_thread()
    data = perturbation(cfg)
    print(results.perturbation_summary(data).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"results: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
