"""The training loop: collector -> GAE -> PPO epochs -> logger -> eval -> checkpoint.

One iteration (SPEC 5), :func:`iterate`:

1. set the learning rate of this iteration (linear, ``lr`` -> ``lr_final``; with
   ``agent.lr_schedule=adaptive`` or ``adaptive_update`` the update steers it and the
   optimiser keeps it);
2. seed torch from (seed, iteration); with ``collector.reset_each_iteration`` also the
   environments, which start fresh episodes;
3. collect ``frames_per_batch`` steps with the current policy (sampled actions);
4. the update (:mod:`~neural_homeostat.training.update`): GAE over the whole batch,
   advantages standardised, ``epochs`` passes of shuffled minibatches;

then :func:`train` evaluates every ``eval.interval`` iterations and after the last,
logs ``train/``, ``loss/`` (and ``eval/``) and rewrites ``checkpoints/last.pt``.

With ``collector.reset_each_iteration`` iteration k depends only on the parameters and
optimiser state it starts from and on (seed, k). Without it (the paper's way),
episodes run on across iterations and the checkpoint holds the training environments'
state too (``collector.backend=fast``). Either way resuming from a checkpoint repeats an
uninterrupted run exactly (see :mod:`~neural_homeostat.training.run_state`).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Sequence

import torch
from omegaconf import DictConfig
from tqdm.contrib.logging import logging_redirect_tqdm

from neural_homeostat.runs.lock import locked
from neural_homeostat.training import factories, integrators
from neural_homeostat.training.config import ADAPTIVE_SCHEDULES, task_config, validate
from neural_homeostat.training.evaluate import (EvalResult, make_eval_env, nan_metrics,
                                               test_runs)
from neural_homeostat.training.loggers import open_loggers
from neural_homeostat.training.metrics import (batch_episodes, batch_metrics, columns,
                                               eval_keys)
from neural_homeostat.training.progress_report import (Job, ProgressReport, log_lines,
                                                       log_to_file, plan_lines,
                                                       summary_lines, tell)
from neural_homeostat.training.run_state import (
    Progress, begin, container, finish, flat, machine_note, open_run, report_line,
    restore_collector, run_directory, save, summary, unsaved_start, write_summary)
from neural_homeostat.training.runtime import (TrainingInterrupted, machine_kind,
                                               stopped, torch_threads, watch_ctrl_c)
from neural_homeostat.training.schedule import Stream, derive_seed, linear_lr
from neural_homeostat.training.update import ppo_update

def train(cfg: DictConfig, run_dir: str | Path | None = None,
          overrides: Sequence[str] = (), job: Job | None = None) -> dict[str, Any]:
    """Runs one training run, or continues one (``cfg.resume``); returns the summary.

    The run holds its directory's lock throughout (:mod:`~neural_homeostat.runs.lock`):
    a second writer fails at once, and a new run never writes into a directory that
    holds another run's files.

    Args:
      cfg: the composed config (``conf/config.yaml``).
      run_dir: where a new run writes (a resumed run writes in its own directory).
      overrides: the command line's overrides (Hydra's ``overrides.task``); a resumed
        run names those it ignores, and refuses another task.
      job: where the run stands in a sweep, for what the run prints
        (:func:`~neural_homeostat.training.progress_report.sweep_job`).

    Raises:
      ConfigError: a value the run cannot use.
      CheckpointError: ``resume`` points at a missing or damaged checkpoint.
      RunDirError: the directory holds another run's files, or another run writes in it.
      TrainingInterrupted: Ctrl-C (TrainingTerminated: SIGTERM); the last completed
        iteration is checkpointed.
    """
    run_dir = run_directory(cfg, run_dir)
    with locked(run_dir):
        cfg, state = open_run(cfg, run_dir, overrides)
        return _run(cfg, run_dir, state, job)


def _run(cfg: DictConfig, run_dir: Path, state: dict[str, Any] | None,
         job: Job | None = None) -> dict[str, Any]:
    """:func:`train` once its directory is locked and its checkpoint read."""
    started = time.monotonic()
    validate(cfg)
    device = factories.pick_device(cfg.device)
    task = task_config(cfg.env)
    env_root = cfg.env.seed if cfg.env.seed is not None else cfg.seed

    env_fn = factories.env_maker(cfg)
    obs_dim, action_dim = factories.env_sizes(env_fn)
    torch.manual_seed(derive_seed(cfg.seed, Stream.INIT))
    learner = factories.make_learner(cfg.agent, obs_dim, action_dim, device,
                                     int(cfg.collector.num_envs))
    # A new run's start leaves its first checkpoint, or nothing (unsaved_start).
    with unsaved_start(run_dir, new=state is None and not cfg.resume) as on_failure:
        progress = begin(cfg, run_dir, state, learner)
        note = machine_note(progress, machine_kind())
        if note is not None and state is not None:  # once, in train.log and on stderr
            log_to_file(note, logging.WARNING)
            tell(note)
        if progress.iteration >= cfg.iterations:
            out = finish(cfg, run_dir, progress, learner, env_root, task, device)
            log_lines(summary_lines(out, run_dir, cfg, None, job))
            return out
        start = progress.iteration
        title = f"{task.name}/{cfg.reward.name}"
        log_lines(plan_lines(cfg, title, start, torch.cuda.is_available(), job))
        seeds = {"seed": int(cfg.seed), "env_root": int(env_root),
                 "train_env": derive_seed(env_root, Stream.TRAIN_ENV, start)}

        resuming = state is not None
        logger = open_loggers(run_dir, cfg, columns(task.food_kinds),
                              resume_from=start if resuming else None)
        on_failure.append(logger.close)
        if state is None:
            logger.log_hparams(flat(container(cfg)))
            save(run_dir, progress, learner, cfg, seeds)  # Ctrl-C in iteration 1 keeps it

    collector = factories.make_collector(cfg.collector, env_fn, learner.actor, device,
                                         seeds["train_env"])
    if not cfg.collector.reset_each_iteration:
        collector.set_seed(seeds["train_env"])
        collector.reset()
        restore_collector(collector, state, cfg)
    eval_env = make_eval_env(cfg, env_root)

    report = ProgressReport(cfg, title, start, job)
    watched = report.collector(collector)  # tells the bar when collection ends
    result: EvalResult | None = None
    saved = progress.iteration  # the iteration whose checkpoint is on disk
    with watch_ctrl_c() as ctrl_c:
        try:
            with logging_redirect_tqdm():
                for k in range(start, cfg.iterations):
                    row = iterate(k, cfg, watched, learner, progress, env_root, task)
                    done = progress.iteration
                    if done % cfg.eval.interval == 0 or done == cfg.iterations:
                        with report.evaluation():
                            result = test_runs(done, cfg, eval_env, learner, env_root,
                                               task, device)
                        row.update(result.metrics())
                    # The row, its checkpoint, then the loggers (see loggers): a
                    # Ctrl-C waits for all three.
                    with ctrl_c.held():
                        logger.record(row)
                        save(run_dir, progress, learner, cfg, seeds, collector)
                        saved = progress.iteration
                        logger.publish(row)
                    report.iteration_done(row, progress,
                                          report_line(row, progress, cfg.iterations))
        except BaseException as err:
            if not (isinstance(err, KeyboardInterrupt) or ctrl_c.is_set()):
                raise
            raise stopped(run_dir, saved, ctrl_c.signum) from None
        finally:
            report.close()
            logger.close()
            collector.shutdown(raise_on_error=False)
            eval_env.close(raise_if_closed=False)

    out = write_summary(run_dir, summary(cfg, task.name, progress, result))
    log_lines(summary_lines(out, run_dir, cfg, time.monotonic() - started, job,
                            resumed=resuming))
    return out


def iterate(k: int, cfg: DictConfig, collector, learner: factories.Learner,
            progress: Progress, env_root: int, task: Any) -> dict[str, Any]:
    """Iteration ``k`` (0-based): seed, collect, update; its metrics row (eval/ NaN)."""
    if str(cfg.agent.lr_schedule) in ADAPTIVE_SCHEDULES:
        lr = learner.lr  # agent.lr at the start, then where the update left it
    else:
        lr = linear_lr(k, cfg.iterations, cfg.agent.lr, cfg.agent.lr_final)
        learner.set_lr(lr)
    integrators.set_for_iteration(collector, k, cfg)
    if cfg.collector.reset_each_iteration:
        collector.set_seed(derive_seed(env_root, Stream.TRAIN_ENV, k))
        collector.reset()
    torch.manual_seed(derive_seed(cfg.seed, Stream.TRAIN_TORCH, k))

    t0 = time.perf_counter()
    with torch_threads(cfg.threads.collect):
        batch = collector.next()
    t1 = time.perf_counter()
    episodes = batch_episodes(batch, cfg.collector.max_episode_steps,
                              task.viability_bound)
    metrics = batch_metrics(batch, episodes)  # before the update may scale the rewards
    with torch_threads(cfg.threads.learn):
        losses = ppo_update(batch, learner, cfg.agent)
        learner.observe(batch)
    collector.update_policy_weights_()
    t2 = time.perf_counter()

    progress.add(batch.numel(), episodes)
    return {
        "iteration": progress.iteration, "frames": progress.frames,
        **metrics, **losses,
        "train/deaths_cumulative": float(progress.counters.deaths),
        "train/physics_errors_cumulative": float(progress.counters.physics_errors),
        "train/lr": lr,
        "train/fps": batch.numel() / max(t1 - t0, 1e-9),
        "train/time_collect_s": t1 - t0,
        "train/time_update_s": t2 - t1,
        **nan_metrics(eval_keys(task.food_kinds)),
    }


__all__ = ["TrainingInterrupted", "iterate", "train"]
