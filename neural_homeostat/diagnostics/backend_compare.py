"""Random-policy episodes on the GPU backend against the CPU batched env.

    python -m neural_homeostat.diagnostics.backend_compare device=cuda episodes=200
    python -m neural_homeostat.diagnostics.backend_compare device=cpu episodes=4 max_steps=30
    python -m neural_homeostat.diagnostics.backend_compare env=thermal device=cuda

Runs ``episodes`` episodes of a uniformly random policy (U(-1, 1) per action entry)
at once on each backend, one per environment from its reset, and compares per episode
its length, its meals, and the torso's mean height and mean speed (the quantities the
warp physics test compares over 2 s, ``tests/envs/test_warp_physics.py``, here over
whole episodes and with the homeostat in the loop); on the thermal task also the mean
core temperature (Celsius), which the motors' heat ties to the physics. The two
backends draw from their own random streams (the warp env's torch generator, the
batched env's numpy random states), so the comparison is of distributions: for each
quantity the difference of means must be within 4 standard errors and the ratio of
standard deviations within (0.7, 1.4), as in that test.

A random walker starves: at the task's default decay its episodes last 5,500 to 7,700
control steps (``results/random_policy.csv``). To fit a short GPU check the default
here is ten times the decay (``decay_factor=10``: episodes of about 600 steps),
and episodes are truncated at ``max_steps``; both backends run the same config.
Writes JSON (``out``) and exits with status 1 if a quantity differs.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.homeostasis.nutrients import NutrientModel

QUANTITIES = ("length", "meals", "torso_height", "torso_speed")
"""What is compared per episode (every task)."""
THERMAL_QUANTITIES = QUANTITIES + ("body_temperature",)
"""What is compared per episode of the thermal task (a body with a temperature)."""
MAX_Z = 4.0
"""Largest accepted difference of means, in standard errors."""
STD_RATIO = (0.7, 1.4)
"""Accepted range of the ratio of standard deviations (warp / cpu)."""


@dataclasses.dataclass
class CompareConfig:
    """Random-policy episodes on env.backend=warp against the CPU batched env."""

    env: str = "trp"
    """The task: trp or thermal (its hill is made MuJoCo's on warp by
    :mod:`neural_homeostat.envs.warp_hfield`)."""
    episodes: int = 200
    """Episodes per backend, run at once (one per environment)."""
    max_steps: int = 2000
    """Episodes are truncated after this many control steps."""
    decay_factor: float = 10.0
    """The nutrient decay as a multiple of the task's default (``NutrientModel.decay``):
    ten times it gives episodes of about 600 steps."""
    reward: str = "shaped"
    """The reward (its death semantics end the episode alike on both backends)."""
    device: str = "cuda"
    """Where the warp backend runs (cpu: MuJoCo Warp's slow CPU device)."""
    seed: int = 0
    physics_threads: int = 0
    """Physics threads of the batched env (0: one per core)."""
    out: Optional[str] = "backend_compare.json"
    """Where the JSON is written (null to skip)."""
    strict: bool = True
    """Exit with status 1 when a quantity differs (false: report only, for the dry
    run's few episodes, too few for the test)."""


def nutrient_decay(cfg: CompareConfig) -> float:
    """The nutrient decay the comparison runs at: ``decay_factor`` times the default."""
    return cfg.decay_factor * NutrientModel.decay


def _rollout(env, actions, episodes: int, max_steps: int, nq: int, xp,
             extras: Mapping[str, Callable[[dict], Any]] | None = None) -> dict:
    """Per-episode statistics of the first episode of every environment of ``env``
    (the batched env on numpy arrays or the warp env on tensors: ``xp``), stepped
    with ``actions()`` until every first episode has ended. Besides
    :data:`QUANTITIES`: ``physics_errors`` (steps that were a physics error: 0 or 1
    per episode) and, for each ``extras[name](out)`` (an ``(episodes,)`` array of a
    step's output), its mean over the episode's steps."""
    extras = dict(extras or {})
    env.reset_slots()
    obs = env.observation_arrays()["observation"]
    zeros = xp.zeros(episodes, dtype=xp.float64)
    length, meals, height, speed, errors = (zeros * 0 for _ in range(5))
    sums = {name: zeros * 0 for name in extras}
    alive = zeros == 0
    start = time.perf_counter()
    for t in range(max_steps):
        out = env.step_arrays(actions())
        live = xp.astype(alive, xp.float64)
        obs = out["observation"]
        length = length + live
        meals = meals + live * xp.astype(out["eaten"].sum(axis=-1), xp.float64)
        height = height + live * xp.astype(obs[:, 0], xp.float64)
        v = xp.astype(obs[:, nq - 2:nq + 1], xp.float64)
        speed = speed + live * xp.sqrt((v * v).sum(axis=-1))
        errors = errors + live * xp.astype(out["physics_error"][:, 0], xp.float64)
        for name, read in extras.items():
            sums[name] = sums[name] + live * read(out)
        alive = alive & ~out["done"][:, 0]
        if t % 100 == 99 and not bool(alive.any()):  # a read of the device per 100
            break
    seconds = time.perf_counter() - start
    values = {"length": length, "meals": meals, "torso_height": height / length,
              "torso_speed": speed / length, "physics_errors": errors,
              **{name: total / length for name, total in sums.items()}}
    values = {k: np.asarray(v.cpu() if hasattr(v, "cpu") else v, dtype=float)
              for k, v in values.items()}
    return {"values": values, "steps": t + 1, "seconds": seconds,
            "unfinished": int(np.asarray(alive.cpu() if hasattr(alive, "cpu")
                                         else alive).sum())}


def compare(warp: dict, cpu: dict, names: Sequence[str] = QUANTITIES) -> dict:
    """Per quantity of ``names``: means, standard deviations, the z of the difference
    of means and whether it passes (:data:`MAX_Z`, :data:`STD_RATIO`)."""
    rows = {}
    for name in names:
        a, b = warp[name], cpu[name]
        se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        z = (a.mean() - b.mean()) / se if se > 0 else 0.0
        ratio = a.std(ddof=1) / b.std(ddof=1) if b.std(ddof=1) > 0 else float("nan")
        ok = abs(z) < MAX_Z and (STD_RATIO[0] < ratio < STD_RATIO[1] or (
            a.std() == 0 and b.std() == 0))
        rows[name] = {"warp_mean": float(a.mean()), "cpu_mean": float(b.mean()),
                      "warp_std": float(a.std(ddof=1)), "cpu_std": float(b.std(ddof=1)),
                      "z": float(z), "std_ratio": float(ratio), "ok": bool(ok)}
    return rows


def run(cfg: CompareConfig) -> dict:
    import torch

    import neural_homeostat as nh
    from neural_homeostat.envs.factory import make_env
    from neural_homeostat.homeostasis.rewards import RewardConfig
    from neural_homeostat.homeostasis.xp import array_namespace

    if cfg.episodes < 2:
        raise ValueError(f"episodes must be >= 2, got {cfg.episodes}")
    reward = RewardConfig.named(cfg.reward)
    overrides = {"nutrient_decay": nutrient_decay(cfg)}
    composer_env = nh.load(cfg.env, seed=cfg.seed, **overrides)
    nq = composer_env.physics.model.nq  # proprioception: qpos[2:], then qvel
    n = cfg.episodes
    threads = cfg.physics_threads or os.cpu_count() or 1
    cpu_env = make_env(cfg.env, reward, num_envs=n, seed=cfg.seed,
                       max_episode_steps=cfg.max_steps, task_overrides=overrides,
                       backend="batched", physics_threads=threads, unit_actions=False)
    rng = np.random.default_rng(cfg.seed)
    d = cpu_env.action_dim
    thermal = hasattr(composer_env.task, "heat_model")
    names = THERMAL_QUANTITIES if thermal else QUANTITIES
    extras = {}
    if thermal:  # interoception (nutrient, normalised temperature) -> Celsius
        heat = composer_env.task.heat_model
        low, span = heat.low_celsius, heat.high_celsius - heat.low_celsius

        def body_temperature(out):  # HeatModel.denormalise, on the env's own arrays
            x = out["interoception"][:, 1]
            x = x.double() if hasattr(x, "double") else x.astype(np.float64)
            return low + 0.5 * (x + 1.0) * span

        extras["body_temperature"] = body_temperature
    cpu = _rollout(cpu_env, lambda: rng.uniform(-1.0, 1.0, (n, d)), n, cfg.max_steps,
                   nq, np, extras)
    cpu_env.close()
    warp_env = make_env(cfg.env, reward, num_envs=n, seed=cfg.seed,
                        max_episode_steps=cfg.max_steps, task_overrides=overrides,
                        backend="warp", device=cfg.device, unit_actions=False)
    gen = torch.Generator(device=warp_env.device)
    gen.manual_seed(cfg.seed)

    def warp_actions():
        return 2.0 * torch.rand((n, d), generator=gen, device=warp_env.device,
                                dtype=torch.float64) - 1.0

    warp = _rollout(warp_env, warp_actions, n, cfg.max_steps, nq,
                    array_namespace(torch.zeros(1)), extras)
    rows = compare(warp["values"], cpu["values"], names)
    return {"env": cfg.env, "device": cfg.device, "episodes": n,
            "max_steps": cfg.max_steps, "nutrient_decay": nutrient_decay(cfg),
            "reward": cfg.reward, "seed": cfg.seed,
            "warp_seconds": warp["seconds"], "cpu_seconds": cpu["seconds"],
            "warp_unfinished": warp["unfinished"], "cpu_unfinished": cpu["unfinished"],
            "quantities": rows, "ok": all(r["ok"] for r in rows.values())}


def format_table(res: dict) -> str:
    lines = [f"env={res['env']} random policy, {res['episodes']} episodes per backend "
             f"(nutrient_decay={res['nutrient_decay']:.6g}, cap {res['max_steps']} steps): "
             f"warp on {res['device']} {res['warp_seconds']:.1f} s, cpu batched "
             f"{res['cpu_seconds']:.1f} s",
             f"{'quantity':<14}{'warp mean':>11}{'cpu mean':>11}{'warp std':>10}"
             f"{'cpu std':>10}{'z':>7}{'std ratio':>11}  ok"]
    for name, r in res["quantities"].items():
        lines.append(f"{name:<14}{r['warp_mean']:>11.4g}{r['cpu_mean']:>11.4g}"
                     f"{r['warp_std']:>10.4g}{r['cpu_std']:>10.4g}{r['z']:>7.2f}"
                     f"{r['std_ratio']:>11.2f}  {'yes' if r['ok'] else 'NO'}")
    return "\n".join(lines)


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(CompareConfig, argv)
    res = run(cfg)
    print(format_table(res))
    if cfg.out:
        with open(cfg.out, "w") as f:
            json.dump(res, f, indent=2)
        print(f"written: {cfg.out}")
    if not res["ok"] and cfg.strict:
        bad = [k for k, r in res["quantities"].items() if not r["ok"]]
        print(f"backends differ in: {', '.join(bad)}", file=sys.stderr)
        raise SystemExit(1)


if __name__ == "__main__":
    sys.exit(run_main(main))
