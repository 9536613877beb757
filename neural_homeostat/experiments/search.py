"""A hyperparameter search over the learner's levers, on a short proxy budget.

    python -m neural_homeostat.experiments.search study=results/search/trp_homeo \\
        runs=../search_runs trials=12 jobs=2

Optuna (TPE, seeded) proposes the levers of :func:`suggest` on top of an experiment
overlay (``base=fast``); each trial is one ``train.py`` run of ``frames`` steps on
the tuning seeds (``seeds``, not the seeds of the final runs), one physics and one
torch thread each, ``jobs`` trials at once. Its objective is the mean over seeds of
the final test episode length (``eval_episodes`` episodes capped at
``eval_max_steps``), higher is better.

The study lives in ``<study>/journal.log`` (Optuna's journal storage, a text file):
run the same command again and it carries on. A trial that a Ctrl-C or a kill left
unfinished resumes its run directory (exact) before new trials start. After every
trial ``<study>/trials.csv`` (number, parameters, objective, seed, frames, wall
time, load) and ``<study>/search.png`` are written again; commit the study folder.
The run directories (``runs``, outside the repository) hold each trial's
``metrics.csv`` and checkpoints.

What a long campaign does to it (docs/training.md, "When a run or a search is
interrupted"):

- a call killed mid-trial (SIGKILL): the trial stays unfinished in the journal and
  the next call resumes its run; a ``train.py`` the killed call left running is
  waited for (one ``error:`` line naming it), never taken for a failed trial; a
  trial whose ``train.py`` is killed by a signal stops the call in one ``error:``
  line, the trial unfinished, not failed;
- a call stopped by SIGTERM (Slurm's ``scancel`` or time limit, ``kill``): the
  signal is passed on to its trials' ``train.py``, which checkpoint and exit, and the
  call ends as a Ctrl-C does, exit status 143, its trials unfinished for the next call;
- two calls on one study: the second refuses in one ``error:`` line naming the
  first (the study folder's ``.lock``, as a run directory's, :mod:`~neural_homeostat.runs.lock`);
- a journal a kill cut short: its half-written last record is dropped with one
  warning line; a line that is no record, or a journal that lost trials
  ``trials.csv`` lists, is refused in one ``error:`` line, changing nothing.

Needs ``optuna`` (``pip install -e ".[search]"``) and the repository's ``train.py``
and ``conf/`` (run it from the repository root).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import pandas as pd

from neural_homeostat.cli import UsageError, parse_args, run_main
from neural_homeostat.runs.directory import has_checkpoint, unstarted_run
from neural_homeostat.runs.files import RunDirError
from neural_homeostat.runs.layout import LOCK_FILE, METRICS_FILE, SUMMARY_FILE
from neural_homeostat.runs.lock import RunLock, live_holder

JOURNAL, TRIALS, FIGURE = "journal.log", "trials.csv", "search.png"


@dataclasses.dataclass
class SearchConfig:
    """Optuna search of the CPU recipe's levers on a proxy budget (resumable)."""

    study: str = "results/search/trp_homeo"
    """Folder of the study: journal.log (the storage), trials.csv, search.png."""
    runs: str = "???"
    """Folder of the trials' run directories (outside the repository)."""
    trials: int = 12
    """Finished trials the study should hold when this call returns."""
    jobs: int = 2
    """Trials run at once (one core each)."""
    frames: int = 2_000_000
    """Proxy budget of a trial, in environment steps (rounded down to iterations)."""
    env: str = "trp"
    """Task of the trials."""
    reward: str = "homeo"
    """Reward of the trials."""
    seeds: str = "1000"
    """Tuning seeds, comma-separated: each trial trains once per seed."""
    sampler_seed: int = 0
    """Seed of the TPE sampler."""
    startup_trials: int = 6
    """Trials drawn at random before TPE models the results."""
    base: str = "fast"
    """The experiment overlay the trials start from (conf/experiment/)."""
    eval_episodes: int = 10
    """Test episodes at the end of a trial (and half-way)."""
    eval_max_steps: int = 20000
    """Cap on a test episode of a trial, in control steps."""
    train_script: str = "train.py"
    """The training entry point (the repository's train.py)."""
    extra: str = ""
    """More overrides for every trial, space-separated (e.g. env.n_red=6)."""


SPACE: dict[str, tuple] = {
    "agent.gamma": (0.99, 0.995, 0.998, 0.999),
    "agent.lmbda": (0.9, 0.95, 0.98),
    "agent.lr": (1e-4, 1e-3),                  # log-uniform
    "agent.entropy_coeff": (1e-4, 1e-2),       # log-uniform
    "agent.epochs": (2, 4, 8),
    "steps_per_env": (128, 256, 512),          # frames_per_batch / num_envs
    "minibatches": (2, 4, 8),                  # per epoch
    "agent.hidden": ("[256,64]", "[256,256]", "[64,64]"),
    "agent.obs_norm": (True, False),
    "agent.reward_scale": (True, False),
    "agent.layer_norm": (False, True),
}
"""The levers and their ranges: a choice among the values, or (low, high) for the
two log-uniform floats."""

LOG_UNIFORM = ("agent.lr", "agent.entropy_coeff")


def suggest(trial) -> dict[str, Any]:
    """The levers of one trial, drawn from :data:`SPACE`."""
    out: dict[str, Any] = {}
    for name, values in SPACE.items():
        if name in LOG_UNIFORM:
            out[name] = trial.suggest_float(name, *values, log=True)
        else:
            out[name] = trial.suggest_categorical(name, list(values))
    return out


def overrides(params: dict[str, Any], num_envs: int, frames: int) -> list[str]:
    """``train.py`` overrides of a trial's levers for a budget of ``frames`` steps."""
    steps = int(params["steps_per_env"])
    batch = num_envs * steps
    iterations = max(1, frames // batch)
    out = [f"collector.frames_per_batch={batch}", f"iterations={iterations}",
           f"agent.minibatch_size={batch // int(params['minibatches'])}",
           f"eval.interval={max(1, iterations // 2)}",
           f"checkpoint.interval={max(1, iterations // 4)}"]
    for name, value in params.items():
        if name.startswith("agent."):
            text = str(value).lower() if isinstance(value, bool) else str(value)
            out.append(f"{name}={text}")
    return out


def cpu_model() -> str:
    """This machine's CPU, as ``/proc/cpuinfo`` names it, and its core count."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores"


def _base_overlay(base: str, conf: Path) -> dict[str, Any]:
    """The values of the experiment overlay ``base`` (``conf/experiment/<base>.yaml``)."""
    import yaml

    path = conf / "experiment" / f"{base}.yaml"
    if not path.is_file():
        raise UsageError(f"base={base}: no {path}")
    return yaml.safe_load(path.read_text()) or {}


SETUP = ("task", "frames", "base", "base_values")
"""What a study's trials share, stored with it (Optuna's user attributes): a call that
asks for another task, budget, base overlay or base values is refused."""


def check_setup(stored: dict[str, Any], setup: dict[str, Any], folder: Path) -> None:
    """Refuses (:class:`UsageError`) a call on a study with trials whose stored
    :data:`SETUP` differs from this call's: its trials would not compare."""
    for key in SETUP:
        if key not in stored or stored[key] == setup[key]:
            continue
        if key == "base_values":
            raise UsageError(
                f"study={folder}: conf/experiment/{setup['base']}.yaml is not what it was "
                f"when the study's trials ran (they share one base); carry the study on "
                f"with a base= that holds those values, or start a new study= folder")
        name = {"task": "env/reward"}.get(key, key)
        raise UsageError(f"study={folder} was made with {name}={stored[key]}, this call "
                         f"asks {name}={setup[key]}: its trials would not compare; use "
                         f"the study's, or start a new study= folder")


class TrialFailed(RuntimeError):
    """A trial's training run failed (its exit status and log in the message)."""


class TrialStopped(Exception):
    """A trial that cannot go on now, through no fault of its levers: its ``train.py``
    was killed by a signal, or its run is still written by one an earlier, killed call
    left running. It stays unfinished (RUNNING) in the study; the next call resumes
    its run."""


@contextlib.contextmanager
def study_lock(folder: Path) -> Iterator[None]:
    """Holds ``<folder>/.lock`` (a run directory's lock, :class:`RunLock`) for a search
    call: a second call on the same study refuses at once, naming the first's PID and
    host, and one left by a killed call is taken over with a warning."""
    lock = RunLock(folder)
    try:
        lock.acquire()
    except RunDirError as err:
        raise UsageError(f"study={folder}: {err}; one search call at a time per study: "
                         f"let that one end (or stop it), then run this command again"
                         ) from None
    try:
        yield
    finally:
        lock.release()


def prepare_journal(journal: Path) -> list[str]:
    """Checks the study's journal before Optuna opens it (the study's lock held, so no
    other call writes it); the warnings to print.

    A last record a kill cut short (the file does not end in a newline) is dropped:
    Optuna skips it but appends its next record to it, so that record is lost too
    (Optuna 5.1 then fails with an AttributeError asking for the next trial). An Optuna
    lock file a killed call left (``journal.log.lock``, which Optuna waits 30 s for) is
    removed.

    Raises:
      UsageError: a complete line is no record (the file was damaged otherwise);
        nothing is changed.
    """
    notes = []
    try:
        data = journal.read_bytes()
    except FileNotFoundError:
        return notes
    except OSError as err:
        raise UsageError(f"{journal} cannot be read ({err.strerror or err})") from None
    lines = data.split(b"\n")
    tail = lines.pop()  # what follows the last newline: b"" when the file is whole
    for number, line in enumerate(lines, 1):
        try:
            record = json.loads(line)
        except ValueError:
            record = None
        if not isinstance(record, dict):
            raise UsageError(
                f"{journal} is damaged: line {number} of {len(lines) + bool(tail)} is no "
                f"Optuna record ({line[:40].decode('utf-8', 'replace')!r}); the study is "
                f"left as it is, {TRIALS} too: restore {JOURNAL} from a copy (where the "
                f"study is committed: git checkout -- {journal}) or cut it before line "
                f"{number} (what it recorded from there on is forgotten), then run the "
                f"same command again")
    if tail:
        os.truncate(journal, len(data) - len(tail))
        notes.append(f"warning: {journal}: dropped its last record, which a kill cut "
                     f"short ({len(tail)} bytes: {tail[:40].decode('utf-8', 'replace')!r}"
                     f"...); the study goes on without it")
    optuna_lock = journal.with_name(journal.name + ".lock")
    if os.path.lexists(optuna_lock):
        optuna_lock.unlink()
        notes.append(f"warning: removed {optuna_lock}, left by a search call killed "
                     f"while it wrote the journal")
    return notes


def check_trials_kept(storage, folder: Path) -> None:
    """Before the study is opened for writing: every trial ``<folder>/trials.csv``
    lists is in the journal. A journal that lost trials (emptied, replaced, cut short
    by hand) would otherwise start the study afresh and write a ``trials.csv``
    without them.

    Raises:
      UsageError: trials are missing; nothing is changed."""
    table = folder / TRIALS
    try:
        listed = {int(n) for n in pd.read_csv(table)["number"]}
    except (OSError, KeyError, ValueError):  # none yet, or not one of ours
        return
    try:
        study_id = storage.get_study_id_from_name(folder.name)
        have = {t.number for t in storage.get_all_trials(study_id, deepcopy=False)}
    except KeyError:
        have = set()
    lost = sorted(listed - have)
    if lost:
        shown = ", ".join(map(str, lost[:6])) + (", ..." if len(lost) > 6 else "")
        raise UsageError(
            f"{table} lists trial{'s' * (len(lost) > 1)} {shown} that "
            f"{folder / JOURNAL} does not hold: the journal lost records; the study is "
            f"left as it is, {TRIALS} too: restore {JOURNAL} from a copy (where the "
            f"study is committed: git checkout -- {folder / JOURNAL}), then run the same "
            f"command again")


class Search:
    """One call of the search: its config, storage and trial runner."""

    def __init__(self, cfg: SearchConfig) -> None:
        try:
            import optuna
        except ImportError:
            raise UsageError("the search needs optuna: pip install -e \".[search]\"") from None
        self.optuna = optuna
        self.cfg = cfg
        self.script = Path(cfg.train_script).resolve()
        if not self.script.is_file():
            raise UsageError(f"train_script={cfg.train_script}: no such file (run the "
                             "search from the repository root)")
        overlay = _base_overlay(cfg.base, self.script.parent / "conf")
        self.num_envs = int(overlay.get("collector", {}).get("num_envs", 10))
        try:
            self.seeds = [int(s) for s in str(cfg.seeds).split(",") if s.strip()]
        except ValueError:
            raise UsageError(f"seeds={cfg.seeds}: expected comma-separated integers"
                             ) from None
        if not self.seeds:
            raise UsageError("seeds= names no seed")
        for key in ("trials", "jobs", "frames", "eval_episodes", "eval_max_steps"):
            if getattr(cfg, key) < 1:
                raise UsageError(f"{key} must be >= 1, got {getattr(cfg, key)}")
        if cfg.frames < self.num_envs * max(SPACE["steps_per_env"]):
            raise UsageError(f"frames={cfg.frames} is less than one iteration of the "
                             f"largest batch ({self.num_envs * max(SPACE['steps_per_env'])})")
        self.folder, self.runs = Path(cfg.study), Path(cfg.runs)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.runs.mkdir(parents=True, exist_ok=True)
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend
        journal = self.folder / JOURNAL
        for note in prepare_journal(journal):
            print(note, file=sys.stderr)
        try:
            storage = JournalStorage(JournalFileBackend(str(journal)))
            check_trials_kept(storage, self.folder)
            # (read before create_study, which appends a record even to a study it loads)
            setup = dict(zip(SETUP, (f"{cfg.env}/{cfg.reward}", cfg.frames, cfg.base,
                                     overlay)))
            stored = {st.study_name: st for st in storage.get_all_studies()}
            if self.folder.name in stored and storage.get_all_trials(
                    storage.get_study_id_from_name(self.folder.name), deepcopy=False):
                check_setup(stored[self.folder.name].user_attrs, setup, self.folder)
            self.study = optuna.create_study(
                study_name=self.folder.name, storage=storage, direction="maximize",
                load_if_exists=True)
        except UsageError:
            raise
        except Exception as err:  # Optuna's replay of records that do not fit together
            first = (str(err).strip().splitlines() or [type(err).__name__])[0]
            raise UsageError(f"{journal} cannot be read by Optuna ({first}); the study is "
                             f"left as it is: restore {JOURNAL} from a copy, then run the "
                             f"same command again") from None
        # Seeded by the trials already stored too, so a call that carries a study on
        # draws new levers (the same seed again would repeat the first call's draws),
        # and the same history gives the same draws.
        self.study.sampler = optuna.samplers.TPESampler(
            seed=cfg.sampler_seed + len(self.study.get_trials(deepcopy=False)),
            n_startup_trials=cfg.startup_trials)
        for key, value in setup.items():
            self.study.set_user_attr(key, value)
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        self.children: set[subprocess.Popen] = set()
        """The trials' ``train.py`` processes now running (a SIGTERM is passed on)."""
        self.signal: str | None = None
        """The signal that stopped this call (SIGTERM), if one did."""
        self.failure: str | None = None
        self.halt: str | None = None
        """Why a trial stopped the call, leaving it unfinished (:class:`TrialStopped`)."""

    # ----------------------------------------------------------------- trials
    def run_dir(self, number: int, seed: int) -> Path:
        return self.runs / f"trial_{number:04d}_seed{seed}"

    def command(self, params: dict[str, Any], run_dir: Path, seed: int) -> list[str]:
        cfg = self.cfg
        # (a run killed between its config.yaml and its first checkpoint, too: resume=
        # starts it again, where the new-run command would refuse its directory)
        if has_checkpoint(run_dir) or unstarted_run(run_dir):
            return [sys.executable, str(self.script), f"resume={run_dir}"]
        return [sys.executable, str(self.script), f"experiment={cfg.base}",
                f"env={cfg.env}", f"reward={cfg.reward}", f"seed={seed}",
                *overrides(params, self.num_envs, cfg.frames),
                f"eval.episodes={cfg.eval_episodes}",
                f"eval.max_steps={cfg.eval_max_steps}",
                "collector.physics_threads=1", "threads.collect=1", "threads.learn=1",
                "progress=false", *cfg.extra.split(), f"hydra.run.dir={run_dir}"]

    def train_once(self, number: int, params: dict[str, Any], seed: int) -> dict:
        run_dir = self.run_dir(number, seed)
        holder = live_holder(run_dir)
        if holder is not None:
            raise TrialStopped(
                f"trial {number}'s run {run_dir} is still being written by {holder} (a "
                f"train.py a killed search call left running; it holds "
                f"{run_dir / LOCK_FILE}); let it end or stop it, then run the same "
                f"command again: the trial resumes from its checkpoint")
        cmd = self.command(params, run_dir, seed)
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
               "HYDRA_FULL_ERROR": "0", "OMP_NUM_THREADS": "1"}
        log = run_dir.with_suffix(".log")
        t0 = time.time()
        with open(log, "a") as out:
            with self.lock:  # no trial starts once a SIGTERM has been passed on
                if self.signal is not None:  # (terminate() has set stopped too)
                    raise KeyboardInterrupt
                done = subprocess.Popen(cmd, cwd=self.script.parent, env=env,
                                        stdout=out, stderr=subprocess.STDOUT)
                self.children.add(done)
            try:
                done.wait()
            finally:
                with self.lock:
                    self.children.discard(done)
        wall = time.time() - t0
        if done.returncode in (130, 143):  # Ctrl-C or SIGTERM: the run is checkpointed
            self.stopped.set()
            raise KeyboardInterrupt
        if done.returncode < 0:  # killed by a signal (SIGKILL: the OOM killer, a user)
            try:
                name = signal.Signals(-done.returncode).name
            except ValueError:
                name = f"signal {-done.returncode}"
            raise TrialStopped(
                f"trial {number} seed {seed} was killed by {name}; its run {run_dir} "
                f"keeps its last checkpoint and the trial stays unfinished: the same "
                f"command resumes it (its log: {log})")
        if done.returncode != 0:
            raise RuntimeError(f"trial {number} seed {seed} failed (exit "
                               f"{done.returncode}); see {log}")
        summary = json.loads((run_dir / SUMMARY_FILE).read_text())
        metrics = pd.read_csv(run_dir / METRICS_FILE)
        train_s = float((metrics["train/time_collect_s"]
                         + metrics["train/time_update_s"]).sum())
        return {"length": float(summary["eval"]["eval/length_mean"]),
                "frames": int(summary["frames"]), "train_s": train_s, "wall_s": wall,
                "load1": os.getloadavg()[0], "cpu": cpu_model()}

    def terminate(self, signum: int, frame=None) -> None:
        """The handler of SIGTERM (Slurm's ``scancel`` and time limit, ``kill``): the
        signal is passed on to every trial's ``train.py``, which checkpoints and exits
        with 143, and no new trial starts; the call then stops as a Ctrl-C does,
        its trials left unfinished for the next call. Without it the trials'
        ``train.py`` would train on, orphaned, after the call is gone."""
        with self.lock:
            self.signal = signal.Signals(signum).name
            self.stopped.set()
            children = list(self.children)
        for child in children:
            with contextlib.suppress(ProcessLookupError):
                child.send_signal(signum)

    def evaluate(self, number: int, params: dict[str, Any]) -> tuple[float, dict]:
        results = [self.train_once(number, params, seed) for seed in self.seeds]
        value = sum(r["length"] for r in results) / len(results)
        attrs = {"seeds": ",".join(map(str, self.seeds)),
                 "lengths": ",".join(f"{r['length']:.1f}" for r in results),
                 "frames": sum(r["frames"] for r in results),
                 "train_s": round(sum(r["train_s"] for r in results), 1),
                 "wall_s": round(sum(r["wall_s"] for r in results), 1),
                 "load1": round(max(r["load1"] for r in results), 2),
                 "cpu": results[0]["cpu"]}
        return value, attrs

    def finish(self, trial, params: dict[str, Any]) -> None:
        """Trains ``trial`` (an ``optuna.trial.Trial``) on every seed and tells the
        study its objective; a Ctrl-C leaves it RUNNING for the next call."""
        number = trial.number
        try:
            value, attrs = self.evaluate(number, params)
        except KeyboardInterrupt:
            return  # left RUNNING: the next call resumes it
        except TrialStopped as err:  # left RUNNING too
            with self.lock:
                self.halt = self.halt or str(err)
            self.stopped.set()
            return
        except RuntimeError as err:
            with self.lock:
                self.study.tell(number, state=self.optuna.trial.TrialState.FAIL)
                self.write()
                self.failure = str(err)
            self.stopped.set()  # no new trials: the next would most likely fail too
            return
        with self.lock:
            for key, v in attrs.items():
                trial.set_user_attr(key, v)
            self.study.tell(number, value)
            self.write()
        print(f"search: trial {number}: test length {value:.0f} "
              f"({attrs['lengths']}), {attrs['train_s']:.0f} s of training")

    def worker(self) -> None:
        while not self.stopped.is_set():
            with self.lock:
                if self.finished() + self.running_here >= self.cfg.trials:
                    return
                trial = self.study.ask()
                params = suggest(trial)
                self.running_here += 1
            try:
                self.finish(trial, params)
            finally:
                with self.lock:
                    self.running_here -= 1

    def finished(self) -> int:
        states = (self.optuna.trial.TrialState.COMPLETE,)
        return len(self.study.get_trials(deepcopy=False, states=states))

    def run(self) -> pd.DataFrame:
        """Finishes the trials an earlier call left RUNNING (resuming their runs),
        then asks for new ones until the study holds ``trials`` finished ones; all
        in one pool of ``jobs`` threads, one trial each."""
        left = self.study.get_trials(deepcopy=False,
                                     states=(self.optuna.trial.TrialState.RUNNING,))
        self.running_here = len(left)

        def resume(frozen) -> None:
            try:
                self.finish(unfinished_trial(self.study, frozen), dict(frozen.params))
            finally:
                with self.lock:
                    self.running_here -= 1

        with ThreadPoolExecutor(max_workers=self.cfg.jobs) as pool:
            futures = []
            for t in left:
                print(f"search: resuming trial {t.number}")
                futures.append(pool.submit(resume, t))
            futures += [pool.submit(self.worker) for _ in range(self.cfg.jobs)]
            for f in futures:
                f.result()
        if self.failure is not None:
            raise TrialFailed(self.failure)
        if self.halt is not None:
            raise TrialStopped(self.halt)
        if self.stopped.is_set():
            raise KeyboardInterrupt
        return self.write()

    # ---------------------------------------------------------------- outputs
    def write(self) -> pd.DataFrame:
        table = trials_table(self.study)
        table.to_csv(self.folder / TRIALS, index=False)
        plot_search(table, self.folder / FIGURE, self.study.user_attrs)
        return table


def unfinished_trial(study, frozen):
    """A writable handle (``optuna.trial.Trial``) on a trial an earlier call left
    RUNNING. Optuna has no public way from a stored trial to its handle: this reads
    its private ``_trial_id``, here only (``tests/experiments/test_search.py``
    fails if Optuna renames it)."""
    import optuna

    return optuna.trial.Trial(study, frozen._trial_id)


def trials_table(study) -> pd.DataFrame:
    """One row per trial: number, state, objective, its attributes, its levers."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        rows.append({"number": t.number, "state": t.state.name,
                     "objective": t.value if t.value is not None else math.nan,
                     **{k: t.user_attrs.get(k) for k in
                        ("seeds", "lengths", "frames", "train_s", "wall_s", "load1",
                         "cpu")},
                     **{k: t.params.get(k) for k in SPACE}})
    return pd.DataFrame(rows)


def plot_search(table: pd.DataFrame, path: Path, attrs: dict) -> None:
    """The objective by trial, and against each lever."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = table[table["state"] == "COMPLETE"]
    levers = list(SPACE)
    cols = 4
    rows = 1 + math.ceil(len(levers) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows))
    ax = axes[0, 0]
    ax.plot(done["number"], done["objective"], "o-", ms=4)
    if len(done):
        ax.plot(done["number"], done["objective"].cummax(), "k--", lw=1, label="best")
        ax.legend(fontsize=7)
    ax.set_xlabel("trial")
    ax.set_ylabel("test length (steps)")
    ax.set_title(f"{attrs.get('task', '')}, {attrs.get('frames', 0):.2g} steps", fontsize=9)
    for a in axes[0, 1:]:
        a.axis("off")
    for i, lever in enumerate(levers):
        a = axes[1 + i // cols, i % cols]
        x = done[lever]
        if lever in LOG_UNIFORM:
            a.set_xscale("log")
            a.plot(x.astype(float), done["objective"], "o", ms=4)
        else:
            labels = [str(v) for v in SPACE[lever]]
            pos = {v: j for j, v in enumerate(labels)}
            a.plot([pos.get(str(v), -1) for v in x], done["objective"], "o", ms=4,
                   alpha=0.7)
            a.set_xticks(range(len(labels)), labels, fontsize=7)
        a.set_title(lever.replace("agent.", ""), fontsize=9)
    for j in range(len(levers), (rows - 1) * cols):
        axes[1 + j // cols, j % cols].axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: Optional[Sequence[str]] = None) -> pd.DataFrame:
    cfg = parse_args(SearchConfig, sys.argv[1:] if argv is None else argv)
    if cfg.runs in ("???", ""):
        raise UsageError("runs= is required: a folder for the trials' run directories")
    with study_lock(Path(cfg.study)):
        return _search(cfg)


def _search(cfg: SearchConfig) -> pd.DataFrame:
    """:func:`main` once it holds the study's lock."""
    search = Search(cfg)
    print(f"search: study {search.folder} ({search.finished()} trials finished), "
          f"{cfg.env}/{cfg.reward}, {cfg.frames:.3g} steps per trial and seed, seeds "
          f"{cfg.seeds}, {cfg.jobs} at once, on {cpu_model()}")
    handles = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, search.terminate) if handles else None
    try:
        table = search.run()
    except TrialFailed as err:
        print(f"error: {err}; the study stops asking for trials (fix the cause and "
              "run the same command again)", file=sys.stderr)
        raise SystemExit(1) from None
    except TrialStopped as err:
        search.write()
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        running = search.study.get_trials(
            deepcopy=False, states=(search.optuna.trial.TrialState.RUNNING,))
        search.write()
        by = f" by {search.signal}" if search.signal else ""
        print(f"\nsearch: interrupted{by}; {search.finished()} trials finished, "
              f"{len(running)} left running (their runs checkpointed); the same "
              "command carries the study on", file=sys.stderr)
        raise SystemExit(143 if search.signal else 130) from None
    finally:
        if handles:  # (None: a handler installed outside Python, not restorable)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
    done = table[table["state"] == "COMPLETE"].sort_values("objective", ascending=False)
    print(done.head(5).to_string(index=False))
    print(f"trials: {search.folder / TRIALS}; figure: {search.folder / FIGURE}")
    return table


if __name__ == "__main__":
    sys.exit(run_main(main))
