"""Clamped interoception: what the agent does when it believes its state is fixed.

    python -m neural_homeostat.experiments.clamping run=RUN_A,RUN_B,RUN_C      # TRP
    python -m neural_homeostat.experiments.clamping run=THERMAL_RUN            # thermal

The protocol follows the agents' task (``protocol=auto``); the results of several
agents are kept apart and averaged. The policy reads clamped values through
:class:`~neural_homeostat.experiments.driving.transforms.ClampInteroception` while
the body's true state keeps evolving and still decides death.

**TRP (Fig. 4, SPEC 6).** Both nutrients the policy sees are held at each point of a
``grid`` x ``grid`` lattice over [-1, 1]^2. A trial starts with the walker at the
origin and ``n_blue`` blue and ``n_red`` red balls on a circle of ``radius`` metres at
uniform random angles; it ends at the first ball eaten (its colour is recorded) or
after ``max_steps`` control steps. ``trials`` trials per cell and agent run batched,
``batch`` at a time. Writes ``trp_trials.csv`` (one row per trial),
``trp_clamping.npz`` (P(any meal) and P(colour) per cell, per agent and averaged) and
``trp_clamping.png`` (heat maps of P(any) and of P(red) - P(blue)). If two colours are
eaten in the same step, the trial counts for each in proportion.

The paper's protocol is ``grid=11 trials=100``: 12,100 trials of up to 300 steps, at
most 3.6 million steps per agent, a little over an hour per agent on one core. The
default ``trials=10`` takes a tenth of that: 7 minutes per agent at worst (measured
with an agent that never eats, on one shared core of a 2-core machine), less when
the agent eats early. ``workers=N`` shares the trials among N processes (each starts
in about 10 s), e.g. ``workers=4`` on a 4-core laptop for the full protocol.

**Thermal (Fig. 5 b, c).** The temperature the policy sees is held at each of
``values`` (0.2 "over-heat", -0.2 "freezing") while the real temperature evolves;
``runs`` runs of ``steps`` control steps per condition, beside as many unclamped runs.
Writes ``thermal_clamping.npz`` (real temperature, normalised and in Celsius, and the
motor activity, the root mean square of the 8 motor actions, per condition, run and
step; steps after a run's death are masked), ``thermal_clamping.csv`` (per-condition
summary) and ``thermal_clamping.png``. The default (3 x 10 runs of 4,000 steps, all in
one batched environment) takes about 2.5 minutes on one core.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Optional, Sequence, Tuple

import numpy as np
import pandas as pd
import torch

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import plots, results
from neural_homeostat.experiments.driving.agent import Agent, AgentError, load_agents
from neural_homeostat.experiments.driving.runner import Stepper
from neural_homeostat.experiments.driving.thermal import agent_fields, thermal_conditions
from neural_homeostat.experiments.driving.transforms import ClampInteroception

TRP_FIGURE, THERMAL_FIGURE = "trp_clamping.png", "thermal_clamping.png"
END_MEAL, END_TIMEOUT, END_DEATH = "meal", "timeout", "death"


@dataclasses.dataclass
class ClampingConfig:
    """Clamped-interoception experiments: the TRP grid (Fig. 4) or thermal (Fig. 5 b, c)."""

    run: str = "???"
    """One or more run directories or checkpoints, comma-separated, all of one task."""
    protocol: str = "auto"
    """auto (from the agents' task), trp or thermal."""
    grid: int = 11
    """TRP: clamp values per axis, evenly spaced over [-1, 1]."""
    trials: int = 10
    """TRP: trials per grid cell and agent (the paper: 100)."""
    max_steps: int = 300
    """TRP: control steps before a trial without a meal ends."""
    radius: float = 5.0
    """TRP: distance of the balls from the walker at the start, in metres."""
    n_blue: int = 6
    """TRP: blue balls in a trial."""
    n_red: int = 6
    """TRP: red balls in a trial."""
    batch: int = 128
    """TRP: trials stepped together in one batched environment (per worker)."""
    workers: int = 1
    """TRP: processes sharing the trials (one per free core; 1 runs in this process)."""
    values: Tuple[float, ...] = (0.2, -0.2)
    """Thermal: clamped (normalised) temperatures, each a condition."""
    runs: int = 10
    """Thermal: runs per condition and agent."""
    steps: int = 4000
    """Thermal: control steps per run (200 s)."""
    climate: Optional[str] = None
    """Thermal: random, cloudy or sunny; None keeps the agents' training setting."""
    seed: int = 0
    """Seed of the environments, of the food layouts and of the action sampling."""
    exploration: str = "random"
    """random (sampled actions), mean or mode."""
    integrator: str = "rk4"
    """MuJoCo's integrator of the environments (``env.physics.integrator``'s names):
    rk4, the paper's physics, whatever the agent trained on."""
    out: str = "results/clamping"
    """Output folder."""
    progress: bool = True
    """Show a progress bar."""


def grid_values(grid: int) -> np.ndarray:
    """The clamp values of one axis: ``grid`` points evenly spaced over [-1, 1]."""
    return np.linspace(-1.0, 1.0, grid)


# ---------------------------------------------------------------------------- TRP
def circle_layout(rng: np.random.RandomState, n_food: int, radius: float) -> np.ndarray:
    """``n_food`` points on a circle of ``radius`` around the origin, uniform angles."""
    angle = rng.uniform(-math.pi, math.pi, size=n_food)
    return radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def part_seed(seed: int, part: int) -> int:
    """The seed of part ``part`` of an agent's trials (independent streams)."""
    return int(np.random.SeedSequence([int(seed), int(part)]).generate_state(1)[0]
               & 0x7FFFFFFF)


def trp_trials(agent: Agent, cfg: ClampingConfig, bar=None, part: int = 0,
               parts: int = 1) -> pd.DataFrame:
    """Runs the clamping trials of one agent (``part`` of ``parts``); one row per trial.

    Trial ``j`` clamps grid cell ``j mod grid^2``; part ``p`` runs the trials with
    ``j mod parts == p``, seeded by :func:`part_seed`. Columns: ``trial`` (j),
    ``cell_blue``, ``cell_red`` (grid indices), ``clamp_blue``, ``clamp_red``, ``end``
    (meal, timeout or death), ``steps``, and ``eaten_<kind>``: the share of the first
    meal that was of that colour (1 or 0, fractions for a mixed step).
    """
    values = grid_values(cfg.grid)
    kinds = agent.kinds
    cells = [(ib, ir) for ir in range(cfg.grid) for ib in range(cfg.grid)]
    index = np.arange(part, cfg.trials * len(cells), parts)
    order = [cells[j % len(cells)] for j in index]
    total = len(order)
    n = min(cfg.batch, total)
    seed = part_seed(cfg.seed, part)
    clamp = ClampInteroception(agent.n_intero, torch.full((n, agent.n_intero), math.nan))
    env = agent.make_env(n, seed=seed, transforms=[clamp], n_blue=cfg.n_blue,
                         n_red=cfg.n_red, integrator=cfg.integrator)
    base = env.base_env
    n_food = base.food_xy.shape[1]
    rng = np.random.RandomState(seed)
    torch.manual_seed(seed)
    stepper = Stepper(env, agent.policy(cfg.exploration))
    slot_trial = np.full(n, -1)
    steps = np.zeros(n, dtype=np.int64)
    share = np.zeros((total, len(kinds)))
    length = np.zeros(total, dtype=np.int64)
    end = np.full(total, "", dtype=object)
    pending = iter(range(total))

    def start(slots: np.ndarray) -> None:
        for i in slots:
            j = next(pending, -1)
            slot_trial[i] = j
            steps[i] = 0
            if j < 0:
                continue
            ib, ir = order[j]
            clamp.set_row(int(i), [values[ib], values[ir]])
            base.set_walker_xy(int(i), np.zeros(2))
            base.set_food_xy(int(i), circle_layout(rng, n_food, cfg.radius))
        stepper.refresh()

    start(np.arange(n))
    finished = 0
    while finished < total:
        nxt = stepper.step()
        steps += 1
        eaten = nxt.get("eaten").numpy().astype(np.float64)
        done = nxt.get("done").reshape(n).numpy()
        meal = eaten.sum(axis=1) > 0
        active = slot_trial >= 0
        ended = active & (meal | done | (steps >= cfg.max_steps))
        for i in np.flatnonzero(ended):
            j = slot_trial[i]
            length[j] = steps[i]
            if meal[i]:
                end[j] = END_MEAL
                share[j] = eaten[i] / eaten[i].sum()
            else:
                end[j] = END_DEATH if done[i] else END_TIMEOUT
        finished += int(ended.sum())
        if bar is not None:
            bar.update(int(ended.sum()))
        reset = stepper.advance(restart=ended)
        if reset.any():
            start(np.flatnonzero(reset))
    env.close()
    cb = np.array([c[0] for c in order])
    cr = np.array([c[1] for c in order])
    table = pd.DataFrame({"trial": index, "cell_blue": cb, "cell_red": cr,
                          "clamp_blue": values[cb],
                          "clamp_red": values[cr], "end": end, "steps": length})
    for k, kind in enumerate(kinds):
        table[f"eaten_{kind}"] = share[:, k]
    return table


def cell_probabilities(trials: pd.DataFrame, grid: int, kinds: Sequence[str]
                       ) -> dict[str, np.ndarray]:
    """Per-cell P(any meal), P(colour) and trial counts of one agent's trials.

    Arrays are ``(grid, grid)`` with rows the red clamp and columns the blue clamp.
    """
    count = np.zeros((grid, grid))
    p_any = np.zeros((grid, grid))
    p_kind = np.zeros((len(kinds), grid, grid))
    for (ib, ir), g in trials.groupby(["cell_blue", "cell_red"]):
        count[ir, ib] = len(g)
        p_any[ir, ib] = float((g["end"] == END_MEAL).mean())
        for k, kind in enumerate(kinds):
            p_kind[k, ir, ib] = float(g[f"eaten_{kind}"].mean())
    with np.errstate(invalid="ignore"):
        p_any[count == 0] = np.nan
        p_kind[:, count == 0] = np.nan
    return {"p_any": p_any, "p_kind": p_kind, "count": count}


class _QueueBar:
    """A progress bar stand-in in a worker process: sends its updates to the parent."""

    queue = None
    """The parent's queue, set when the worker process starts."""

    @classmethod
    def connect(cls, queue) -> None:
        cls.queue = queue
        torch.set_num_threads(1)

    def update(self, n: int = 1) -> None:
        if n:
            self.queue.put(int(n))


def _trial_part(source: str, cfg: ClampingConfig, part: int, parts: int) -> pd.DataFrame:
    """One worker's share of one agent's trials (runs in a worker process)."""
    from neural_homeostat.experiments.driving.agent import load_agent
    return trp_trials(load_agent(source), cfg, _QueueBar(), part, parts)


def _parallel_trials(agents: Sequence[Agent], cfg: ClampingConfig, bar
                     ) -> list[pd.DataFrame]:
    """Every agent's trials split over ``cfg.workers`` processes; one table per agent."""
    import concurrent.futures as cf
    import multiprocessing as mp
    import queue as queue_module

    context = mp.get_context("spawn")
    updates = context.Queue()

    def drain() -> None:
        while True:
            try:
                bar.update(updates.get_nowait())
            except queue_module.Empty:
                return

    with cf.ProcessPoolExecutor(cfg.workers, mp_context=context,
                                initializer=_QueueBar.connect,
                                initargs=(updates,)) as pool:
        jobs = {pool.submit(_trial_part, str(agent.source), cfg, part, cfg.workers): a
                for a, agent in enumerate(agents) for part in range(cfg.workers)}
        pending = set(jobs)
        while pending:
            done, pending = cf.wait(pending, timeout=0.5)
            drain()
            for job in done:
                job.result()  # a worker's error surfaces here
        parts: list[list[pd.DataFrame]] = [[] for _ in agents]
        for job, a in jobs.items():
            parts[a].append(job.result())
    drain()
    return [pd.concat(p).sort_values("trial").reset_index(drop=True) for p in parts]


def run_trp(agents: Sequence[Agent], cfg: ClampingConfig, out: Path) -> dict[str, Any]:
    """The TRP protocol on every agent: writes the trials, the per-cell probabilities
    and the heat maps into ``out``; returns what :func:`results.load_trp_clamping`
    reads back."""
    for name, value in (("grid", cfg.grid), ("trials", cfg.trials),
                        ("max_steps", cfg.max_steps), ("batch", cfg.batch)):
        common.positive(name, value)
    if cfg.n_blue + cfg.n_red < 1:
        raise ValueError("a trial needs at least one ball (n_blue + n_red >= 1)")
    if not cfg.radius > 0:
        raise ValueError(f"radius must be > 0, got {cfg.radius}")
    common.positive("workers", cfg.workers)
    kinds = agents[0].kinds
    per_agent = cfg.grid * cfg.grid * cfg.trials
    with common.progress(per_agent * len(agents), "TRP clamping", cfg.progress,
                         unit="trial") as bar:
        if cfg.workers == 1:
            tables = [trp_trials(agent, cfg, bar) for agent in agents]
        else:
            tables = _parallel_trials(agents, cfg, bar)
    probs = []
    for a, table in enumerate(tables):
        table.insert(0, "agent", a)
        probs.append(cell_probabilities(table, cfg.grid, kinds))
    trials = pd.concat(tables, ignore_index=True)
    trials.to_csv(out / results.TRP_TRIALS_FILE, index=False)
    p_any = np.stack([p["p_any"] for p in probs])
    p_kind = np.stack([p["p_kind"] for p in probs])
    np.savez_compressed(
        out / results.TRP_FILE, grid=grid_values(cfg.grid), kinds=np.asarray(kinds),
        p_any=p_any, p_kind=p_kind, count=np.stack([p["count"] for p in probs]),
        p_any_mean=p_any.mean(axis=0), p_kind_mean=p_kind.mean(axis=0),
        agents=np.asarray([str(a.source) for a in agents]),
        max_steps=np.asarray(cfg.max_steps), radius=np.asarray(cfg.radius))
    data = results.load_trp_clamping(out)
    plots.save(plots.trp_clamping_figure(data), out / TRP_FIGURE)
    return data


# ------------------------------------------------------------------------ thermal
def condition_label(value: float) -> str:
    """``normal`` for NaN (unclamped), else the paper's name or the value."""
    if math.isnan(value):
        return "normal"
    if value > 0:
        return f"over-heat ({value:+.2f})"
    if value < 0:
        return f"freezing ({value:+.2f})"
    return f"clamped ({value:+.2f})"


def run_thermal(agents: Sequence[Agent], cfg: ClampingConfig, out: Path
                ) -> dict[str, Any]:
    """The thermal protocol: the unclamped and each clamped condition, ``cfg.runs``
    runs per agent, batched; writes the arrays, the summary and the figure."""
    common.positive("runs", cfg.runs)
    common.positive("steps", cfg.steps)
    values = [math.nan, *[float(v) for v in cfg.values]]

    def clamp(agent: Agent) -> ClampInteroception:
        """Condition ``c``'s runs see the temperature held at ``values[c]``."""
        ti = list(agent.interoception_names).index("temperature")
        rows = np.full((len(values) * cfg.runs, agent.n_intero), math.nan)
        for c, v in enumerate(values):
            rows[c * cfg.runs:(c + 1) * cfg.runs, ti] = v
        return ClampInteroception(agent.n_intero, rows)

    with common.progress(cfg.steps * len(agents), "thermal clamping", cfg.progress) as bar:
        arrays = thermal_conditions(agents, clamp, len(values), cfg.runs, cfg.steps,
                                    cfg.seed, cfg.exploration, cfg.climate, bar,
                                    cfg.integrator)
    np.savez_compressed(
        out / results.THERMAL_FILE, **arrays, values=np.asarray(values),
        labels=np.asarray([condition_label(v) for v in values]),
        **agent_fields(agents, cfg.runs))
    data = results.load_thermal_clamping(out)
    results.thermal_summary(data).to_csv(out / results.THERMAL_TABLE, index=False)
    plots.save(plots.thermal_clamping_figure(data), out / THERMAL_FIGURE)
    return data


# -------------------------------------------------------------------------- main
def clamping(cfg: ClampingConfig, command: str = "clamping") -> dict[str, Any]:
    """Runs the protocol of ``cfg`` on its agents; writes and returns the results.
    ``command``: the ``neural_homeostat.experiments`` module ``command.json`` names
    (``choice`` runs these trials too)."""
    if cfg.protocol not in ("auto", "trp", "thermal"):
        raise ValueError(f"protocol must be auto, trp or thermal, got {cfg.protocol!r}")
    clock = common.Stopwatch()
    agents = load_agents(cfg.run, task=None if cfg.protocol == "auto" else cfg.protocol)
    protocol = agents[0].task
    if protocol not in ("trp", "thermal"):
        raise AgentError(f"no clamping protocol for the {protocol!r} task")
    out = common.prepare_out(cfg.out)
    data = run_trp(agents, cfg, out) if protocol == "trp" else run_thermal(agents, cfg, out)
    common.write_command(out, command, cfg, clock.seconds, agents, protocol=protocol)
    data["protocol"] = protocol
    return data


def main(argv: Sequence[str]) -> None:
    cfg = common.check_options(parse_args(ClampingConfig, argv))
    common.single_thread()
    data = clamping(cfg)
    if data["protocol"] == "trp":
        kinds = data["kinds"]
        p = data["p_kind_mean"]
        print(f"TRP clamping, {len(data['agents'])} agent(s), {cfg.grid}x{cfg.grid} cells "
              f"x {cfg.trials} trials: P(any meal) {np.nanmean(data['p_any_mean']):.3f} "
              "on average; " + ", ".join(f"P({k}) {np.nanmean(p[i]):.3f}"
                                         for i, k in enumerate(kinds)))
    else:
        table = results.thermal_summary(data)
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"results: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
