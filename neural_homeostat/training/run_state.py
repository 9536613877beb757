"""Where a run stands, and how it is saved and resumed.

:class:`Progress` is what the loop carries between iterations; :func:`checkpoint_payload`
is everything a resumed run needs (networks, optimiser, progress, random generators,
seeds, the config and, episodes running on, the training environments' state);
:func:`restore` and :func:`restore_collector` put it back, and :func:`resumed_config`
takes the stored config with the runtime keys of the new command line.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import logging
import math
import shutil
from pathlib import Path
from typing import Any, Sequence

from omegaconf import DictConfig, OmegaConf
import torch
from omegaconf.errors import OmegaConfBaseException

from neural_homeostat.runs import checkpoint as ckpt
from neural_homeostat.runs.directory import (check_new_run, foreign_files, has_checkpoint,
                                             unstarted_run)
from neural_homeostat.runs.files import (RunDirError, copy_atomic, remove_temporaries,
                                         write_text_atomic)
from neural_homeostat.runs.layout import (CONFIG_FILE, HYDRA_OWN_FILES, LOCK_FILE,
                                          RESUMED_DIR, SUMMARY_FILE, last_checkpoint,
                                          snapshot)
from neural_homeostat.runs.lock import requeued
from neural_homeostat.training import factories
from neural_homeostat.training.collector import BatchCollector
from neural_homeostat.training.config import ENV_SCHEMAS, ConfigError
from neural_homeostat.training.evaluate import make_eval_env, test_runs
from neural_homeostat.training.factories import Learner

log = logging.getLogger(__name__)

RUNTIME_KEYS = ("resume", "progress", "device")
"""Keys a resumed run takes from its command line; the rest comes from the checkpoint."""


@dataclasses.dataclass
class Counters:
    """Cumulative statistics of the collected experience."""

    deaths: int = 0
    physics_errors: int = 0
    episodes: int = 0


@dataclasses.dataclass
class Progress:
    """Where the run stands between iterations (all of it goes in the checkpoint)."""

    iteration: int = 0
    """Iterations completed."""
    frames: int = 0
    """Environment steps collected."""
    counters: Counters = dataclasses.field(default_factory=Counters)
    recent: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=100))
    """Lengths of the last 100 training episodes that ended (the progress bar's)."""
    machines: list[str] | None = dataclasses.field(default_factory=list)
    """The kinds of machine the run has run on (:func:`~.runtime.machine_kind`), the
    one it started on first; None for a run resumed from a checkpoint of a version
    that did not record them (the kind it started on is unknown)."""

    def add(self, frames: int, episodes) -> None:
        self.iteration += 1
        self.frames += frames
        self.counters.deaths += episodes.deaths
        self.counters.physics_errors += episodes.physics_errors
        self.counters.episodes += len(episodes.lengths)
        self.recent.extend(int(x) for x in episodes.lengths)

    @property
    def recent_length(self) -> float:
        return sum(self.recent) / len(self.recent) if self.recent else math.nan


def checkpoint_payload(progress: Progress, learner: Learner, cfg: DictConfig,
                       seeds: dict[str, int], collector=None) -> dict[str, Any]:
    """Everything :func:`train` needs to continue the run (see ``checkpoint``), with
    the state of the training environments when ``collector`` can give it."""
    payload = {"iteration": progress.iteration, "frames": progress.frames,
               **learner.state_dict(),
               "counters": dataclasses.asdict(progress.counters),
               "recent_lengths": list(progress.recent), "rng": ckpt.rng_state(),
               "machines": list(progress.machines or ()),
               "seeds": seeds, "config": container(cfg)}
    if isinstance(collector, BatchCollector) and not cfg.collector.reset_each_iteration:
        payload["collector"] = collector.env_state()
    return payload


def restore_collector(collector, state: dict[str, Any] | None, cfg: DictConfig) -> None:
    """Puts the training environments back where the checkpoint left them, if it holds
    their state; otherwise (torchrl's collectors, or an older checkpoint) the resumed
    run starts fresh episodes, and says so."""
    if state is None or cfg.collector.reset_each_iteration:
        return
    if "collector" in state and isinstance(collector, BatchCollector):
        try:
            collector.load_env_state(state["collector"])
        except (KeyError, ValueError) as err:
            raise ckpt.CheckpointError(f"the checkpoint's environment state does not "
                                       f"fit this run: {err}") from None
        return
    log.info("the checkpoint holds no environment state: the training episodes "
             "start afresh")


def restore(state: dict[str, Any], learner: Learner) -> Progress:
    """Loads a checkpoint into ``learner`` and the global generators; its progress."""
    learner.load_state_dict(state)
    ckpt.set_rng_state(state["rng"])
    progress = Progress(int(state["iteration"]), int(state["frames"]),
                        Counters(**state["counters"]))
    progress.recent.extend(state.get("recent_lengths", []))
    machines = state.get("machines")
    progress.machines = [str(k) for k in machines] if machines else None
    return progress


def machine_note(progress: Progress, kind: str) -> str | None:
    """What a resumed run says of the machine it continues on (``kind``), once, and
    records ``kind`` in ``progress.machines``: a warning when the run was started on a
    machine of another kind (its floats no longer repeat that machine's), a note when
    its checkpoint recorded none (an older version's), nothing on the same kind or
    for a new run (whose first kind this records)."""
    known = progress.machines
    progress.machines = [*(known or ()), *([kind] if kind not in (known or ()) else [])]
    if known is None:
        return (f"note: this run's checkpoint records no machine kind (it was written "
                f"before runs recorded one): whether its floats repeat those of the "
                f"machine it started on is unknown; it continues on {kind} and records "
                f"that")
    if known and known[0] != kind:
        return (f"warning: this run was started on a machine of kind {known[0]} and "
                f"continues on one of kind {kind}: it goes on, but its floats will no "
                f"longer repeat those of an unbroken run on the first machine "
                f"(docs/training.md, \"What is exact on which machine\")")
    return None


def container(cfg: DictConfig) -> dict[str, Any]:
    """The config as plain, resolved Python values (enums as their names)."""
    return OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)


def flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    """A nested dict as one level of dotted keys."""
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for k, v in tree.items():
            out.update(flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: tree}


def given_keys(overrides: Sequence[str]) -> list[tuple[str, str]]:
    """``(key, text)`` of each command-line override (Hydra's ``overrides.task``):
    ``agent.epochs=3`` gives ``("agent.epochs", "agent.epochs=3")``, a group choice
    ``env=thermal`` gives ``("env", "env=thermal")``."""
    out = []
    for text in overrides:
        name = text.partition("=")[0].lstrip("~+").split("@")[0].replace("/", ".")
        out.append((name, text))
    return out


def resumed_config(cfg: DictConfig, stored: dict[str, Any],
                   overrides: Sequence[str] = ()) -> DictConfig:
    """The stored config of the run being resumed, with the runtime keys of ``cfg``.

    A key the stored config lacks (one added to the schema since) takes its value from
    ``cfg``. ``overrides`` are the keys the command line gave (Hydra's
    ``overrides.task``): another task than the stored one is an error; a warning
    lists the others whose value differs from the stored one (they are ignored).

    Raises:
      CheckpointError: the stored config does not fit this version.
      ConfigError: ``overrides`` ask for another task.
    """
    env_name = stored.get("env", {}).get("name")
    if env_name not in ENV_SCHEMAS:
        raise ckpt.CheckpointError(f"the checkpoint's config has an unknown env "
                                   f"{env_name!r}")
    base = cfg.copy()
    base.env = OmegaConf.structured(ENV_SCHEMAS[env_name])
    try:
        stored_cfg = OmegaConf.merge(base, stored)
    except Exception as err:  # OmegaConf's errors for a key or type that changed
        raise ckpt.CheckpointError(f"the checkpoint's config does not fit this version "
                                   f"({str(err).splitlines()[0]})") from None
    ignored = []
    for key, text in given_keys(overrides):
        if key.split(".")[0] in RUNTIME_KEYS:
            continue
        asked_task = str(OmegaConf.select(cfg, "env.name"))
        if key in ("env", "env.name") and asked_task != env_name:
            raise ConfigError(f"the run to resume is a {env_name} run; {text} asks for "
                              f"another task (a resumed run keeps its own: leave "
                              f"{key}= out, or start a new run without resume=)")
        if _value(cfg, key) is None or _value(cfg, key) != _value(stored_cfg, key):
            ignored.append(text)
    if ignored:
        log.warning("resume: the run's own config is used; ignoring %s",
                    ", ".join(ignored))
    for key in RUNTIME_KEYS:
        stored_cfg[key] = cfg[key]
    return stored_cfg


def _value(cfg: DictConfig, key: str) -> str | None:
    """What a command-line ``key`` set, as text, to compare with the stored run: a
    value, or for a group choice (``reward=homeo``) the option's name and schema;
    None if ``cfg`` has no such key (``experiment``, an overlay and no key)."""
    node = OmegaConf.select(cfg, key, default=_ABSENT)
    if node is _ABSENT:
        return None
    if isinstance(node, DictConfig):
        return f"{OmegaConf.get_type(node).__name__}:{node.get('name', '')}"
    return str(node)


_ABSENT = object()


def run_directory(cfg: DictConfig, run_dir: str | Path | None) -> Path:
    """Where :func:`train` writes: the run of ``cfg.resume``, else ``run_dir``."""
    if cfg.resume:
        return Path(cfg.resume)
    if run_dir is None:
        raise ConfigError("train() needs a run directory for a new run")
    return Path(run_dir)


def open_run(cfg: DictConfig, run_dir: Path, overrides: Sequence[str] = ()
             ) -> tuple[DictConfig, dict[str, Any] | None]:
    """The config and checkpoint of the run :func:`train` is to do in ``run_dir``
    (:func:`run_directory`), whose lock the caller holds: a new run (checkpoint None;
    the directory must hold no other run's files), or, with ``cfg.resume``, the
    stored run, whose killed writers' temporary files are removed. A requeued Slurm
    job (:func:`~neural_homeostat.runs.requeued`) whose directory holds a
    checkpoint of this very config continues it, as ``resume=`` would."""
    if not cfg.resume:
        if requeued() and has_checkpoint(run_dir):
            state = _own_checkpoint(cfg, run_dir)
            log.info("requeued Slurm job: continuing its run in %s", run_dir)
            return resumed_config(cfg, state["config"]), state
        check_new_run(run_dir)
        return cfg, None
    if not has_checkpoint(run_dir) and unstarted_run(run_dir):
        return _restart(cfg, run_dir, overrides), None
    path = last_checkpoint(run_dir)
    state = ckpt.load(path)
    check_own_checkpoint(run_dir, state["config"], path)
    _remove_temporaries(run_dir)
    return resumed_config(cfg, state["config"], overrides), state


def check_own_checkpoint(run_dir: Path, stored: dict[str, Any], path: Path) -> None:
    """Before a run resumes: its ``config.yaml`` and the config its checkpoint
    (``path``) holds must be one run's. A ``config.yaml`` that is missing or damaged (it
    does not parse, or lost its last line's end to a kill) is written again from the
    checkpoint, with a warning; one of another run (another task, reward, seed, any
    value but :data:`RUNTIME_KEYS`) is an error: a checkpoint copied in from elsewhere
    would continue, and write the summary of, a run that is not this one.

    Raises:
      CheckpointError: the two are of different runs.
    """
    config_file = run_dir / CONFIG_FILE
    try:
        text = config_file.read_text()
        written = OmegaConf.to_container(OmegaConf.create(text)) if text.endswith("\n") \
            else None
    except (OSError, ValueError, OmegaConfBaseException):  # (yaml's errors are these)
        written = None
    if not isinstance(written, dict):
        write_text_atomic(config_file, OmegaConf.to_yaml(OmegaConf.create(stored)))
        log.warning("%s was missing or damaged: written again from the checkpoint's "
                    "config (%s)", config_file, path)
        return
    theirs, mine = (
        {k: v for k, v in flat(c).items() if k.split(".")[0] not in RUNTIME_KEYS}
        for c in (stored, written))
    first = ("env.name", "reward.name", "seed")
    differ = sorted((k for k in theirs.keys() | mine.keys()
                     if theirs.get(k, _ABSENT) != mine.get(k, _ABSENT)),
                    key=lambda k: (k not in first, first.index(k) if k in first else 0, k))
    if differ:
        def value(tree: dict[str, Any], k: str) -> str:
            return repr(tree[k]) if k in tree else "absent"
        shown = "; ".join(f"{k} is {value(theirs, k)} there and {value(mine, k)} in "
                          f"{CONFIG_FILE}" for k in differ[:3])
        more = f" (and {len(differ) - 3} more)" if len(differ) > 3 else ""
        raise ckpt.CheckpointError(
            f"{path} is the checkpoint of another run than {config_file}: {shown}{more};"
            f" a run continues only from its own checkpoint")


def _restart(cfg: DictConfig, run_dir: Path, overrides: Sequence[str]) -> DictConfig:
    """The config of a run killed before its first checkpoint (``kill -9`` after its
    ``config.yaml``: :func:`~neural_homeostat.runs.unstarted_run`), which
    ``resume=`` starts again from iteration 0: the stored config, with the files of
    the killed start (but for ``config.yaml``, Hydra's and ``resumed/``) removed."""
    import yaml
    try:
        stored = yaml.safe_load((run_dir / CONFIG_FILE).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ckpt.CheckpointError(f"{run_dir / CONFIG_FILE} cannot be read ({err})"
                                   ) from None
    if not isinstance(stored, dict):
        raise ckpt.CheckpointError(f"{run_dir / CONFIG_FILE} holds no config")
    _remove_all_but(run_dir, (*HYDRA_OWN_FILES, LOCK_FILE, CONFIG_FILE, RESUMED_DIR))
    log.info("%s stopped before its first checkpoint: starting it again from "
             "iteration 0", run_dir)
    return resumed_config(cfg, stored, overrides)


def _remove_all_but(run_dir: Path, keep: Sequence[str]) -> None:
    """Removes every entry of ``run_dir`` but those named in ``keep``."""
    for name in foreign_files(run_dir, tuple(keep)):
        path = run_dir / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def _remove_temporaries(run_dir: Path) -> None:
    for folder in (run_dir, ckpt.checkpoint_dir(run_dir)):
        for tmp in remove_temporaries(folder):
            log.info("removed %s, left by a writer that was killed", tmp)


def _own_checkpoint(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The checkpoint in ``run_dir`` of a requeued job's earlier attempt: its config
    must be ``cfg`` (but for :data:`RUNTIME_KEYS`), else RunDirError: the directory
    holds another run, which a new run never writes into."""
    state = ckpt.load(last_checkpoint(run_dir))
    mine = {k: v for k, v in flat(container(cfg)).items()
            if k.split(".")[0] not in RUNTIME_KEYS}
    theirs = {k: v for k, v in flat(state["config"]).items()
              if k.split(".")[0] not in RUNTIME_KEYS}
    differ = sorted(k for k in mine.keys() | theirs.keys()
                    if mine.get(k, _ABSENT) != theirs.get(k, _ABSENT))
    if differ:
        raise RunDirError(f"{run_dir} holds a run of another config (it differs in "
                          f"{', '.join(differ[:4])}{' ...' if len(differ) > 4 else ''}); "
                          f"a requeued job continues only its own run")
    _remove_temporaries(run_dir)
    return state


def begin(cfg: DictConfig, run_dir: Path, state: dict[str, Any] | None,
          learner: Learner) -> Progress:
    """The progress the run starts from: the checkpoint's, loaded into ``learner`` and
    the global generators, or, for a new run, none (its directory and
    ``config.yaml`` are written)."""
    if state is not None:
        progress = restore(state, learner)
        log.info("resuming %s at iteration %d of %d", run_dir, progress.iteration,
                 cfg.iterations)
        return progress
    run_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(run_dir / CONFIG_FILE, OmegaConf.to_yaml(cfg, resolve=True))
    log.info("new run in %s: %d iterations", run_dir, cfg.iterations)
    return Progress()


@contextlib.contextmanager
def unsaved_start(run_dir: Path, new: bool):
    """A new run's start, from its ``config.yaml`` to its first checkpoint (iteration
    0): if it fails or is stopped before that checkpoint is on disk (Ctrl-C, SIGTERM,
    a full disk), what it wrote is removed, so the directory holds no part of a run
    (a new run may start in it; ``resume=`` could not continue one without a
    checkpoint). The run's lock is held, and :func:`open_run` found nothing but
    Hydra's files and the lock there, so all else is this start's. Yields a list of
    callables (the loggers' ``close``) called first. ``new`` False: a resumed run,
    left as it is."""
    on_failure: list = []
    try:
        yield on_failure
    except BaseException:
        for close in reversed(on_failure):
            try:
                close()
            except Exception:  # pylint: disable=broad-except
                pass
        if new and not has_checkpoint(run_dir):
            _remove_all_but(run_dir, (*HYDRA_OWN_FILES, LOCK_FILE))
            log.info("%s: the run stopped before its first checkpoint; removed what it "
                     "had written", run_dir)
        raise


def save(run_dir: Path, progress: Progress, learner: Learner, cfg: DictConfig,
         seeds: dict[str, int], collector=None) -> None:
    """Rewrites ``checkpoints/last.pt`` (and keeps a copy every
    ``checkpoint.interval`` iterations)."""
    path = ckpt.save(last_checkpoint(run_dir),
                     checkpoint_payload(progress, learner, cfg, seeds, collector))
    k, every = progress.iteration, cfg.checkpoint.interval
    if every and k and k % every == 0:
        copy_atomic(path, snapshot(run_dir, k))  # never a truncated iter_*.pt


def summary(cfg: DictConfig, task_name: str, progress: Progress,
                 result: Any) -> dict[str, Any]:
    """``summary.json``: the last evaluation and the run's cumulative counts."""
    return {
        "iteration": progress.iteration, "frames": progress.frames, "task": task_name,
        "reward": str(cfg.reward.name), "seed": int(cfg.seed),
        "eval": result.metrics() if result is not None else {},
        "episodes": result.episodes() if result is not None else [],
        "train": {"deaths_cumulative": progress.counters.deaths,
                  "physics_errors_cumulative": progress.counters.physics_errors,
                  "episodes_cumulative": progress.counters.episodes},
    }


def _length(value: float) -> str:
    """A mean episode length: ``-`` until an episode has ended (NaN)."""
    return "-" if math.isnan(value) else f"{value:.0f}"


def report_line(row: dict[str, Any], progress: Progress, iterations: int) -> str:
    """One log line per iteration (when there is no progress bar)."""
    line = (f"iteration {progress.iteration}/{iterations}  frames {progress.frames}  "
            f"fps {row['train/fps']:.0f}  collect {row['train/time_collect_s']:.1f}s  "
            f"update {row['train/time_update_s']:.1f}s  ep_len "
            f"{_length(progress.recent_length)}  deaths {progress.counters.deaths}")
    if not math.isnan(row.get("update/kl", math.nan)):
        line += f"  kl {row['update/kl']:.4f}"
    if not math.isnan(row["eval/length_mean"]):
        line += f"  eval length {row['eval/length_mean']:.0f}"
    return line


def finish(cfg: DictConfig, run_dir: Path, progress: Progress,
           learner: factories.Learner, env_root: int, task: Any,
           device: torch.device) -> dict[str, Any]:
    """A run whose checkpoint holds all its iterations: its ``summary.json``; or, when
    the run was killed after its last checkpoint and before writing that file, the
    final evaluation again (seeded as it was, from (seed, iteration)) and the summary
    it gives, the same as the lost one."""
    path = run_dir / SUMMARY_FILE
    try:
        out = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        log.info("%s has completed all %d iterations but has no %s: evaluating its "
                 "last checkpoint", run_dir, cfg.iterations, SUMMARY_FILE)
    else:
        log.info("%s has completed all %d iterations", run_dir, cfg.iterations)
        return out
    eval_env = make_eval_env(cfg, env_root)
    try:
        result = test_runs(progress.iteration, cfg, eval_env, learner, env_root, task,
                           device)
    finally:
        eval_env.close(raise_if_closed=False)
    return write_summary(run_dir, summary(cfg, task.name, progress, result))


def write_summary(run_dir: Path, out: dict[str, Any]) -> dict[str, Any]:
    """Writes ``summary.json`` (atomically); returns ``out``."""
    write_text_atomic(run_dir / SUMMARY_FILE, json.dumps(out, indent=2))
    return out


__all__ = ["CONFIG_FILE", "Counters", "Progress", "RUNTIME_KEYS", "begin",
           "check_own_checkpoint", "finish", "machine_note",
           "checkpoint_payload", "container", "flat", "given_keys", "open_run",
           "report_line", "restore", "restore_collector", "resumed_config",
           "run_directory", "save", "summary", "unsaved_start", "write_summary"]
