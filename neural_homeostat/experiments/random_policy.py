"""How long a uniformly random policy survives, and how fast ``env.step`` runs.

Usage (``key=value`` arguments; ``task`` and ``climate`` take comma-separated lists and
every combination is run, one environment each)::

    python -m neural_homeostat.experiments.random_policy task=thermal climate=sunny episodes=10
    python -m neural_homeostat.experiments.random_policy task=thermal,trp climate=cloudy,sunny
    python -m neural_homeostat.experiments.random_policy task=trp,thermal \\
        max_steps=60000 out=results/random_policy.csv

Actions are drawn from U(-1, 1) per dimension, from a random state of their own
(``seed``), so the environment's stream (also seeded by ``seed``) is the one a learner
would see. ``climate`` applies to the thermal task only. Steps per second count the
time spent inside ``env.step`` only, resets excluded. ``out=FILE`` also writes every
episode as a row of a CSV file
(:data:`neural_homeostat.experiments.analysis.results.RANDOM_POLICY_COLUMNS`): the
reference that :mod:`.figures` draws and tabulates.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from tqdm import tqdm  # noqa: E402

import neural_homeostat  # noqa: E402
from neural_homeostat import cli  # noqa: E402
from neural_homeostat.homeostasis.rewards import PAPER_REWARDS  # noqa: E402
from neural_homeostat.composer.tasks.config import CLIMATES  # noqa: E402
from neural_homeostat.registry import task_names  # noqa: E402
from neural_homeostat.experiments.analysis.results import (  # noqa: E402
    RANDOM_POLICY_COLUMNS)


@dataclasses.dataclass
class RandomPolicyArgs:
    """Survival of a uniformly random policy (``key=value`` arguments)."""

    task: str = "thermal"
    """Task names, comma-separated (every combination with ``climate`` is run)."""
    climate: str = "random"
    """Climates of the thermal task, comma-separated: random, cloudy, sunny."""
    episodes: int = 10
    """Episodes per (task, climate)."""
    seed: int = 0
    """Seeds the environment and the actions."""
    max_steps: int = 100000
    """Cap on an episode, in control steps."""
    reward: str = "shaped"
    """The reward the environment reports (it does not change the policy)."""
    out: str = ""
    """A CSV file for every episode (empty: none)."""

    OUT_IS_FILE = True  # ``out`` names a file, not a folder (see cli.parse_args)


def parse_args(argv: Sequence[str]) -> RandomPolicyArgs:
    """Parses and checks the arguments before any environment is built; bad input is
    a :class:`~neural_homeostat.cli.UsageError` naming the key."""
    args = cli.parse_args(RandomPolicyArgs, argv)
    known = task_names()
    for task in args.task.split(","):
        if task not in known:
            raise cli.UsageError(f"task={args.task}: unknown task {task!r}; choose "
                                 f"from {', '.join(known)}")
    for climate in args.climate.split(","):
        if climate not in CLIMATES:
            raise cli.UsageError(f"climate={args.climate}: unknown climate {climate!r}; "
                                 f"choose from {', '.join(CLIMATES)}")
    for key in ("episodes", "max_steps"):
        if getattr(args, key) < 1:
            raise cli.UsageError(f"{key} must be >= 1, got {getattr(args, key)}")
    if args.reward not in PAPER_REWARDS:
        raise cli.UsageError(f"reward={args.reward}: unknown reward; choose from "
                             f"{', '.join(PAPER_REWARDS)}")
    if args.out and Path(args.out).suffix != ".csv":
        raise cli.UsageError(f"out={args.out}: the episodes are written as CSV; name a "
                             ".csv file")
    return args


@dataclasses.dataclass
class Episode:
    """One random-policy episode."""

    task: str
    climate: str
    """The configured climate (``-`` for a task without one)."""
    steps: int
    """Control steps until the episode ended (or ``max_steps``)."""
    cause: str
    """``viability:<variable>``, ``physics``, or ``cap`` (reached ``max_steps``)."""
    seconds: float
    """Wall-clock time spent in ``env.step``, in seconds."""
    weather: str = "-"
    """The episode's drawn weather (thermal), else ``-``."""


def _cause(env, max_steps: int, steps: int) -> str:
    task = env.task
    if task.termination_cause is None:
        return "cap" if steps >= max_steps else "time_limit"
    if task.termination_cause != "viability":
        return task.termination_cause
    x = np.abs(task.interoception)
    over = [n for n, v in zip(task.config.interoception_names, x)
            if v > task.config.viability_bound]
    return "viability:" + "+".join(over)


def run_episode(env, rng: np.random.RandomState, max_steps: int, task: str,
                climate: str) -> Episode:
    """Runs one episode of uniformly random actions; returns its summary."""
    spec = env.action_spec()
    env.reset()
    weather = getattr(env.task, "climate", "-")
    steps, seconds = 0, 0.0
    while steps < max_steps:
        action = rng.uniform(spec.minimum, spec.maximum)
        start = time.perf_counter()
        ts = env.step(action)
        seconds += time.perf_counter() - start
        steps += 1
        if ts.last():
            break
    return Episode(task, climate, steps, _cause(env, max_steps, steps), seconds, weather)


def summarise(episodes: Sequence[Episode]) -> str:
    """One line: length mean/min/max, causes and steps per second."""
    steps = np.array([e.steps for e in episodes])
    causes: dict[str, int] = {}
    for e in episodes:
        causes[e.cause] = causes.get(e.cause, 0) + 1
    rate = steps.sum() / max(sum(e.seconds for e in episodes), 1e-12)
    head = episodes[0]
    return (f"{head.task:8s} climate={head.climate:7s} episodes={len(episodes):3d}  "
            f"steps mean={steps.mean():8.1f} min={steps.min():6d} max={steps.max():6d}  "
            f"{rate:6.0f} steps/s  causes={causes}")


def write_episodes(episodes: Sequence[Episode], path: str | Path, seed: int,
                   max_steps: int) -> Path:
    """Writes ``episodes`` as ``random_policy.csv`` rows, numbered within each (task,
    climate); returns the path."""
    rows, counts = [], {}
    for e in episodes:
        index = counts.get((e.task, e.climate), 0)
        counts[(e.task, e.climate)] = index + 1
        rows.append({"task": e.task, "climate": e.climate, "weather": e.weather,
                     "seed": seed, "episode": index, "steps": e.steps, "cause": e.cause,
                     "max_steps": max_steps, "seconds": round(e.seconds, 3)})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows, columns=list(RANDOM_POLICY_COLUMNS)).to_csv(path, index=False)
    return path


def main(argv: Optional[Sequence[str]] = None) -> list[Episode]:
    """Runs every (task, climate) combination and prints the summaries."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    tasks = args.task.split(",")
    climates = args.climate.split(",")
    n_episodes, seed, max_steps = args.episodes, args.seed, args.max_steps
    runs = []
    for task, climate in itertools.product(tasks, climates):
        if task != "thermal":
            climate = "-"
        if (task, climate) not in runs:
            runs.append((task, climate))
    results: list[Episode] = []
    with tqdm(total=len(runs) * n_episodes, unit="episode") as bar:
        for task, climate in runs:
            overrides = {} if climate == "-" else {"climate": climate}
            env = neural_homeostat.load(task, reward=args.reward, seed=seed,
                                        **overrides)
            rng = np.random.RandomState(seed)
            for i in range(n_episodes):
                bar.set_description(f"{task}/{climate}")
                ep = run_episode(env, rng, max_steps, task, climate)
                results.append(ep)
                tqdm.write(f"{task}/{climate} episode {i}: {ep.steps} steps, "
                           f"{ep.cause}, weather {ep.weather}, "
                           f"{ep.steps / max(ep.seconds, 1e-12):.0f} steps/s")
                bar.update()
            env.close()
    print("summary:")
    for task, climate in runs:
        print("  " + summarise([e for e in results
                                if e.task == task and e.climate == climate]))
    if args.out:
        print(f"episodes: {write_episodes(results, args.out, seed, max_steps)}")
    return results


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
