"""Test runs of a policy (SPEC 6): a batch of episodes with stochastic actions.

Every slot of one batched environment runs one episode; a slot that ends early is
reset by the environment and keeps stepping with the others, but only its first
episode counts. Each episode is capped at ``max_steps`` control steps.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from omegaconf import DictConfig
from torchrl.envs.utils import ExplorationType, set_exploration_type

from neural_homeostat.envs import specs
from neural_homeostat.training import factories
from neural_homeostat.training.integrators import eval_integrator
from neural_homeostat.training.metrics import (END_CAP, END_DEATH, END_PHYSICS,
                                               classify_ends)
from neural_homeostat.training.runtime import torch_threads
from neural_homeostat.training.schedule import Stream, derive_seed


@dataclasses.dataclass
class EvalResult:
    """One evaluation: per-episode values, episodes in slot order."""

    lengths: np.ndarray
    """Episode lengths, in control steps, ``(n,)``."""
    returns: np.ndarray
    """Undiscounted returns, ``(n,)``."""
    intero_norm: np.ndarray
    """Per-episode mean of ||x^i|| over its steps, ``(n,)``."""
    eaten: np.ndarray
    """Balls eaten per food kind, ``(n, n_kinds)``."""
    ends: np.ndarray
    """How each episode ended: death, physics or cap."""
    kinds: tuple[str, ...]
    """Names of the food kinds (the columns of ``eaten``)."""

    def metrics(self) -> dict[str, float]:
        """The ``eval/`` values (:func:`~neural_homeostat.training.metrics.eval_keys`)."""
        out: dict[str, float] = {}
        for name, values in (("length", self.lengths), ("return", self.returns)):
            v = np.asarray(values, dtype=np.float64)
            out[f"eval/{name}_mean"] = float(v.mean())
            out[f"eval/{name}_median"] = float(np.median(v))
            out[f"eval/{name}_min"] = float(v.min())
            out[f"eval/{name}_max"] = float(v.max())
        out["eval/intero_norm_mean"] = float(np.mean(self.intero_norm))
        for k, kind in enumerate(self.kinds):
            out[f"eval/eaten_{kind}_mean"] = float(np.mean(self.eaten[:, k]))
        out["eval/deaths"] = float(np.sum(self.ends == END_DEATH))
        out["eval/physics_errors"] = float(np.sum(self.ends == END_PHYSICS))
        out["eval/capped"] = float(np.sum(self.ends == END_CAP))
        return out

    def episodes(self) -> list[dict[str, Any]]:
        """Per-episode records, JSON-ready."""
        return [{"length": int(self.lengths[i]), "return": float(self.returns[i]),
                 "intero_norm_mean": float(self.intero_norm[i]),
                 "eaten": {kind: int(self.eaten[i, k])
                           for k, kind in enumerate(self.kinds)},
                 "end": str(self.ends[i])}
                for i in range(len(self.lengths))]


@torch.no_grad()
def evaluate(env: EnvBase, policy: TensorDictModuleBase, max_steps: int,
             kinds: Sequence[str], bound: float,
             device: torch.device | str = "cpu") -> EvalResult:
    """Runs the first episode of every slot of ``env`` (batch ``[n]``) to its end.

    Args:
      env: a batched environment on the CPU; seed it before the call.
      policy: the actor; its actions are sampled (``ExplorationType.RANDOM``).
      max_steps: episode cap in control steps; slots still alive are capped.
      kinds: food kind names, one per column of ``"eaten"``.
      bound: the viability bound (to tell a cap from a death at the cap).
      device: where ``policy`` runs.
    """
    n = int(env.batch_size[0])
    length = np.zeros(n, dtype=np.int64)
    ret = np.zeros(n)
    norm_sum = np.zeros(n)
    eaten = np.zeros((n, len(kinds)), dtype=np.int64)
    finished = np.zeros(n, dtype=bool)
    ends = np.full(n, END_CAP, dtype=object)
    td = env.reset()
    with set_exploration_type(ExplorationType.RANDOM):
        for _ in range(max_steps):
            action = policy(td.select("observation").to(device)).get("action")
            td.set("action", action.to(td.device))
            td, td_next = env.step_and_maybe_reset(td)
            nxt = td.get("next")
            active = ~finished
            reward = nxt.get("reward").reshape(n).double().numpy()
            intero = nxt.get(specs.INTEROCEPTION).reshape(n, -1).double().numpy()
            ret[active] += reward[active]
            length[active] += 1
            norm_sum[active] += np.linalg.norm(intero, axis=-1)[active]
            eaten[active] += nxt.get(specs.EATEN).reshape(n, -1).numpy()[active]
            done = nxt.get("done").reshape(n).numpy() & active
            if done.any():
                ends[done] = classify_ends(
                    nxt.get(specs.PHYSICS_ERROR).reshape(n).numpy()[done],
                    length[done], intero[done], max_steps, bound)
                finished |= done
            if finished.all():
                break
            td = td_next
    return EvalResult(lengths=length, returns=ret,
                      intero_norm=norm_sum / np.maximum(length, 1), eaten=eaten,
                      ends=ends, kinds=tuple(kinds))


def nan_metrics(keys: Sequence[str]) -> dict[str, float]:
    """The ``eval/`` columns of an iteration without an evaluation."""
    return {k: math.nan for k in keys}


def make_eval_env(cfg: DictConfig, env_root: int) -> EnvBase:
    """The evaluation environments (``cfg.eval.episodes`` of them), seeded once; each
    evaluation reseeds them (:func:`test_runs`). They step ``eval.integrator`` (the
    paper's RK4 by default, whatever the training integrator)."""
    return factories.env_maker(cfg, evaluation=True)(
        cfg.eval.episodes, derive_seed(env_root, Stream.EVAL_ENV), cfg.eval.max_steps,
        task_overrides={"integrator": eval_integrator(cfg)})


def test_runs(done: int, cfg: DictConfig, eval_env, learner: factories.Learner,
              env_root: int, task: Any, device: torch.device) -> EvalResult:
    """The evaluation after ``done`` iterations, seeded from (seed, done)."""
    eval_env.set_seed(derive_seed(env_root, Stream.EVAL_ENV, done))
    torch.manual_seed(derive_seed(cfg.seed, Stream.EVAL_TORCH, done))
    with torch_threads(cfg.threads.collect):
        return evaluate(eval_env, learner.actor, cfg.eval.max_steps, task.food_kinds,
                        task.viability_bound, device)


__all__ = ["make_eval_env", "test_runs", "EvalResult", "evaluate", "nan_metrics"]
