"""Kill -9 a training run at random moments, resume it, and check that it ends exactly
as an uninterrupted run does.

    python -m neural_homeostat.diagnostics.crashtest              # 20 runs, ~5 min on 2 cores
    python -m neural_homeostat.diagnostics.crashtest repeats=3 seed=1 out=/tmp/crash

``train.py <overrides>`` first runs once without interruption: the reference. Then,
``repeats`` times, the same run starts in a directory of its own, is killed with SIGKILL
after a random delay, and is resumed (``resume=<dir>``), killed again by chance, until
an attempt finishes. A run killed before its first checkpoint is taken on as a user
would: ``resume=`` once it has written its ``config.yaml`` (it starts again from
iteration 0), else the same command again into the same directory (all a kill in the
start-up leaves there is Hydra's files and the lock). Nothing is removed by hand.
Each finished run's ``metrics.csv`` (without
the wall-clock columns) and ``summary.json`` must equal the reference's, and it must
leave no lock and no temporary file behind. Prints a table and PASS or FAIL; the exit
status is 1 on a mismatch. The kill moments are drawn from ``seed`` (see
:func:`random_plan`); where they land (start-up, iteration k, after the last
checkpoint, exiting) is read from each attempt's log.
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import json
import os
import random
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

from neural_homeostat.cli import UsageError, parse_args, run_main
from neural_homeostat.runs.directory import has_checkpoint, unstarted_run
from neural_homeostat.runs.layout import (LOCK_FILE, METRICS_FILE, SUMMARY_FILE,
                                          checkpoint_dir)

ROOT = Path(__file__).resolve().parents[2]
TRAIN = ROOT / "train.py"
TIMING = ("train/fps", "train/time_collect_s", "train/time_update_s")
"""Columns of ``metrics.csv`` that measure wall-clock time (not compared)."""


@dataclasses.dataclass
class CrashTestConfig:
    """Kill -9 a training run at random moments and resume it; it must end as an
    uninterrupted run does."""

    repeats: int = 20
    """Runs to kill and resume."""
    overrides: str = "experiment=tiny iterations=4 env.nutrient_decay=0.03"
    """train.py's command line for the run (fast hunger: episodes end and restart
    inside iterations and across the kills)."""
    kill_chance: float = 0.5
    """Chance that a resumed attempt is killed too (the first attempt always is)."""
    max_kills: int = 4
    """Kills per run at most; the attempt after the last runs to its end."""
    seed: int = 0
    """Seeds the kill delays."""
    out: str = ""
    """Folder for the runs and logs; empty: a temporary one, removed after a pass."""
    timeout: float = 600.0
    """Seconds one attempt may take before the test gives up on it."""


@dataclasses.dataclass
class Kill:
    """When to kill an attempt: ``at_s`` seconds after it starts, or ``extra_s``
    seconds after its output first shows ``after_line`` (a regular expression)."""

    at_s: Optional[float] = None
    after_line: Optional[str] = None
    extra_s: float = 0.0
    poll_s: float = 0.01
    """How often the output is read, in seconds (a short window needs less)."""


@dataclasses.dataclass
class Attempt:
    """One start of ``train.py``: how it ended and where a kill found it."""

    killed: bool
    phase: str
    """start-up, iteration <k>, after the last checkpoint, exiting, or finished."""
    seconds: float
    began_s: Optional[float]
    """Seconds until its log showed the run's start (None: it never did)."""
    ended_s: Optional[float]
    """Seconds until its log showed the last iteration (None: it never did)."""
    took_over_lock: bool
    """Whether it took over the lock a killed attempt left."""
    wrote_lost_summary: bool
    """Whether it found all iterations done but no summary.json, and wrote it."""
    restarted: bool
    """Whether it was a ``resume=`` of a run killed before its first checkpoint, which
    started again from iteration 0."""
    returncode: Optional[int]
    output: str


@dataclasses.dataclass
class RunRecord:
    """One run, killed and resumed until it finished, and how it differs from the
    reference (nothing, if it passes)."""

    run_dir: Path
    attempts: list[Attempt] = dataclasses.field(default_factory=list)
    differences: list[str] = dataclasses.field(default_factory=list)

    @property
    def kills(self) -> int:
        return sum(a.killed for a in self.attempts)

    @property
    def equal(self) -> bool:
        return not self.differences


@dataclasses.dataclass
class Reference:
    """The uninterrupted run."""

    run_dir: Path
    startup_s: float
    """Seconds until the uninterrupted run logged its start (imports, Hydra, config)."""
    training_s: float
    """Seconds from its start line to its last iteration's line."""
    total_s: float


def _train_command(*args: str) -> list[str]:
    return [sys.executable, str(TRAIN), *args]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NEURAL_HOMEOSTAT_DEBUG"}
    env.setdefault("MUJOCO_GL", "egl")
    env["HYDRA_FULL_ERROR"] = "0"
    return env


_STARTED = re.compile(r"new run in |resuming .* at iteration (\d+)")
_ITERATION = re.compile(r"iteration (\d+)/(\d+) ")


def _phase(output: str, iterations: int, summary_written: bool) -> str:
    """Where an attempt was when it was killed, from its log lines: start-up (imports,
    Hydra, the config, the lock), iteration k (building the envs, collecting,
    updating, evaluating, checkpointing), after the last checkpoint (the summary
    not yet written) or exiting (written)."""
    started = _STARTED.search(output)
    if started is None:
        return "start-up"
    done = [int(m.group(1)) for m in _ITERATION.finditer(output)]
    last = done[-1] if done else int(started.group(1) or 0)
    if last < iterations:
        return f"iteration {last + 1}"
    return "exiting" if summary_written else "after the last checkpoint"


def run_attempt(args: list[str], run_dir: Path, log_path: Path, kill: Kill | None,
                iterations: int, timeout: float) -> Attempt:
    """Starts ``train.py args`` (a run in ``run_dir``) and kills it (SIGKILL, its
    whole process group) as ``kill`` says; its output goes to ``log_path``."""
    start = time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(_train_command(*args), cwd=log_path.parent, env=_env(),
                                stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    pattern = re.compile(kill.after_line) if kill and kill.after_line else None
    deadline = kill.at_s if kill and kill.at_s is not None else None
    last = re.compile(rf"iteration {iterations}/{iterations} ")
    killed, began, ended = False, None, None
    while proc.poll() is None:
        now = time.monotonic() - start
        if ended is None or (deadline is None and pattern is not None):
            text = log_path.read_text(errors="replace")
            if began is None and _STARTED.search(text):
                began = now
            if ended is None and last.search(text):
                ended = now
            if deadline is None and pattern is not None and pattern.search(text):
                deadline = now + kill.extra_s
        if deadline is not None and now >= deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            killed = True
            break
        if now > timeout:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise RuntimeError(f"train.py {' '.join(args)} ran past {timeout:.0f} s "
                               f"(log: {log_path})")
        time.sleep(kill.poll_s if kill else 0.01)
    seconds = time.monotonic() - start
    output = log_path.read_text(errors="replace")
    phase = (_phase(output, iterations, (run_dir / SUMMARY_FILE).is_file())
             if killed else "finished")
    return Attempt(killed, phase, seconds, began, ended, "taking over the lock" in output,
                   "but has no summary.json" in output,
                   "stopped before its first checkpoint: starting it again" in output,
                   None if killed else proc.returncode, output)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING}
                for row in csv.DictReader(f)]


def differences(run_dir: Path, reference: Path) -> list[str]:
    """How a finished run differs from the reference: ``metrics.csv`` without the
    wall-clock columns, ``summary.json``, and files a clean end leaves none of."""
    out = []
    for name in (METRICS_FILE, SUMMARY_FILE):
        if not (run_dir / name).is_file():
            out.append(f"no {name}")
    if out:
        return out
    got, want = _rows(run_dir / METRICS_FILE), _rows(reference / METRICS_FILE)
    if len(got) != len(want):
        out.append(f"metrics.csv has {len(got)} rows, the reference {len(want)}")
    for g, w in zip(got, want):
        keys = sorted(k for k in w if g.get(k) != w[k])
        if keys:
            out.append(f"metrics.csv iteration {w['iteration']} differs in "
                       f"{', '.join(keys[:3])}{' ...' if len(keys) > 3 else ''}")
    if (json.loads((run_dir / SUMMARY_FILE).read_text())
            != json.loads((reference / SUMMARY_FILE).read_text())):
        out.append("summary.json differs")
    left = [p.name for folder in (run_dir, checkpoint_dir(run_dir))
            for p in folder.glob(".*") if p.name == LOCK_FILE or p.name.endswith(".tmp")]
    if left:
        out.append(f"left behind: {', '.join(sorted(left))}")
    return out


def make_reference(overrides: list[str], folder: Path, iterations: int,
                   timeout: float) -> Reference:
    """The uninterrupted run, in ``folder/reference``."""
    run_dir = folder / "reference"
    attempt = run_attempt([*overrides, f"hydra.run.dir={run_dir}"], run_dir,
                          folder / "reference.log", None, iterations, timeout)
    if attempt.returncode != 0:
        raise RuntimeError(f"the uninterrupted run failed:\n{attempt.output[-2000:]}")
    began = attempt.began_s or 0.0
    return Reference(run_dir, began, (attempt.ended_s or attempt.seconds) - began,
                     attempt.seconds)


def crash_and_resume(run_dir: Path, overrides: list[str],
                     plan: Callable[[int], Kill | None], iterations: int, timeout: float,
                     max_attempts: int = 50) -> RunRecord:
    """Starts the run in ``run_dir`` and resumes it until an attempt finishes;
    ``plan(n)`` says how to kill attempt ``n`` (0-based; None: let it run)."""
    record = RunRecord(run_dir)
    logs = run_dir.parent / f"{run_dir.name}.logs"
    logs.mkdir(parents=True, exist_ok=True)
    for n in range(max_attempts):
        if has_checkpoint(run_dir) or unstarted_run(run_dir):
            args = [f"resume={run_dir}"]
        else:  # not started, or killed in its start-up: the same command again
            args = [*overrides, f"hydra.run.dir={run_dir}"]
        attempt = run_attempt(args, run_dir, logs / f"attempt_{n:02d}.log", plan(n),
                              iterations, timeout)
        record.attempts.append(attempt)
        if not attempt.killed:
            if attempt.returncode != 0:
                record.differences.append(f"attempt {n + 1} exited with "
                                          f"{attempt.returncode}: "
                                          f"{attempt.output.strip().splitlines()[-1:]}")
            return record
    record.differences.append(f"no attempt finished in {max_attempts}")
    return record


def random_plan(rng: random.Random, reference: Reference, kill_chance: float,
                max_kills: int, iterations: int) -> Callable[[int], Kill | None]:
    """Kills the first attempt, and each later one with ``kill_chance``, up to
    ``max_kills``. A kill lands, by chance, in the start-up (20%: at a moment drawn
    evenly over the reference's start-up), in the training (70%: over the
    reference's time from its start line to its last iteration, counted from the
    attempt's own start line, so that a slower start-up on a loaded machine does not
    shift it), or just after the last iteration (10%: within 5 ms of its log line,
    the few milliseconds before the summary is written)."""
    kills = [0]
    training_s = max(reference.training_s, 0.1)

    def plan(n: int) -> Kill | None:
        if kills[0] >= max_kills or (n > 0 and rng.random() >= kill_chance):
            return None
        kills[0] += 1
        where = rng.random()
        if where < 0.2:
            return Kill(at_s=rng.uniform(0.0, reference.startup_s))
        if where < 0.9:
            return Kill(after_line=_STARTED.pattern, extra_s=rng.uniform(0.0, training_s))
        return Kill(after_line=rf"iteration {iterations}/{iterations} ",
                    extra_s=rng.uniform(0.0, 0.005), poll_s=0.0005)
    return plan


def _iterations(overrides: list[str]) -> int:
    """The run's iteration count, as train.py composes it."""
    from neural_homeostat.diagnostics.timing import compose_config
    return int(compose_config(*overrides).iterations)


def run(cfg: CrashTestConfig) -> tuple[Reference, list[RunRecord], float]:
    if not TRAIN.is_file():
        raise UsageError(f"the crash test runs {TRAIN}, which is not there (it needs "
                         "a source checkout)")
    if cfg.repeats < 1:
        raise UsageError(f"repeats must be at least 1, got {cfg.repeats}")
    overrides = shlex.split(cfg.overrides)
    if any(o.startswith(("hydra.run.dir=", "resume=")) for o in overrides):
        raise UsageError("overrides: the crash test chooses hydra.run.dir and resume")
    folder = Path(cfg.out) if cfg.out else Path(tempfile.mkdtemp(prefix="crashtest_"))
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        raise UsageError(f"out={folder} is not empty")
    start = time.monotonic()
    iterations = _iterations(overrides)
    reference = make_reference(overrides, folder, iterations, cfg.timeout)
    print(f"reference: {iterations} iterations in {reference.total_s:.1f} s (start-up "
          f"{reference.startup_s:.1f} s, training {reference.training_s:.1f} s)",
          flush=True)
    print(HEADER, flush=True)
    rng = random.Random(cfg.seed)
    records = []
    for i in range(cfg.repeats):
        plan = random_plan(rng, reference, cfg.kill_chance, cfg.max_kills, iterations)
        record = crash_and_resume(folder / f"run_{i + 1:02d}", overrides, plan,
                                  iterations, cfg.timeout)
        if not record.differences:
            record.differences = differences(record.run_dir, reference.run_dir)
        records.append(record)
        print(_row(i + 1, record), flush=True)
    wall = time.monotonic() - start
    if not cfg.out and all(r.equal for r in records):
        shutil.rmtree(folder, ignore_errors=True)
    return reference, records, wall


HEADER = (f"{'run':>3}  {'starts':>6}  {'kills':>5}  {'stale locks':>11}  "
          f"{'equal':>5}  killed in")


def _row(i: int, r: RunRecord) -> str:
    where = ", ".join(a.phase for a in r.attempts if a.killed) or "-"
    equal = "yes" if r.equal else "NO"
    line = (f"{i:>3}  {len(r.attempts):>6}  {r.kills:>5}  "
            f"{sum(a.took_over_lock for a in r.attempts):>11}  {equal:>5}  {where}")
    return line + "".join(f"\n     ! {d}" for d in r.differences)


def summary_lines(records: list[RunRecord], wall: float) -> list[str]:
    phases = collections.Counter(
        "iteration k" if a.phase.startswith("iteration") else a.phase
        for r in records for a in r.attempts if a.killed)
    by_iteration = collections.Counter(
        a.phase for r in records for a in r.attempts
        if a.killed and a.phase.startswith("iteration"))
    kills = sum(r.kills for r in records)
    equal = sum(r.equal for r in records)
    lines = [
        f"kills: {kills} in {len(records)} runs ({sum(len(r.attempts) for r in records)}"
        f" starts): " + ", ".join(f"{p} {n}" for p, n in sorted(phases.items())),
        "  in iteration: " + (", ".join(f"{p.split()[1]}: {n}" for p, n in
                                        sorted(by_iteration.items())) or "-"),
        f"stale locks taken over: "
        f"{sum(a.took_over_lock for r in records for a in r.attempts)}; summaries "
        f"written on resume: "
        f"{sum(a.wrote_lost_summary for r in records for a in r.attempts)}; runs "
        f"started again from iteration 0 by resume=: "
        f"{sum(a.restarted for r in records for a in r.attempts)}; "
        f"wall time {wall / 60:.1f} min",
    ]
    if equal == len(records):
        lines.append(f"PASS: all {len(records)} killed and resumed runs end with the "
                     f"uninterrupted run's metrics.csv and summary.json")
    else:
        lines.append(f"FAIL: {len(records) - equal} of {len(records)} runs differ from "
                     f"the uninterrupted run")
    return lines


def main(argv: list[str]) -> None:
    cfg = parse_args(CrashTestConfig, argv)
    _, records, wall = run(cfg)
    for line in summary_lines(records, wall):
        print(line)
    if not all(r.equal for r in records):
        raise SystemExit(1)


if __name__ == "__main__":
    sys.exit(run_main(main))
