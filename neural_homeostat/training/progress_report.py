"""What a user sees of a training run, apart from its files.

- before it, one line: what the run will do and what it costs (iterations × frames,
  test runs), and, for a run at the paper's scale on a machine without CUDA, a line
  saying how long that is and what to run instead (:func:`plan_lines`);
- during it, a progress bar on a terminal, or else a log line per iteration
  (:class:`ProgressReport`): the phase the iteration is in (collect, update, eval), an
  ETA that counts the evaluations still to come, the training episodes' mean length
  ("-" until one has ended) and, in a sweep, "job k of n";
- after it, a short summary, on the terminal and in ``train.log``: the final test
  length and its spread, deaths, frames, wall time, the run directory and the commands
  that look at it (:func:`summary_lines`);
- on a Ctrl-C, the message (for a sweep: which jobs finished, which to resume, which
  never started), on stderr, even when stdout is a pipe that is gone, and in
  ``train.log`` (:func:`stop`).

It reads the run; it never changes what the run computes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from neural_homeostat.runs.directory import resume_command
from neural_homeostat.runs.layout import MULTIRUN_FILE, SUMMARY_FILE

log = logging.getLogger(__name__)

PAPER_FRAMES = 500 * 300_000
"""The paper's frames per run (SPEC 5; ``conf/experiment/paper.yaml``)."""
PAPER_ON_CPU = (
    "this is the paper's scale ({frames} frames); on this machine without CUDA it "
    "takes more than a day per run (docs/performance.md, \"At the paper's scale\": a "
    "paper iteration takes about 4.5 minutes on two cores, 500 of them about 1.5 days). "
    "For a run on CPU choose experiment=cpu (4.5e6 frames, the scale of results/) or "
    "experiment=quick (2.6e5 frames, the pipeline end to end)")


def length_text(value: float) -> str:
    """An episode length for the bar and the log: ``-`` while there is none (NaN)."""
    return "-" if value is None or not math.isfinite(value) else f"{value:,.0f}"


def duration_text(seconds: float) -> str:
    """``42 s``, ``12.5 min``, ``3.4 h``, ``1.6 days``."""
    if not math.isfinite(seconds):
        return "-"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.1f} min"
    if seconds < 36 * 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def eval_iterations(start: int, iterations: int, interval: int) -> list[int]:
    """The iterations after ``start`` (completed) that end with test runs: every
    ``interval``-th and the last (as the loop does)."""
    return [k for k in range(start + 1, iterations + 1)
            if k % interval == 0 or k == iterations]


# -------------------------------------------------------------------- sweeps
@dataclasses.dataclass
class Job:
    """Where a run stands in a sweep (``python train.py -m ...``)."""

    number: int
    """1-based."""
    total: int | None
    """Jobs in the sweep (None: a sweeper whose jobs are not known in advance)."""
    sweep_dir: Path
    jobs: list[list[str]] = dataclasses.field(default_factory=list)
    """Every job's overrides, in order (empty when ``total`` is None)."""

    def __str__(self) -> str:
        return f"job {self.number}" + (f" of {self.total}" if self.total else "")


def sweep_job(hydra_cfg: Any) -> Job | None:
    """The sweep job of the Hydra job running now, or None outside a sweep. The jobs
    are those of Hydra's basic sweeper, from the sweep's ``multirun.yaml``."""
    from hydra.types import RunMode

    if hydra_cfg.mode != RunMode.MULTIRUN:
        return None
    sweep_dir = Path(str(hydra_cfg.sweep.dir))
    job = Job(int(hydra_cfg.job.num) + 1, None, sweep_dir)
    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        if not str(hydra_cfg.sweeper._target_).endswith("BasicSweeper"):
            return job
        stored = OmegaConf.load(sweep_dir / MULTIRUN_FILE).hydra
        params = stored.sweeper.get("params") or {}
        arguments = [f"{k}={v}" for k, v in params.items()]
        arguments += list(stored.overrides.task)
        overrides = OverridesParser.create().parse_overrides(arguments)
        job.jobs = BasicSweeper.split_arguments(overrides, None)[0]
        job.total = len(job.jobs)
    except Exception:  # pylint: disable=broad-except  (a sweep we cannot read)
        job.jobs = []
    return job


def _job_dirs(job: Job, number: int) -> list[Path]:
    return sorted(p for p in job.sweep_dir.glob(f"{number - 1}_*") if p.is_dir())


def sweep_lines(job: Job, run_dir: Path | None) -> list[str]:
    """For a Ctrl-C in ``job``: which jobs of the sweep finished, which to resume and
    which never started (with the command that runs each)."""
    finished, unfinished = [], []
    for number in range(1, job.number):
        for folder in _job_dirs(job, number):
            (finished if (folder / SUMMARY_FILE).is_file() else unfinished
             ).append(folder)
    lines = [f"the sweep stopped in {job}; no further job starts"]
    if finished:
        lines.append("finished: " + ", ".join(f.name for f in finished))
    resume = [*unfinished, *([run_dir] if run_dir is not None else [])]
    for folder in resume:
        lines.append(f"to resume {folder.name}: `{resume_command(folder)}`")
    later = job.jobs[job.number:]
    if later:
        lines.append(f"not started ({len(later)}):")
        lines += [f"  python train.py {shlex.join(o)}" for o in later[:8]]
        if len(later) > 8:
            lines.append(f"  and {len(later) - 8} more (see {job.sweep_dir / MULTIRUN_FILE})")
    elif job.total is None:
        lines.append(f"the jobs after {job} did not start (see "
                     f"{job.sweep_dir / MULTIRUN_FILE})")
    return lines


# ---------------------------------------------------------- saying things
def log_to_file(message: str, level: int = logging.INFO) -> None:
    """Writes ``message`` to the log files of the root logger only (Hydra's
    ``train.log``), not to the console: for what is printed on stderr anyway."""
    record = logging.LogRecord(log.name, level, __file__, 0, message, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            try:
                handler.handle(record)
                handler.flush()
            except Exception:  # pylint: disable=broad-except
                pass


def _silence_broken_pipes() -> None:
    """Points stdout and stderr at /dev/null once their reader is gone (``| tee`` that
    a Ctrl-C stopped), so that neither a later write nor the flush at exit fails."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    os.close(devnull)


def tell(message: str) -> None:
    """Prints ``message`` on stderr; a closed pipe is not an error."""
    broken = False
    for write in (sys.stdout.flush, lambda: print(message, file=sys.stderr, flush=True)):
        try:
            write()
        except (OSError, ValueError):
            broken = True
    if broken:
        _silence_broken_pipes()


def stop(message: str, job: Job | None = None, run_dir: Path | None = None,
         status: int = 130) -> None:
    """A Ctrl-C: the message (with the sweep's state, in a sweep) goes to
    ``train.log`` and stderr, and the process exits with ``status``. SystemExit is
    no ``Exception``, so Hydra's launcher starts no further job of a sweep."""
    lines = [message, *(sweep_lines(job, run_dir) if job is not None else [])]
    text = "\n".join(lines)
    log_to_file(text, logging.WARNING)
    tell("\n" + text)
    raise SystemExit(status)


# ---------------------------------------------------------------- before
def plan_lines(cfg: DictConfig, title: str, start: int, cuda: bool,
               job: Job | None = None) -> list[tuple[int, str]]:
    """``(level, line)`` before the run: its iterations, frames and test runs; a
    warning for the paper's scale without CUDA."""
    per = int(cfg.collector.frames_per_batch)
    total = int(cfg.iterations)
    todo = total - start
    evals = eval_iterations(start, total, int(cfg.eval.interval))
    which = (f"iterations {start + 1}-{total} of {total}" if start else
             f"{total} iterations")
    if evals:
        shown = ", ".join(str(k) for k in evals[:6]) + (", ..." if len(evals) > 6 else "")
        tests = (f"{len(evals)} test runs of {cfg.eval.episodes} episodes (at most "
                 f"{int(cfg.eval.max_steps):,} steps) after iteration"
                 f"{'s' if len(evals) > 1 else ''} {shown}")
    else:
        tests = "no test runs"
    where = f"{title}" + (f", {job}" if job is not None else "")
    lines = [(logging.INFO,
              f"plan: {where}: {which} x {per:,} frames ({cfg.collector.num_envs} "
              f"environments) = {todo * per:,} frames; {tests}")]
    if total * per >= PAPER_FRAMES and not cuda:
        lines.append((logging.WARNING, PAPER_ON_CPU.format(frames=f"{total * per:.1e}")))
    return lines


# ---------------------------------------------------------------- during
class _Watched:
    """The collector as :func:`~neural_homeostat.training.loop.iterate` sees it: its
    ``next()`` (the collection) tells the report the phase; everything else is the
    collector's own."""

    def __init__(self, collector: Any, report: "ProgressReport") -> None:
        self._collector, self._report = collector, report

    def next(self):
        self._report.set_phase("collect")
        batch = self._collector.next()
        self._report.set_phase("update")
        return batch

    def __getattr__(self, name: str) -> Any:
        return getattr(self._collector, name)


BAR_FORMAT = "{desc} {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"


class ProgressReport:
    """The progress bar on a terminal (``progress=true``), else a log line per
    iteration; its ETA counts the iterations and the test runs still to come."""

    def __init__(self, cfg: DictConfig, title: str, start: int,
                 job: Job | None = None) -> None:
        self.show = bool(cfg.progress) and sys.stderr.isatty()
        self.total, self.start = int(cfg.iterations), start
        self.interval = int(cfg.eval.interval)
        self.eval_frames = int(cfg.eval.episodes) * int(cfg.eval.max_steps)
        self.title = title + (f" {job}" if job is not None else "")
        self.job = job
        self.phase = ""
        self.iteration_s: list[float] = []
        self.eval_s: list[float] = []
        self.fps = math.nan
        self.started = time.monotonic()
        self.bar = tqdm(total=self.total, initial=start, disable=not self.show,
                        unit="it", dynamic_ncols=True, bar_format=BAR_FORMAT,
                        desc=self.title)

    def collector(self, collector: Any) -> _Watched:
        """``collector``, telling this report when collection ends."""
        return _Watched(collector, self)

    def set_phase(self, phase: str) -> None:
        self.phase = phase
        self.bar.set_description_str(f"{self.title} {phase}", refresh=True)

    @contextlib.contextmanager
    def evaluation(self):
        """The block is a test run: the bar says so, and its time feeds the ETA."""
        self.set_phase("eval")
        t0 = time.monotonic()
        try:
            yield
        finally:
            self.eval_s.append(time.monotonic() - t0)

    def eta(self, done: int) -> tuple[float, bool]:
        """Seconds left after ``done`` iterations, and whether the test runs in it are
        measured (False: estimated from the training's frames per second)."""
        if not self.iteration_s:
            return math.nan, False
        recent = self.iteration_s[-10:]
        left = (self.total - done) * sum(recent) / len(recent)
        evals = len(eval_iterations(done, self.total, self.interval))
        if self.eval_s:
            return left + evals * sum(self.eval_s) / len(self.eval_s), True
        if evals and math.isfinite(self.fps) and self.fps > 0:
            return left + evals * self.eval_frames / self.fps, False
        return left, not evals

    def eta_text(self, done: int) -> str:
        seconds, measured = self.eta(done)
        if not math.isfinite(seconds):
            return "-"
        return ("" if measured else "~") + tqdm.format_interval(seconds)

    def iteration_done(self, row: Mapping[str, Any], progress: Any,
                       line: str) -> None:
        """After iteration ``row`` (its checkpoint written); ``line`` is the log line
        (:func:`~neural_homeostat.training.run_state.report_line`)."""
        self.iteration_s.append(float(row["train/time_collect_s"])
                                + float(row["train/time_update_s"]))
        self.fps = float(row["train/fps"])
        eta = self.eta_text(progress.iteration)
        self.bar.set_postfix_str(
            f"ETA {eta}, {self.fps:,.0f} fps, ep_len {length_text(progress.recent_length)}",
            refresh=False)
        self.set_phase("collect" if progress.iteration < self.total else "done")
        self.bar.update(1)
        if not self.show:
            prefix = f"{self.job}: " if self.job is not None else ""
            log.info("%s%s  ETA %s", prefix, line, eta)

    def close(self) -> None:
        self.bar.close()

    @property
    def wall_s(self) -> float:
        return time.monotonic() - self.started


# ----------------------------------------------------------------- after
def summary_lines(out: Mapping[str, Any], run_dir: Path, cfg: DictConfig,
                  wall_s: float | None, job: Job | None = None,
                  resumed: bool = False) -> list[str]:
    """The summary printed and logged after a run (``out`` is ``summary.json``)."""
    ev, train = out.get("eval") or {}, out.get("train") or {}
    lines = [f"done: {out['task']}/{out['reward']} seed {out['seed']}"
             + (f" ({job})" if job is not None else "")
             + f": {out['iteration']} iterations, {out['frames']:,} frames"
             + (f", {duration_text(wall_s)} wall time"
                + (" (this session)" if resumed else "") if wall_s is not None else "")]
    if ev:
        lengths = [e["length"] for e in out.get("episodes", [])]
        spread = ""
        if len(lengths) > 1:
            mean = sum(lengths) / len(lengths)
            std = math.sqrt(sum((x - mean) ** 2 for x in lengths) / len(lengths))
            spread = f" ± {std:,.0f} (std)"
        lines.append(
            f"final test length {length_text(ev['eval/length_mean'])}{spread}, "
            f"min {length_text(ev['eval/length_min'])}, max "
            f"{length_text(ev['eval/length_max'])} over {len(lengths)} episodes; "
            f"{ev.get('eval/deaths', 0):.0f} died, {ev.get('eval/capped', 0):.0f} "
            f"reached the cap of {int(cfg.eval.max_steps):,} steps")
    lines.append(f"training: {train.get('deaths_cumulative', 0):,} deaths, "
                 f"{train.get('physics_errors_cumulative', 0):,} physics errors in "
                 f"{train.get('episodes_cumulative', 0):,} ended episodes")
    lines.append(f"run directory: {run_dir}")
    results = job.sweep_dir if job is not None else run_dir
    figures = results / "figures"
    q = shlex.quote
    lines.append("look at it:")
    lines.append(f"  python -m neural_homeostat.experiments.figures "
                 f"{q(f'results={results}')} {q(f'out={figures}')} "
                 f"{q(f'table={figures}')}")
    trace, video = run_dir / "rollout.npz", run_dir / "rollout.mp4"
    lines.append(f"  python -m neural_homeostat.rollout task={out['task']} "
                 f"reward={out['reward']} policy=checkpoint "
                 f"{q(f'checkpoint={run_dir}')} steps=4000 {q(f'out={trace}')} "
                 f"{q(f'video={video}')}")
    if cfg.logger.tensorboard:
        lines.append(f"  tensorboard --logdir {q(str(run_dir / 'tensorboard'))}")
    return lines


def log_lines(lines: Sequence[tuple[int, str]] | Sequence[str]) -> None:
    for item in lines:
        level, line = item if isinstance(item, tuple) else (logging.INFO, item)
        log.log(level, line)


__all__ = ["BAR_FORMAT", "Job", "PAPER_FRAMES", "ProgressReport", "duration_text",
           "eval_iterations", "length_text", "log_lines", "log_to_file", "plan_lines",
           "stop", "summary_lines", "sweep_job", "sweep_lines", "tell"]
