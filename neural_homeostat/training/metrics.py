"""What is logged: the metric names, and episode statistics from a collected batch.

Names are grouped by prefix: ``train/`` (the collected experience and timings),
``loss/`` (the update, averaged over the iteration's minibatches), ``update/`` (the
whole update's health, measured once after it) and ``eval/`` (the test runs, SPEC 6). The set of columns is fixed before the run starts, so every row
of ``metrics.csv`` has the same columns; a value that does not exist in an iteration
(no episode ended, no evaluation) is NaN.

How an episode ended is read from the step that ended it: a *physics* end when the
step's ``physics_error`` flag is set, a *cap* when it reached the episode cap with the
internal state still viable, and a *death* otherwise (the internal state left the
viable range). Deaths and physics ends are counted apart.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase

from neural_homeostat.envs import specs
from neural_homeostat.homeostasis.drive import is_viable

TRAIN_KEYS = (
    "train/episodes",                 # episodes that ended in this iteration's batch
    "train/episode_length_mean",      # their mean length, in control steps
    "train/episode_length_max",
    "train/deaths",
    "train/deaths_cumulative",        # SPEC 6, Fig. 3 top right (lower is better)
    "train/physics_errors",
    "train/physics_errors_cumulative",
    "train/reward_mean",              # per step
    "train/intero_norm_mean",         # mean ||x^i|| over the batch's steps
    "train/lr",
    "train/fps",                      # environment steps per second of collection
    "train/time_collect_s",
    "train/time_update_s",            # GAE + epochs of minibatch updates
)
"""Logged after every iteration."""

LOSS_METRICS = {
    "loss/objective": "loss_objective",
    "loss/critic": "loss_critic",
    "loss/entropy": "loss_entropy",
    "loss/kl": "loss_kl",
    "loss/policy_entropy": "entropy",
    "loss/clip_fraction": "clip_fraction",
    "loss/kl_estimate": "kl_estimate",
    "loss/explained_variance": "explained_variance",
}
"""Logged name -> entry of :class:`~neural_homeostat.agents.ClipKLPPOLoss`'s output."""

LOSS_KEYS = (*LOSS_METRICS, "loss/total", "loss/grad_norm")
"""Logged after every iteration; ``grad_norm`` is measured before clipping."""

UPDATE_KEYS = (
    "update/kl",                      # KL(before || after) of the whole update, on the batch
    "update/clip_fraction",           # share of the batch with |rho - 1| > clip_epsilon after it
    "update/explained_variance",      # of the updated critic on the batch's value targets
    "update/concentration",           # the Beta policy's mean alpha + beta
    "update/action_std",              # its mean per-dimension std, in action units
    "update/steps",                   # gradient steps taken (agent.target_kl may stop early)
    "update/epochs",                  # epochs begun
    "update/lr_end",                  # learning rate after the update (adaptive: its latest)
    "update/lr_peak",                 # the largest rate a step of the update took
)
"""Logged after every iteration: the health of the whole update
(:func:`~neural_homeostat.training.update.update_health`), measured once after it."""

END_DEATH, END_PHYSICS, END_CAP = "death", "physics", "cap"


def eval_keys(kinds: Sequence[str]) -> tuple[str, ...]:
    """The ``eval/`` columns for a task whose food kinds are ``kinds``."""
    keys = []
    for name in ("length", "return"):
        keys += [f"eval/{name}_{stat}" for stat in ("mean", "median", "min", "max")]
    keys += ["eval/intero_norm_mean"]
    keys += [f"eval/eaten_{kind}_mean" for kind in kinds]
    keys += ["eval/deaths", "eval/physics_errors", "eval/capped"]
    return tuple(keys)


def columns(kinds: Sequence[str]) -> tuple[str, ...]:
    """Every column of ``metrics.csv``, in order."""
    return ("iteration", "frames", *TRAIN_KEYS, *LOSS_KEYS, *UPDATE_KEYS, *eval_keys(kinds))


def classify_ends(physics_error: np.ndarray, step_count: np.ndarray,
                  interoception: np.ndarray, cap: int | None,
                  bound: float) -> np.ndarray:
    """How each of a set of ended episodes ended: an array of ``END_*`` strings.

    Args:
      physics_error: the ending step's flag, ``(n,)``.
      step_count: the episode's length, ``(n,)``.
      interoception: the internal state after the ending step, ``(n, k)``.
      cap: the episode cap in control steps, or None.
      bound: the viability bound.
    """
    physics = np.asarray(physics_error, dtype=bool).reshape(-1)
    out = np.full(physics.shape, END_DEATH, dtype=object)
    if cap is not None:
        capped = (np.asarray(step_count).reshape(-1) >= cap) & is_viable(interoception,
                                                                         bound)
        out[capped] = END_CAP
    out[physics] = END_PHYSICS
    return out


@dataclasses.dataclass
class BatchEpisodes:
    """The episodes that ended inside one collected batch."""

    lengths: np.ndarray
    """Their lengths, in control steps (the whole episode, also the part collected
    in earlier iterations)."""
    ends: np.ndarray
    """How each ended (``END_*``)."""

    @property
    def deaths(self) -> int:
        return int(np.sum(self.ends == END_DEATH))

    @property
    def physics_errors(self) -> int:
        return int(np.sum(self.ends == END_PHYSICS))


def batch_episodes(batch: TensorDictBase, cap: int | None, bound: float
                   ) -> BatchEpisodes:
    """Ended episodes of a collected batch, from ``("next", "done")`` and friends."""
    nxt = batch.get("next")
    done = nxt.get("done").reshape(-1).cpu().numpy()
    steps = nxt.get(specs.STEP_COUNT).reshape(-1).cpu().numpy()[done]
    physics = nxt.get(specs.PHYSICS_ERROR).reshape(-1).cpu().numpy()[done]
    intero = nxt.get(specs.INTEROCEPTION)
    intero = intero.reshape(-1, intero.shape[-1]).cpu().numpy()[done]
    return BatchEpisodes(lengths=steps.astype(np.int64),
                         ends=classify_ends(physics, steps, intero, cap, bound))


def batch_metrics(batch: TensorDictBase, episodes: BatchEpisodes) -> dict[str, float]:
    """``train/`` values of one batch that do not need the run's history."""
    nxt = batch.get("next")
    intero = nxt.get(specs.INTEROCEPTION).float()
    lengths = episodes.lengths
    return {
        "train/episodes": float(len(lengths)),
        "train/episode_length_mean": float(lengths.mean()) if len(lengths) else math.nan,
        "train/episode_length_max": float(lengths.max()) if len(lengths) else math.nan,
        "train/deaths": float(episodes.deaths),
        "train/physics_errors": float(episodes.physics_errors),
        "train/reward_mean": float(nxt.get("reward").float().mean()),
        "train/intero_norm_mean": float(torch.linalg.vector_norm(intero, dim=-1).mean()),
    }


__all__ = ["BatchEpisodes", "END_CAP", "END_DEATH", "END_PHYSICS", "LOSS_KEYS",
           "LOSS_METRICS", "TRAIN_KEYS", "UPDATE_KEYS", "batch_episodes", "batch_metrics",
           "classify_ends", "columns", "eval_keys"]
