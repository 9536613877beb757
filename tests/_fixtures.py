"""What the command-line tests share: ``train.py`` run in a subprocess or in this
process, and a tiny run trained once per test session.

- :func:`run_train`: ``python train.py ARGS`` as its own process. For what is about a
  process: signals, exit statuses as the shell sees them, locks held between
  processes, launchers, what the interpreter prints at start-up and exit.
- :func:`run_train_in_process`: the same script run in this process
  (``runpy.run_path`` as ``__main__``, as ``python train.py`` runs it), with its
  exit status, stdout and stderr returned the same way. For what ``train.py`` says
  and writes: an ``error:`` line, the directories it leaves. It saves the 5-10 s
  start-up a subprocess pays for importing torch, TorchRL and dm_control.
- :func:`shared_tiny_run`: ``python train.py experiment=tiny`` trained once per
  session, however many xdist workers ask for it (a lock file in the session's
  shared temporary folder); tests get a copy of it (the ``tiny_run`` fixture).
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import logging
import os
import runpy
import shutil
import signal
import subprocess
import sys
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRAIN_PY = ROOT / "train.py"
TINY = ("experiment=tiny",)
"""The command line of the shared tiny run (two iterations of 256 frames)."""


def train_env(**extra: str) -> dict[str, str]:
    """The environment a ``train.py`` subprocess gets: headless rendering and Hydra's
    short errors, whatever the caller's shell has set."""
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "HYDRA_FULL_ERROR": "0", **extra}


def run_train(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """``python train.py ARGS`` in the repository root, as its own process."""
    return subprocess.run([sys.executable, str(TRAIN_PY), *args], cwd=ROOT,
                          env=train_env(), capture_output=True, text=True,
                          timeout=timeout)


def _exit_status(code: object, err: io.StringIO) -> int:
    """The status a process ending with ``SystemExit(code)`` exits with."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=err)  # what the interpreter does with sys.exit("text")
    return 1


@contextlib.contextmanager
def _process_state(environment: tuple[str, ...]):
    """Saves and restores what running a script's ``__main__`` changes in this
    process: argv, the working directory, SIGTERM's handler, the variables
    ``environment`` names, the logging set-up Hydra configures (its handlers write
    into the run's ``train.log``) and Hydra's global state."""
    from hydra.core.global_hydra import GlobalHydra

    argv, cwd = sys.argv[:], os.getcwd()
    sigterm = signal.getsignal(signal.SIGTERM)
    environ = {k: os.environ.get(k) for k in environment}
    loggers = {name: (lg.level, lg.handlers[:], lg.propagate, lg.disabled)
               for name, lg in logging.Logger.manager.loggerDict.items()
               if isinstance(lg, logging.Logger)}
    root = logging.getLogger()
    root_state = (root.level, root.handlers[:])
    # Hydra's logging set-up shuts down every handler there is (logging.config), and
    # absl's (dm_control imports absl) then closes the stream it writes to unless
    # that is sys.stderr at that moment: it would close the stderr caught here.
    from absl import logging as absl_logging
    absl_logging.get_absl_handler().python_handler.stream = sys.__stderr__
    try:
        yield
    finally:
        for handler in root.handlers:
            if handler not in root_state[1]:
                handler.close()
        root.setLevel(root_state[0])
        root.handlers[:] = root_state[1]
        for name, lg in logging.Logger.manager.loggerDict.items():
            if not isinstance(lg, logging.Logger):
                continue
            if name in loggers:
                lg.level, handlers, lg.propagate, lg.disabled = loggers[name]
            else:
                handlers = []
            for handler in lg.handlers:
                if handler not in handlers:
                    handler.close()
            lg.handlers[:] = handlers
        logging.Logger.manager._clear_cache()  # pylint: disable=protected-access
        GlobalHydra.instance().clear()
        signal.signal(signal.SIGTERM, sigterm)
        for key, value in environ.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        os.chdir(cwd)
        sys.argv[:] = argv


def run_train_in_process(*args: str, env: dict[str, str] | None = None
                         ) -> subprocess.CompletedProcess:
    """``train.py ARGS`` run as a script in this process, from the repository root,
    with the variables ``env`` set: its exit status (``SystemExit``'s code; 1 and a
    traceback on stderr for an exception it lets through, as the interpreter would),
    stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    status = 0
    env = env or {}
    with _process_state(("HYDRA_FULL_ERROR", "NEURAL_HOMEOSTAT_DEBUG", *env)):
        os.environ["HYDRA_FULL_ERROR"] = "0"
        os.environ.pop("NEURAL_HOMEOSTAT_DEBUG", None)
        os.environ.update(env)
        os.chdir(ROOT)
        sys.argv[:] = [str(TRAIN_PY), *args]
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(str(TRAIN_PY), run_name="__main__")
            except SystemExit as exit_:
                status = _exit_status(exit_.code, err)
            except Exception:  # pylint: disable=broad-except
                traceback.print_exc(file=err)
                status = 1
    return subprocess.CompletedProcess([sys.executable, str(TRAIN_PY), *args], status,
                                       out.getvalue(), err.getvalue())


def _shared_folder(basetemp: Path) -> Path:
    """A folder every xdist worker of this session sees (their base temporary
    folders share a parent); the session's own one without xdist."""
    return basetemp.parent if os.environ.get("PYTEST_XDIST_WORKER") else basetemp


def shared_tiny_run(basetemp: Path) -> Path:
    """The directory of ``python train.py experiment=tiny``, trained by the first
    worker that asks and then read by all: nobody may write into it (copy it)."""
    shared = _shared_folder(basetemp)
    run = shared / "shared_tiny_run" / "run"
    with open(shared / "shared_tiny_run.lock", "w", encoding="utf-8") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (run.parent / "done").is_file():
            if run.parent.exists():
                shutil.rmtree(run.parent)  # a worker that died half-way
            run.parent.mkdir()
            done = run_train(*TINY, f"hydra.run.dir={run}")
            if done.returncode != 0:
                raise RuntimeError(f"the shared tiny run failed:\n{done.stderr[-2000:]}")
            (run.parent / "done").write_text("")
    return run


def copy_run(run: Path, to: Path) -> Path:
    """A copy of the run directory ``run`` at ``to`` (file times kept)."""
    shutil.copytree(run, to, symlinks=True)
    return to
