"""What an environment records of a control step after the homeostatic transition.

Written once for the three environments (composer, batched, GPU), on numpy arrays or
torch tensors alike:

- :func:`count_step`: the episode's counters (control steps, the last step's meals,
  whether its physics diverged), updated in place;
- :func:`step_outcome`: the step's reward and its ``done`` / ``terminated`` /
  ``truncated`` flags (death per ``death_is_terminal``, :func:`~neural_homeostat.envs.
  specs.death_flags`; truncation at the step limit);
- :func:`step_limit`: the control step that truncates an episode, the earlier of the
  collector's ``max_episode_steps`` and the task's ``time_limit``. Composer ends an
  episode on the step after which its clock reaches ``time_limit`` (seconds of physics
  time); the batched and GPU envs, which do not run composer's step, truncate on that
  same step, counted in control steps (:func:`time_limit_steps`).
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from neural_homeostat.envs.specs import death_flags
from neural_homeostat.homeostasis.xp import array_namespace

EXACT_STEPS = 10 ** 6
"""Up to this many control steps (14 hours at 20 Hz), :func:`time_limit_steps` replays
composer's clock exactly; beyond, it divides (at most a step off composer's)."""

_BLOCK = 4096
"""Control steps of composer's clock replayed per numpy call."""


def time_limit_steps(time_limit: float, timestep: float, substeps: int
                     ) -> Optional[int]:
    """The control step on which a composer episode reaches ``time_limit`` seconds.

    Composer ends the episode after the first control step at which the physics time,
    which MuJoCo advances by ``timestep`` at each of the ``substeps`` physics steps from
    0 at the reset, is ``>= time_limit``. Rounding makes that step differ from
    ``ceil(time_limit / (timestep * substeps))`` (0.1 s at 0.01 s x 5 is reached on
    step 3, the clock reading 0.0999... after two), so the same float additions are
    replayed, in order (``np.add.accumulate`` adds sequentially). None for ``inf``.

    Args:
      time_limit: seconds, > 0 (``inf``: no limit).
      timestep: the compiled model's ``opt.timestep``, in seconds.
      substeps: physics steps per control step.
    """
    if math.isinf(time_limit):
        return None
    nominal = time_limit / (timestep * substeps)
    if nominal > EXACT_STEPS:
        return math.ceil(nominal)
    clock, done = 0.0, 0
    while True:
        adds = np.full(_BLOCK * substeps + 1, float(timestep))
        adds[0] = clock
        after = np.add.accumulate(adds)[substeps::substeps]  # after each control step
        reached = np.flatnonzero(after >= time_limit)
        if reached.size:
            return done + int(reached[0]) + 1
        clock, done = float(after[-1]), done + _BLOCK


def step_limit(max_episode_steps: Optional[int], time_limit: float, timestep: float,
               substeps: int) -> Optional[int]:
    """The control step that truncates an episode: the earlier of the collector's cap
    ``max_episode_steps`` and the task's ``time_limit`` (:func:`time_limit_steps`);
    None when neither limits it."""
    limits = [n for n in (max_episode_steps,
                          time_limit_steps(time_limit, timestep, substeps))
              if n is not None]
    return min(limits) if limits else None


def count_step(steps: Any, last_eaten: Any, physics_error: Any, eaten: Any,
               diverged: Any) -> None:
    """Counts one control step of N environments, in place: ``steps`` ``(N,)`` + 1,
    ``last_eaten`` ``(N, n_kinds)`` the step's meals, ``physics_error`` ``(N,)`` where
    its physics diverged. In place, so that an env which is a ``torch.nn.Module``
    (attribute assignment is slow there) or holds views of the arrays keeps them."""
    steps += 1
    last_eaten[...] = eaten
    physics_error[...] = diverged


def step_outcome(reward: Any, died: Any, steps: Any, limit: Optional[int],
                 death_is_terminal: bool, ended: Any = None) -> dict[str, Any]:
    """The step's ``reward`` (float32) and ``done``, ``terminated``, ``truncated``, each
    ``(N, 1)``, of N environments.

    Args:
      reward: the step's reward, ``(N,)`` float64.
      died: the episode ended in death (or a physics error), ``(N,)`` bool.
      steps: control steps of the episode after this one, ``(N,)``.
      limit: the step limit (:func:`step_limit`); None: none.
      death_is_terminal: a death is terminal, or a truncation the value target
        bootstraps through (:func:`~neural_homeostat.envs.specs.death_flags`).
      ended: where the episode ended otherwise (composer's own time limit), ``(N,)``
        bool; None: nowhere.
    """
    xp = array_namespace(died)
    truncated = xp.zeros_like(died) if limit is None else steps >= limit
    if ended is not None:
        truncated = truncated | ended
    out = {"reward": xp.astype(reward, xp.float32)[:, None]}
    out.update(death_flags(died[:, None], truncated[:, None], death_is_terminal))
    return out


__all__ = ["EXACT_STEPS", "count_step", "step_limit", "step_outcome",
           "time_limit_steps"]
