"""Train a homeostatic PPO agent: ``python train.py [group=option ...] [key=value ...]``.

    python train.py experiment=quick                   # 5-8 minutes on 2 cores (README, "The first run")
    python train.py -m reward=shaped,biased,homeo,cartpole
    python train.py resume=runs/2025-01-01/12-00-00_trp_shaped

The config lives in ``conf/`` (see ``conf/config.yaml``); the loop in
``neural_homeostat.training``. Errors in the config or the checkpoint end with one
``error: ...`` line and exit status 2; Ctrl-C saves a checkpoint and exits with 130,
SIGTERM (what Slurm sends first) likewise with 143, so a scheduler may requeue it.
A run never writes into another run's directory: ``hydra.run.dir=`` (or, with ``-m``,
``hydra.sweep.dir=``) must be new or empty, and a directory a run is writing in is
locked (``neural_homeostat.runs``); both are checked before Hydra writes.
"""

from __future__ import annotations

import errno
import logging
import os
import signal
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import neural_homeostat.envs.factory  # noqa: E402,F401  (its imports set warning filters)

from neural_homeostat.hydra_cli import (claim_command_line, hydra_job_started,  # noqa: E402
                                        remove_fresh_hydra_dirs, resolve_resume,
                                        run_hydra)
from neural_homeostat.runs.files import remove_if_fresh  # noqa: E402
from neural_homeostat.training import (CheckpointError, ConfigError,  # noqa: E402
                                       RunDirError, TrainingInterrupted,
                                       register_configs, train)
from neural_homeostat.training.progress_report import stop, sweep_job  # noqa: E402
from neural_homeostat.training.runtime import (Terminated,  # noqa: E402
                                               raise_terminated, terminate_as_interrupt)

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict:
    hydra_job_started()
    hydra_cfg = HydraConfig.get()
    run_dir = hydra_cfg.runtime.output_dir  # a resumed run's: <run>/resumed/<time>
    job = sweep_job(hydra_cfg)  # None outside a sweep
    try:
        with terminate_as_interrupt():  # (a Slurm job of a sweep runs main() alone)
            return train(cfg, run_dir=run_dir, overrides=list(hydra_cfg.overrides.task),
                         job=job)
    except (ConfigError, CheckpointError, RunDirError) as err:
        logging.shutdown()  # a failed start leaves no directory of its own behind
        remove_if_fresh(run_dir)
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    # A Ctrl-C or SIGTERM: the message goes to stderr (a pipe that is gone, `| tee`
    # stopped by the same Ctrl-C, is no error) and train.log; SystemExit, not an
    # Exception, so that Hydra's launcher starts no further job of a sweep.
    except TrainingInterrupted as err:  # 130 for Ctrl-C, 143 for SIGTERM
        stop(str(err), job, status=err.exit_status)
    except OSError as err:  # a full disk: one line; the start left nothing behind
        if err.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        logging.shutdown()
        remove_if_fresh(run_dir)
        print(f"error: {err}", file=sys.stderr)
        sys.exit(1)
    except KeyboardInterrupt as err:  # before the first iteration, or a second signal
        logging.shutdown()
        remove_if_fresh(run_dir)
        status = getattr(err, "exit_status", 130)
        stop(stop_message(status), job, status=status)


def stop_message(status: int) -> str:
    """What a run stopped before its first iteration says: by Ctrl-C (130) or SIGTERM."""
    return "terminated (SIGTERM)" if status == Terminated.exit_status else "interrupted"


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, raise_terminated)  # it unwinds as a Ctrl-C does
    try:
        resolve_resume(sys.argv)
        claimed = claim_command_line(sys.argv[1:])
    except (CheckpointError, RunDirError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    with claimed:
        try:
            status = run_hydra(main)
        except SystemExit as exit_:  # a sweep's job refused its config: the sweep's
            if exit_.code == 2:      # folder goes too, if it holds nothing else
                remove_fresh_hydra_dirs(sys.argv[1:])
            raise
        except KeyboardInterrupt as err:  # before Hydra started the job
            status = getattr(err, "exit_status", 130)
            print("\n" + stop_message(status), file=sys.stderr)
        sys.exit(status)
