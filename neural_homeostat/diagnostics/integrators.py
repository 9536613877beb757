"""MuJoCo's integrators against the paper's RK4: speed, random-policy physics, transfer.

    python -m neural_homeostat.diagnostics.integrators out=results/diagnostics/integrators
    python -m neural_homeostat.diagnostics.integrators --quick out=/tmp/integrators

Three measurements, each per task (``tasks``) and per integrator (``integrators``, the
first is the reference, RK4), written as they finish into ``out`` (``integrators.json``
plus ``bench.csv``, ``random.csv``, ``transfer.csv``), so a run stopped early keeps
what it measured:

1. ``bench``: the raw one-core rate, ``bench.bench_raw`` (bare ``mj_step`` of the
   task's compiled model, random controls), for every (task, integrator) in turn,
   ``bench_rounds`` rounds interleaved, so a load that drifts hits them alike; the
   ratio to RK4 is taken within each round, and the medians are reported.
2. ``random``: ``random_episodes`` episodes of a uniformly random policy per
   integrator, run at once in one batched env as ``backend_compare`` does (its
   rollout and its statistics): episode length, meals, mean torso height and speed,
   and for the thermal task the mean core temperature. Each quantity's mean is
   compared with RK4's: ``z``, the difference in standard errors, agrees when
   ``|z| < max_z`` (2).
3. ``transfer``: the shipped agents (``neural_homeostat/pretrained``, trained on RK4)
   tested on each integrator, ``transfer_episodes`` episodes capped at
   ``transfer_max_steps`` control steps, as ``experiments.evaluate`` runs them
   (sampled actions): length and meals per kind, compared with RK4 as above.

Physics errors (a non-finite state or a MuJoCo warning: the batched env's
``physics_error``) are counted in every stage, per 1e6 control steps.
``--quick`` (or ``quick=true``) shrinks everything to a check of seconds.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from neural_homeostat.cli import UsageError, parse_args, run_main
from neural_homeostat.composer.tasks.config import INTEGRATORS, integrator_name
from neural_homeostat.diagnostics import backend_compare
from neural_homeostat.diagnostics.bench import bench_raw
from neural_homeostat.homeostasis.nutrients import NutrientModel

STAGES = ("bench", "random", "transfer")
"""The measurements, in the order they run."""
JSON_FILE = "integrators.json"


@dataclasses.dataclass
class IntegratorsConfig:
    """MuJoCo's integrators against RK4: raw rate, random-policy physics, transfer."""

    tasks: str = "trp,thermal"
    """Comma-separated tasks."""
    integrators: str = "rk4,euler,implicitfast,implicit"
    """Comma-separated integrators (``PhysicsConfig.integrator``); rk4 is the
    reference and is measured whether listed or not."""
    stages: str = "bench,random,transfer"
    """Comma-separated stages to run (:data:`STAGES`)."""
    bench_seconds: float = 4.0
    """Seconds of each raw measurement."""
    bench_rounds: int = 3
    """Rounds of the interleaved bench."""
    random_episodes: int = 100
    """Random-policy episodes per (task, integrator)."""
    random_max_steps: int = 20000
    """Cap on a random-policy episode, in control steps (at the paper's decay they
    end near 6,500 steps)."""
    decay_factor: float = 1.0
    """The nutrient decay of the random-policy stage as a multiple of the task's
    default (``backend_compare``'s option; 1: the paper's)."""
    transfer_episodes: int = 30
    """Test episodes of each shipped agent per integrator."""
    transfer_max_steps: int = 30000
    """Cap on a test episode, in control steps (the paper's is 60,000)."""
    transfer_integrators: Optional[str] = None
    """The integrators of the transfer stage (null: ``integrators``)."""
    max_z: float = 2.0
    """Agreement: the difference of means is below this many standard errors."""
    seed: int = 0
    out: str = "results/diagnostics/integrators"
    """Output folder."""
    quick: bool = False
    """A check of seconds: one task, rk4 and euler, tiny sizes (overrides the sizes)."""
    report: bool = False
    """Measure nothing: merge every ``integrators.json`` under ``out`` (a run split
    over processes) into the tables of ``out/summary.md``."""


QUICK = dict(tasks="trp", integrators="rk4,euler", bench_seconds=0.2, bench_rounds=1,
             random_episodes=4, random_max_steps=60, decay_factor=10.0,
             transfer_episodes=2, transfer_max_steps=40)


def _names(text: str) -> list[str]:
    return [part.strip() for part in str(text).split(",") if part.strip()]


def plan(cfg: IntegratorsConfig) -> dict[str, Any]:
    """The checked lists of the run: tasks, integrators (rk4 first), stages."""
    from neural_homeostat.registry import task_names

    tasks = _names(cfg.tasks)
    for task in tasks:
        if task not in task_names():
            raise UsageError(f"tasks: unknown task {task!r}; choose from "
                             f"{', '.join(task_names())}")
    def integrators(text: str) -> list[str]:
        try:
            keys = [integrator_name(n) for n in _names(text)]
        except ValueError as err:
            raise UsageError(str(err)) from None
        return ["rk4"] + [k for k in dict.fromkeys(keys) if k != "rk4"]
    stages = _names(cfg.stages)
    for stage in stages:
        if stage not in STAGES:
            raise UsageError(f"stages: unknown stage {stage!r}; choose from "
                             f"{', '.join(STAGES)}")
    for key in ("bench_rounds", "random_episodes", "random_max_steps",
                "transfer_episodes", "transfer_max_steps"):
        if getattr(cfg, key) < 1 or (key.endswith("episodes") and getattr(cfg, key) < 2):
            raise UsageError(f"{key} must be >= {2 if key.endswith('episodes') else 1}, "
                             f"got {getattr(cfg, key)}")
    if not cfg.bench_seconds > 0 or not cfg.decay_factor > 0 or not cfg.max_z > 0:
        raise UsageError("bench_seconds, decay_factor and max_z must be > 0")
    return {"tasks": tasks, "integrators": integrators(cfg.integrators),
            "transfer_integrators": integrators(cfg.transfer_integrators
                                                or cfg.integrators),
            "stages": [s for s in STAGES if s in stages]}


# ----------------------------------------------------------------- statistics
def agreement(values: dict[str, np.ndarray], reference: dict[str, np.ndarray],
              quantities: Sequence[str], max_z: float) -> dict[str, dict]:
    """Per quantity: ``backend_compare.compare``'s means, standard deviations and z
    (of ``values`` against ``reference``), and ``agrees``: ``|z| < max_z``."""
    rows = backend_compare.compare(values, reference, tuple(quantities))
    return {name: {"mean": r["warp_mean"], "rk4_mean": r["cpu_mean"],
                   "std": r["warp_std"], "rk4_std": r["cpu_std"],
                   "se": float(np.sqrt(r["warp_std"] ** 2 / len(values[name])
                                       + r["cpu_std"] ** 2 / len(reference[name]))),
                   "z": r["z"], "agrees": bool(abs(r["z"]) < max_z)}
            for name, r in rows.items()}


def per_million(errors: float, steps: float) -> float:
    """A count per 1e6 control steps."""
    return 1e6 * float(errors) / max(float(steps), 1.0)


# ------------------------------------------------------------------- stages
def run_bench(cfg: IntegratorsConfig, tasks: Sequence[str], names: Sequence[str]
              ) -> dict[str, Any]:
    """The interleaved raw bench: control steps/s per (task, integrator) and round."""
    rates = {t: {n: [] for n in names} for t in tasks}
    for r in range(cfg.bench_rounds):
        for task in tasks:
            for name in names:
                rates[task][name].append(
                    bench_raw(task, cfg.bench_seconds, cfg.seed + r,
                              integrator=name))
    out: dict[str, Any] = {}
    for task in tasks:
        ref = np.asarray(rates[task]["rk4"])
        out[task] = {name: {"rates": v, "median": float(np.median(v)),
                            "ratio_to_rk4": float(np.median(np.asarray(v) / ref))}
                     for name, v in rates[task].items()}
    return out


def _random_values(cfg: IntegratorsConfig, task: str, name: str) -> dict[str, Any]:
    from neural_homeostat.envs.factory import make_env
    from neural_homeostat.homeostasis.rewards import RewardConfig

    overrides = {"integrator": name,
                 "nutrient_decay": cfg.decay_factor * NutrientModel.decay}
    n = cfg.random_episodes
    env = make_env(task, RewardConfig.named("shaped"), num_envs=n, seed=cfg.seed,
                   max_episode_steps=cfg.random_max_steps, task_overrides=overrides,
                   backend="batched", physics_threads=1, unit_actions=False)
    nq = len(env.data[0].qpos)  # proprioception: qpos[2:], then qvel
    extras = {}
    if task == "thermal":
        extras["temperature_c"] = lambda out: env.body.temperature_celsius()
    rng = np.random.default_rng(cfg.seed)
    d = env.action_dim
    res = backend_compare._rollout(env, lambda: rng.uniform(-1.0, 1.0, (n, d)), n,
                                   cfg.random_max_steps, nq, np, extras)
    env.close()
    return res


def run_random(cfg: IntegratorsConfig, task: str, names: Sequence[str],
               done: dict[str, Any]) -> dict[str, Any]:
    """The random-policy comparison of one task (``done``: integrators measured
    already, kept)."""
    quantities = list(backend_compare.QUANTITIES) + (
        ["temperature_c"] if task == "thermal" else [])
    raw = done.setdefault("_values", {})
    for name in names:
        if name in raw:
            continue
        start = time.perf_counter()
        res = _random_values(cfg, task, name)
        values = res["values"]
        steps = float(values["length"].sum())
        raw[name] = {k: v.tolist() for k, v in values.items()}
        done[name] = {"episodes": cfg.random_episodes, "unfinished": res["unfinished"],
                      "steps": steps, "seconds": time.perf_counter() - start,
                      "physics_errors": float(values["physics_errors"].sum()),
                      "physics_errors_per_1e6": per_million(
                          values["physics_errors"].sum(), steps)}
        yield name
    ref = {k: np.asarray(v) for k, v in raw["rk4"].items()}
    for name in names:
        mine = {k: np.asarray(v) for k, v in raw[name].items()}
        done[name]["quantities"] = agreement(mine, ref, quantities, cfg.max_z)


def run_transfer(cfg: IntegratorsConfig, task: str, names: Sequence[str],
                 done: dict[str, Any]):
    """The shipped agent of ``task`` tested on each integrator."""
    import torch

    from neural_homeostat import pretrained
    from neural_homeostat.training import run_episodes
    from neural_homeostat.training.metrics import END_CAP, END_DEATH, END_PHYSICS

    agent = pretrained.load(task)
    raw = done.setdefault("_values", {})
    for name in names:
        if name in raw:
            continue
        start = time.perf_counter()
        env = agent.make_env(cfg.transfer_episodes, seed=cfg.seed,
                             max_episode_steps=cfg.transfer_max_steps, integrator=name)
        torch.manual_seed(cfg.seed)
        result = run_episodes(env, agent.policy("random"), cfg.transfer_max_steps,
                              agent.kinds, agent.task_config.viability_bound)
        env.close()
        values = {"length": result.lengths.astype(float),
                  "meals": result.eaten.sum(axis=1).astype(float),
                  **{f"eaten_{k}": result.eaten[:, i].astype(float)
                     for i, k in enumerate(agent.kinds)}}
        steps = float(result.lengths.sum())
        physics = int(np.sum(result.ends == END_PHYSICS))
        raw[name] = {k: v.tolist() for k, v in values.items()}
        done[name] = {"episodes": cfg.transfer_episodes,
                      "max_steps": cfg.transfer_max_steps, "steps": steps,
                      "seconds": time.perf_counter() - start,
                      "deaths": int(np.sum(result.ends == END_DEATH)),
                      "capped": int(np.sum(result.ends == END_CAP)),
                      "physics_errors": physics,
                      "physics_errors_per_1e6": per_million(physics, steps)}
        yield name
    ref = {k: np.asarray(v) for k, v in raw["rk4"].items()}
    for name in names:
        mine = {k: np.asarray(v) for k, v in raw[name].items()}
        done[name]["quantities"] = agreement(mine, ref, list(ref), cfg.max_z)


# ------------------------------------------------------------------- output
def machine() -> dict[str, Any]:
    """Where and when: CPU model, cores, load average, UTC time."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f
                         if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpu": model, "cores": os.cpu_count(), "loadavg": list(load),
            "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds")}


def write(out: Path, res: dict[str, Any]) -> None:
    """``integrators.json`` and the CSV tables of what is measured so far."""
    res["machine_end"] = machine()
    (out / JSON_FILE).write_text(json.dumps(res, indent=2))
    rows = [{"task": t, "integrator": n, "median_steps_per_s": round(v["median"], 1),
             "ratio_to_rk4": round(v["ratio_to_rk4"], 3),
             "rates": " ".join(f"{x:.0f}" for x in v["rates"])}
            for t, by in res.get("bench", {}).items() for n, v in by.items()]
    _csv(out / "bench.csv", rows)
    for stage in ("random", "transfer"):
        rows = []
        for t, by in res.get(stage, {}).items():
            for n, v in by.items():
                if n.startswith("_"):
                    continue
                for q, r in v.get("quantities", {}).items():
                    rows.append({"task": t, "integrator": n, "quantity": q,
                                 "episodes": v["episodes"],
                                 **{k: (round(x, 4) if isinstance(x, float) else x)
                                    for k, x in r.items()},
                                 "physics_errors_per_1e6": round(
                                     v["physics_errors_per_1e6"], 3)})
        _csv(out / f"{stage}.csv", rows)


def _csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def format_table(res: dict[str, Any]) -> str:
    lines = []
    for task, by in res.get("bench", {}).items():
        for name, v in by.items():
            lines.append(f"bench {task:<8}{name:<13}{v['median']:>9.0f} steps/s  "
                         f"x{v['ratio_to_rk4']:.2f}")
    for stage in ("random", "transfer"):
        for task, by in res.get(stage, {}).items():
            for name, v in by.items():
                if name.startswith("_"):
                    continue
                for q, r in v.get("quantities", {}).items():
                    lines.append(f"{stage} {task:<8}{name:<13}{q:<14}{r['mean']:>10.4g}"
                                 f" (rk4 {r['rk4_mean']:.4g})  z {r['z']:+.2f}  "
                                 f"{'agrees' if r['agrees'] else 'DIFFERS'}")
                lines.append(f"{stage} {task:<8}{name:<13}physics errors "
                             f"{v['physics_errors_per_1e6']:.3g} per 1e6 steps "
                             f"({v['steps']:.0f} steps)")
    return "\n".join(lines)


def _quantities(stage: str, task: str, values: dict[str, list]) -> list[str]:
    """What a stage compares: the random policy's quantities (and the thermal
    task's core temperature), every value of a transfer."""
    if stage == "transfer":
        return list(values)
    return list(backend_compare.QUANTITIES) + (
        ["temperature_c"] if "temperature_c" in values else [])


def merged(root: Path, max_z: float = 2.0) -> dict[str, Any]:
    """The stages of every ``integrators.json`` under ``root``, merged (the later file
    wins a (stage, task, integrator) both hold), and the machines they name. The
    comparisons are recomputed from the per-episode values (a part stopped before
    its last integrator holds them without the comparison)."""
    res: dict[str, Any] = {"machines": [], "sources": []}
    for path in sorted(root.rglob(JSON_FILE)):
        part = json.loads(path.read_text())
        res["sources"].append(str(path.relative_to(root)))
        res["machines"].append({"file": str(path.relative_to(root)),
                                "start": part.get("machine_start"),
                                "end": part.get("machine_end"),
                                "config": part.get("config")})
        for stage in ("bench", "random", "transfer"):
            for task, by in part.get(stage, {}).items():
                into = res.setdefault(stage, {}).setdefault(task, {})
                if stage == "bench":
                    into.update(by)
                    continue
                raw = by.get("_values", {})
                if "rk4" not in raw:
                    continue
                ref = {k: np.asarray(v) for k, v in raw["rk4"].items()}
                for name, v in by.items():
                    if name.startswith("_") or name not in raw:
                        continue
                    mine = {k: np.asarray(x) for k, x in raw[name].items()}
                    into[name] = {**v, "decay_factor": part["config"]["decay_factor"],
                                  "quantities": agreement(
                        mine, ref, _quantities(stage, task, raw[name]), max_z)}
    return res


def markdown(res: dict[str, Any]) -> str:
    """The merged results as markdown tables."""
    lines = []
    if res.get("bench"):
        lines += ["## Raw one-core rate (bare `mj_step`, random controls, interleaved)",
                  "", "| task | integrator | control steps/s (median) | ratio to RK4 "
                  "(median of rounds) | rounds |", "|---|---|---|---|---|"]
        for task, by in res["bench"].items():
            for name, v in by.items():
                lines.append(f"| {task} | {name} | {v['median']:,.0f} | "
                             f"{v['ratio_to_rk4']:.2f} | {len(v['rates'])} |")
        lines.append("")
    titles = {"random": "Random policy (U(-1, 1) actions), per episode",
              "transfer": "Shipped agents (trained on RK4) tested on each integrator"}
    for stage in ("random", "transfer"):
        if not res.get(stage):
            continue
        decay = stage == "random"  # the transfer runs the agents' own task
        lines += [f"## {titles[stage]}", "",
                  "| task | integrator | episodes | " + ("nutrient decay (x the "
                  "paper's) | " if decay else "") + "quantity | mean | RK4 mean | z | "
                  "within 2 SE | physics errors / 1e6 steps |",
                  "|---|---|---|" + ("---|" if decay else "") + "---|---|---|---|---|---|"]
        for task, by in res[stage].items():
            for name, v in by.items():
                factor = f"{v.get('decay_factor', 1.0):g} | " if decay else ""
                for q, r in v["quantities"].items():
                    lines.append(
                        f"| {task} | {name} | {v['episodes']} | {factor}{q} | {r['mean']:.4g} "
                        f"| {r['rk4_mean']:.4g} | {r['z']:+.2f} | "
                        f"{'yes' if r['agrees'] else '**no**'} | "
                        f"{v['physics_errors_per_1e6']:.3g} |")
        lines.append("")
    return "\n".join(lines)


def run(cfg: IntegratorsConfig) -> dict[str, Any]:
    """Runs the stages, writing ``out`` after every measurement; returns the results."""
    if cfg.quick:
        cfg = dataclasses.replace(cfg, **QUICK)
    p = plan(cfg)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"config": dataclasses.asdict(cfg), "plan": p,
                           "integrator_mjcf": {n: INTEGRATORS[n]
                                               for n in p["integrators"]},
                           "machine_start": machine()}
    if "bench" in p["stages"]:
        res["bench"] = run_bench(cfg, p["tasks"], p["integrators"])
        write(out, res)
    for stage, fn, key in (("random", run_random, "integrators"),
                           ("transfer", run_transfer, "transfer_integrators")):
        if stage not in p["stages"]:
            continue
        for task in p["tasks"]:
            done = res.setdefault(stage, {}).setdefault(task, {})
            for name in fn(cfg, task, p[key], done):
                print(f"{stage} {task} {name}: {done[name]['steps']:.0f} steps in "
                      f"{done[name]['seconds']:.0f} s", flush=True)
                write(out, res)
            write(out, res)
    return res


def main(argv: Sequence[str]) -> None:
    argv = ["quick=true" if a == "--quick" else a for a in argv]
    cfg = parse_args(IntegratorsConfig, argv)
    plan(dataclasses.replace(cfg, **QUICK) if cfg.quick else cfg)  # before any work
    if cfg.report:
        text = markdown(merged(Path(cfg.out), cfg.max_z))
        (Path(cfg.out) / "summary.md").write_text(text + "\n")
        print(text)
        return
    res = run(cfg)
    print(format_table(res))
    print(f"written: {cfg.out}/{JSON_FILE}")


if __name__ == "__main__":
    sys.exit(run_main(main))
