"""Throughput benchmark: physics, composer, the TorchRL env, the collector, PPO.

    python -m neural_homeostat.diagnostics.bench env=trp
    python -m neural_homeostat.diagnostics.bench env=thermal seconds=5 out=bench.json

Measures, in one run on this machine, in control steps (frames) per second:
  1. R: raw ``mj_step`` of the task's own compiled model, same substeps, one core;
     1b. the same in one process per core at once: the physics ceiling of the machine
     (below R x cores where cores share a physical core or memory bandwidth);
  2. composer ``env.step``, one core;
  3. the TorchRL env as training builds it (batched), one process, one physics thread;
  4. C: the training collector exactly as ``train.py`` builds it (from ``conf/``), with
     the real policy in the loop, using every core as training does;
     4b. the same with ``collector.backend=torchrl`` (torchrl's Collector), for
     comparison;
  5. one PPO iteration, split into collection and update time;
     5b. the update at the paper's batch (300,000 steps, minibatch 50,000, 30 epochs):
     GAE over the whole batch plus one epoch, timed, the epoch counted 30 times;
and the ratios 3/R, C/(R x cores) and C/ceiling. Prints a table and writes JSON.

Where the time of one collector step goes (physics, transition, policy network,
sampling, writes), in CPU time that a loaded machine inflates little:
``python -m neural_homeostat.diagnostics.profile_step``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import platform
import sys
import time
from typing import Optional, Sequence, Tuple

import numpy as np
from omegaconf import OmegaConf

from neural_homeostat.cli import parse_args, run_main


@dataclasses.dataclass
class BenchConfig:
    """Measure the throughput of every layer from physics to a PPO iteration."""

    env: str = "trp"
    """Task to measure: trp or thermal."""
    seconds: float = 4.0
    """Measuring time per single-process stage, in seconds."""
    num_envs: Optional[int] = None
    """Environments in the batched env and the collector; null: the paper's."""
    workers: int = 0
    """Collector worker processes, as ``collector.workers`` in training (0: in-process,
    with one physics thread per core)."""
    collector_frames: int = 60000
    """Frames to collect when timing the collector."""
    iteration_frames: int = 60000
    """Frames of the timed PPO iteration (the paper uses 300,000)."""
    minibatch_size: int = 10000
    """PPO minibatch size of the timed iteration (the paper: 50,000 of 300,000)."""
    epochs: Optional[int] = None
    """PPO epochs of the timed iteration; null: the paper's."""
    torchrl_frames: int = 20000
    """Frames to collect when timing torchrl's Collector (stage 4b; 0 skips it)."""
    skip_iteration: bool = False
    """Skip stages 5 and 5b."""
    paper_frames: Optional[int] = None
    """The batch of stage 5b; null: the paper's."""
    paper_minibatch_size: Optional[int] = None
    """The minibatch of stage 5b; null: the paper's."""
    out: Optional[str] = "bench.json"
    """Where the JSON is written (null to skip)."""
    seed: int = 0
    backend: str = "cpu"
    """cpu: the stages above; warp: the GPU table (MuJoCo Warp on ``device``)."""
    device: str = "cuda"
    """Where the warp stages run (cuda, or cpu for MuJoCo Warp's slow CPU device)."""
    gpu_envs: Tuple[int, ...] = (1024, 4096, 16384)
    """Numbers of environments the warp stages are measured at."""
    gpu_steps: int = 100
    """Control steps timed per warp stage and number of environments."""


PAPER_VALUES = {"num_envs": "collector.num_envs", "epochs": "agent.epochs",
                "paper_frames": "collector.frames_per_batch",
                "paper_minibatch_size": "agent.minibatch_size"}
"""The fields of :class:`BenchConfig` whose null means the paper's value, and the key
of each in the training config: ``conf/experiment/paper.yaml`` owns the protocol, so
the bench measures what a paper run would run without restating its numbers."""


@functools.lru_cache(maxsize=1)
def _paper_protocol():
    from neural_homeostat.diagnostics.timing import compose_config
    return compose_config("experiment=paper")


def with_paper_values(cfg: BenchConfig) -> BenchConfig:
    """``cfg`` with every null field of :data:`PAPER_VALUES` set to the paper's value
    (composed from ``conf/``); ``cfg`` itself when none is null."""
    unset = [name for name in PAPER_VALUES if getattr(cfg, name) is None]
    if not unset:
        return cfg
    paper = _paper_protocol()
    return dataclasses.replace(cfg, **{
        name: int(OmegaConf.select(paper, PAPER_VALUES[name])) for name in unset})


def bench_raw(task_name: str, seconds: float, seed: int = 0, **overrides) -> float:
    """Control steps/s of bare ``mj_step(model, data, substeps)`` with random controls
    (``overrides``: fields of the task's config, e.g. ``integrator="euler"``)."""
    import mujoco
    import neural_homeostat as nh

    env = nh.load(task_name, seed=seed, **overrides)
    env.reset()
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    mujoco.mj_copyData(data, model, env.physics.data.ptr)
    substeps = env.task.physics_steps_per_control_step
    rs = np.random.RandomState(seed)
    controls = rs.uniform(-1, 1, (4096, model.nu))
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(256):
            data.ctrl[:] = controls[n % 4096]
            mujoco.mj_step(model, data, substeps)
            n += 1
        if not np.isfinite(data.qpos).all():
            mujoco.mj_copyData(data, model, env.physics.data.ptr)
    return n / (time.perf_counter() - start)


def _raw_worker(args: tuple[str, float, int]) -> float:
    return bench_raw(*args)


def bench_raw_all_cores(task_name: str, seconds: float, cores: int,
                        seed: int = 0) -> float:
    """Total control steps/s of :func:`bench_raw` in ``cores`` processes at once."""
    import multiprocessing as mp
    if cores <= 1:
        return bench_raw(task_name, seconds, seed)
    with mp.get_context("spawn").Pool(cores) as pool:
        return float(sum(pool.map(_raw_worker, [(task_name, seconds, seed + i)
                                                for i in range(cores)])))


def bench_composer(task_name: str, seconds: float, seed: int = 0) -> float:
    """Control steps/s of composer's ``env.step`` with random actions (resets included)."""
    import neural_homeostat as nh

    env = nh.load(task_name, seed=seed)
    env.reset()
    spec = env.action_spec()
    rs = np.random.RandomState(seed)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(64):
            if env.step(rs.uniform(spec.minimum, spec.maximum)).last():
                env.reset()
            n += 1
    return n / (time.perf_counter() - start)


def bench_torchrl_env(task_name: str, num_envs: int, seconds: float,
                      seed: int = 0) -> float:
    """Frames/s of the batched TorchRL env as training builds it, random actions."""
    import torch
    from neural_homeostat.envs.factory import make_env
    from neural_homeostat.homeostasis.rewards import RewardConfig

    env = make_env(task_name, RewardConfig.named("shaped"), num_envs=num_envs,
                   seed=seed)
    td = env.reset()
    gen = torch.Generator().manual_seed(seed)
    shape = (num_envs, env.action_spec.shape[-1])
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        td["action"] = torch.rand(shape, generator=gen)
        _, td = env.step_and_maybe_reset(td)
        n += num_envs
    return n / (time.perf_counter() - start)


def _training_config(cfg: "BenchConfig", *extra: str):
    """The config ``train.py experiment=paper env=...`` would run, with bench overrides."""
    from neural_homeostat.diagnostics.timing import compose_config
    cfg = with_paper_values(cfg)
    overrides = [f"env={cfg.env}", "experiment=paper", f"seed={cfg.seed}",
                 f"collector.num_envs={cfg.num_envs}", f"collector.workers={cfg.workers}"]
    if cfg.workers > 1:
        overrides.append("collector.backend=torchrl")
    return compose_config(*overrides, *extra)


def bench_collector(cfg: "BenchConfig", *extra: str, frames: int | None = None) -> float:
    """Frames/s of the training collector (as ``train.py`` builds it, with ``extra``
    overrides) with the policy in the loop, over ``frames`` (``collector_frames``)."""
    import torch
    from neural_homeostat import training

    frames = cfg.collector_frames if frames is None else frames
    tcfg = _training_config(cfg, *extra)
    env_fn = training.env_maker(tcfg)
    obs_dim, act_dim = training.env_sizes(env_fn)
    actor, _ = training.make_models(tcfg.agent, obs_dim, act_dim, torch.device("cpu"))
    # Batches as large as the measurement allows: training collects 300,000 at once.
    n_envs = int(tcfg.collector.num_envs)
    tcfg.collector.frames_per_batch = max(n_envs, frames // 3 // n_envs * n_envs)
    collector = training.make_collector(tcfg.collector, env_fn, actor,
                                        torch.device("cpu"), cfg.seed)
    with training.torch_threads(tcfg.threads.collect), torch.no_grad():
        it = iter(collector)
        next(it)  # warm-up: process start, first resets
        n, start = 0, time.perf_counter()
        while n < frames:
            n += next(it).numel()
        rate = n / (time.perf_counter() - start)
    collector.shutdown()
    return rate


def bench_iteration(cfg: BenchConfig, workers: int) -> dict[str, float]:
    """One PPO iteration as training runs it: collection seconds and update seconds."""
    from neural_homeostat.diagnostics.timing import time_one_iteration
    cfg = with_paper_values(cfg)
    return time_one_iteration(task=cfg.env, frames=cfg.iteration_frames,
                              minibatch_size=cfg.minibatch_size, epochs=cfg.epochs,
                              num_envs=cfg.num_envs, workers=workers, seed=cfg.seed)


def bench_paper_update(cfg: BenchConfig) -> dict[str, float]:
    """The update of one paper-sized iteration: GAE over ``paper_frames`` steps and
    the PPO epochs on minibatches of ``paper_minibatch_size``, as training runs them.

    The batch is synthetic (random observations, the policy's own actions and
    log-probs); costs do not depend on the values. GAE and one epoch are timed and
    the epoch is counted ``agent.epochs`` times.
    """
    import torch
    from tensordict import TensorDict
    from neural_homeostat import training

    cfg = with_paper_values(cfg)
    tcfg = _training_config(cfg)
    env_fn = training.env_maker(tcfg)
    obs_dim, act_dim = training.env_sizes(env_fn)
    torch.manual_seed(cfg.seed)
    n_envs = int(tcfg.collector.num_envs)
    learner = training.make_learner(tcfg.agent, obs_dim, act_dim, torch.device("cpu"),
                                    n_envs)
    shape = (n_envs, cfg.paper_frames // n_envs)
    flags = {k: torch.zeros(*shape, 1, dtype=torch.bool)
             for k in ("done", "terminated", "truncated")}
    batch = TensorDict({"observation": torch.randn(*shape, obs_dim),
                        "next": TensorDict({"observation": torch.randn(*shape, obs_dim),
                                            "reward": torch.randn(*shape, 1), **flags},
                                           batch_size=shape)}, batch_size=shape)
    with torch.no_grad():
        learner.actor(batch)
    agent = tcfg.agent.copy()
    agent.minibatch_size, epochs, agent.epochs = cfg.paper_minibatch_size, agent.epochs, 1
    with training.torch_threads(tcfg.threads.learn):
        start = time.perf_counter()
        with torch.no_grad():
            learner.gae(batch)
        gae_s = time.perf_counter() - start
        start = time.perf_counter()
        training.ppo_update(batch, learner, agent)
        epoch_s = time.perf_counter() - start - gae_s
    return {"frames": cfg.paper_frames, "minibatch_size": cfg.paper_minibatch_size,
            "epochs": int(epochs), "gae_s": gae_s, "epoch_s": epoch_s,
            "update_s": gae_s + int(epochs) * epoch_s}


def run(cfg: BenchConfig) -> dict:
    from neural_homeostat.envs.batched import available_cores
    cfg = with_paper_values(cfg)
    cores = available_cores()
    workers = cfg.workers
    from tqdm import tqdm
    stages = ["raw", "raw_all_cores", "composer", "torchrl_env", "collector"] + (
        ["collector_torchrl"] if cfg.torchrl_frames and cfg.workers <= 1 else []) + (
        [] if cfg.skip_iteration else ["iteration", "paper_update"])
    res: dict = {"env": cfg.env, "cores": cores, "workers": workers,
                 "num_envs": cfg.num_envs, "machine": platform.platform(),
                 "processor": platform.processor() or platform.machine(),
                 "python": platform.python_version()}
    bar = tqdm(stages, desc="bench", leave=False, disable=not sys.stderr.isatty())
    for stage in bar:
        bar.set_postfix_str(stage)
        if stage == "raw":
            res["raw_steps_per_s"] = bench_raw(cfg.env, cfg.seconds, cfg.seed)
        elif stage == "raw_all_cores":
            res["raw_all_cores_steps_per_s"] = bench_raw_all_cores(
                cfg.env, cfg.seconds, cores, cfg.seed)
        elif stage == "composer":
            res["composer_steps_per_s"] = bench_composer(cfg.env, cfg.seconds, cfg.seed)
        elif stage == "torchrl_env":
            res["torchrl_env_steps_per_s"] = bench_torchrl_env(
                cfg.env, cfg.num_envs, cfg.seconds, cfg.seed)
        elif stage == "collector":
            res["collector_steps_per_s"] = bench_collector(cfg)
        elif stage == "collector_torchrl":
            res["collector_torchrl_steps_per_s"] = bench_collector(
                cfg, "collector.backend=torchrl", frames=cfg.torchrl_frames)
        elif stage == "iteration":
            res["iteration"] = bench_iteration(cfg, workers)
        elif stage == "paper_update":
            res["paper_update"] = bench_paper_update(cfg)
    raw = res["raw_steps_per_s"]
    res["ratio_env_over_raw"] = res["torchrl_env_steps_per_s"] / raw
    res["ratio_collector_over_raw_cores"] = res["collector_steps_per_s"] / (raw * cores)
    res["ratio_collector_over_ceiling"] = (res["collector_steps_per_s"]
                                           / res["raw_all_cores_steps_per_s"])
    if "paper_update" in res:
        paper = res["paper_update"]
        paper["collect_s"] = paper["frames"] / res["collector_steps_per_s"]
        paper["update_fraction"] = paper["update_s"] / (paper["update_s"]
                                                        + paper["collect_s"])
    return res


def _sync(device: str) -> None:
    import torch
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def bench_warp(cfg: BenchConfig, num_envs: int) -> dict[str, float]:
    """The GPU table's row for ``num_envs`` environments: raw MuJoCo Warp physics, the
    env with the transition, and the collector with the policy, in control steps/s."""
    import torch
    import neural_homeostat as nh
    from neural_homeostat import training
    from neural_homeostat.envs.factory import make_env
    from neural_homeostat.envs.warp_physics import WarpPhysics
    from neural_homeostat.homeostasis.rewards import PAPER_REWARDS

    cfg = with_paper_values(cfg)
    dev, steps = cfg.device, cfg.gpu_steps
    composer_env = nh.load(cfg.env, seed=cfg.seed)
    composer_env.reset()
    physics = WarpPhysics(composer_env.physics.model.ptr, composer_env.physics.data.ptr,
                          num_envs, composer_env.task.physics_steps_per_control_step,
                          dev)
    physics.step()
    _sync(dev)
    start = time.perf_counter()
    for _ in range(steps):
        physics.ctrl.uniform_(-1.0, 1.0)
        physics.step()
    _sync(dev)
    row = {"num_envs": num_envs,
           "raw_steps_per_s": num_envs * steps / (time.perf_counter() - start)}
    del physics
    env = make_env(cfg.env, PAPER_REWARDS["shaped"], num_envs=num_envs, seed=cfg.seed,
                   backend="warp", device=dev, unit_actions=False)
    action = torch.empty((num_envs, env.action_dim), device=env.device)
    env.step_arrays(action.uniform_(-1.0, 1.0))
    _sync(dev)
    start = time.perf_counter()
    for _ in range(steps):
        out = env.step_arrays(action.uniform_(-1.0, 1.0))
        env.reset_slots(out["done"][:, 0])  # masked, on the device: no host read
    _sync(dev)
    row["env_steps_per_s"] = num_envs * steps / (time.perf_counter() - start)
    del env
    tcfg = _training_config(cfg, "env.backend=warp", f"device={dev}",
                            f"collector.num_envs={num_envs}")
    env_fn = training.env_maker(tcfg)
    obs_dim, act_dim = training.env_sizes(env_fn)
    actor, _ = training.make_models(tcfg.agent, obs_dim, act_dim, torch.device(dev))
    tcfg.collector.frames_per_batch = num_envs * steps
    collector = training.make_collector(tcfg.collector, env_fn, actor, torch.device(dev),
                                        cfg.seed)
    with torch.no_grad():
        it = iter(collector)
        next(it)
        _sync(dev)
        start = time.perf_counter()
        n = next(it).numel()
        _sync(dev)
    row["collector_steps_per_s"] = n / (time.perf_counter() - start)
    collector.shutdown()
    if not cfg.skip_iteration:
        frames = cfg.paper_frames // num_envs * num_envs
        minibatch = frames // max(1, round(frames / cfg.paper_minibatch_size))
        while frames % minibatch:
            minibatch -= 1
        from neural_homeostat.diagnostics.timing import time_one_iteration
        it_row = time_one_iteration(task=cfg.env, frames=frames, minibatch_size=minibatch,
                                    epochs=cfg.epochs, num_envs=num_envs, workers=0,
                                    seed=cfg.seed,
                                    extra=("env.backend=warp", f"device={dev}",
                                           "agent.grad_chunk=0"))
        row.update({f"iteration_{k}": v for k, v in it_row.items()
                    if k in ("frames", "minibatch_size", "epochs", "collect_s",
                             "update_s")})
    return row


def run_warp(cfg: BenchConfig) -> dict:
    """The GPU table: :func:`bench_warp` for every ``gpu_envs``."""
    import torch
    from neural_homeostat.envs.warp_physics import require_warp
    require_warp()
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("device=cuda but CUDA is not available here; use device=cpu "
                         "for MuJoCo Warp's CPU device (slow)")
    res = {"env": cfg.env, "backend": "warp", "device": cfg.device,
           "gpu": torch.cuda.get_device_name() if cfg.device.startswith("cuda") else "-",
           "machine": platform.platform(), "rows": []}
    for n in cfg.gpu_envs:
        res["rows"].append(bench_warp(cfg, int(n)))
    return res


def format_warp_table(res: dict) -> str:
    """The GPU table as text: one row per number of environments."""
    lines = [f"env={res['env']}  backend=warp  device={res['device']}  ({res['gpu']})",
             f"{'envs':>7}{'raw warp':>12}{'env+transition':>16}{'collector+policy':>18}"
             f"{'paper iteration: collect + update':>36}"]
    for r in res["rows"]:
        it = (f"{r['iteration_collect_s']:.1f} s + {r['iteration_update_s']:.1f} s "
              f"({r['iteration_frames']} frames)" if "iteration_collect_s" in r else "-")
        lines.append(f"{r['num_envs']:>7}{r['raw_steps_per_s']:>12.0f}"
                     f"{r['env_steps_per_s']:>16.0f}{r['collector_steps_per_s']:>18.0f}"
                     f"{it:>36}")
    lines.append("rates in control steps (frames) per second, all environments together")
    return "\n".join(lines)


def format_table(res: dict) -> str:
    raw = res["raw_steps_per_s"]
    rows = [
        ("1 raw mj_step (R), 1 core", res["raw_steps_per_s"], 1.0),
        (f"1b raw mj_step, {res['cores']} processes at once (ceiling)",
         res["raw_all_cores_steps_per_s"], res["raw_all_cores_steps_per_s"] / raw),
        ("2 composer env.step, 1 core", res["composer_steps_per_s"],
         res["composer_steps_per_s"] / raw),
        (f"3 TorchRL env (batched x{res['num_envs']}), 1 process",
         res["torchrl_env_steps_per_s"], res["ratio_env_over_raw"]),
        (f"4 training collector + policy (C), workers={res['workers']}",
         res["collector_steps_per_s"], res["collector_steps_per_s"] / raw),
    ]
    if "collector_torchrl_steps_per_s" in res:
        rows.append(("4b the same with torchrl's Collector",
                     res["collector_torchrl_steps_per_s"],
                     res["collector_torchrl_steps_per_s"] / raw))
    lines = [f"env={res['env']}  cores={res['cores']}  ({res['processor']})",
             f"{'stage':<50}{'steps/s':>10}{'x R':>8}"]
    lines += [f"{name:<50}{rate:>10.0f}{ratio:>8.2f}" for name, rate, ratio in rows]
    lines.append(f"ratio 3/R = {res['ratio_env_over_raw']:.2f}   "
                 f"C/(R x cores) = {res['ratio_collector_over_raw_cores']:.2f}   "
                 f"C/ceiling = {res['ratio_collector_over_ceiling']:.2f}")
    it = res.get("iteration")
    if it:
        total = it["collect_s"] + it["update_s"]
        lines.append(f"5 PPO iteration ({it['frames']} frames, minibatch "
                     f"{it['minibatch_size']}, {it['epochs']} epochs): collect "
                     f"{it['collect_s']:.1f} s + update {it['update_s']:.1f} s "
                     f"(update {100 * it['update_s'] / total:.0f}% of the iteration)")
    paper = res.get("paper_update")
    if paper:
        lines.append(f"5b paper iteration ({paper['frames']} frames, minibatch "
                     f"{paper['minibatch_size']}, {paper['epochs']} epochs): collect "
                     f"{paper['collect_s']:.0f} s at C + update {paper['update_s']:.0f} s "
                     f"(GAE {paper['gae_s']:.1f} s + {paper['epochs']} x "
                     f"{paper['epoch_s']:.2f} s; update "
                     f"{100 * paper['update_fraction']:.0f}% of the iteration)")
    return "\n".join(lines)


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(BenchConfig, argv)
    if cfg.backend not in ("cpu", "warp"):
        raise ValueError(f"backend must be cpu or warp, got {cfg.backend!r}")
    if cfg.backend == "warp":
        res = run_warp(cfg)
        print(format_warp_table(res))
    else:
        res = run(cfg)
        print(format_table(res))
    if cfg.out:
        with open(cfg.out, "w") as f:
            json.dump(res, f, indent=2)
        print(f"written: {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main))
