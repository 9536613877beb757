"""Many copies of one task as a ``gymnasium.vector.VectorEnv`` over the batched env.

The batch is :class:`~neural_homeostat.envs.batched.BatchedHomeostatEnv` (one compiled
model, ``mj_step`` per slot, the homeostat vectorised), stepped with its numpy
``step_arrays``. Sub-environment ``i`` behaves as a :class:`HomeostatEnv` given the same
seeds and actions: ``reset(seed=s)`` seeds it with ``s + i``, as gymnasium's
``SyncVectorEnv`` does. Episodes that end are reset in the same step
(``AutoresetMode.SAME_STEP``): the returned observation is the new episode's first, and
``info["final_obs"]`` / ``info["final_info"]`` hold the ended episode's last.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from neural_homeostat.envs import specs
from neural_homeostat.envs.batched import BatchedHomeostatEnv
from neural_homeostat.gym.env import action_space, observation_space
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.seeds import check_seed


def _causes(terminated: np.ndarray, physics_error: np.ndarray) -> np.ndarray:
    """``termination_cause`` per slot: None, ``"viability"`` or ``"physics"``."""
    cause = np.full(len(terminated), None, dtype=object)
    cause[terminated] = "viability"
    cause[terminated & physics_error] = "physics"
    return cause


class HomeostatVectorEnv(VectorEnv):
    """``num_envs`` copies of a homeostatic task, stepped together in this process.

    Args:
      num_envs: number of sub-environments.
      task, reward: as for :class:`HomeostatEnv`.
      max_episode_steps: episodes are truncated after this many control steps (None:
        no limit, as in the paper's training).
      physics_threads: threads stepping the slots' physics (results do not depend on it).
      **overrides: fields of the task's config (``seed`` seeds the shared model, the
        thermal terrain and the slots until ``reset(seed=...)``). The task's
        ``time_limit`` truncates on the step :class:`HomeostatEnv`'s would.

    Observations ``(num_envs, obs_dim)`` float32, actions ``(num_envs, action_dim)`` in
    [-1, 1], rewards float64, ``terminated`` on death, ``truncated`` at the step or
    time limit.
    ``info`` has the keys of :class:`HomeostatEnv`'s, batched with gymnasium's ``_key``
    masks; no rendering.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, task: str = "trp",
                 reward: str | RewardConfig = "shaped",
                 max_episode_steps: int | None = None, physics_threads: int = 1,
                 **overrides: Any) -> None:
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, "
                             f"got {max_episode_steps}")
        reward = RewardConfig.named(reward) if isinstance(reward, str) else reward
        seed = overrides.pop("seed", None)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        # Death always reaches gymnasium as `terminated` (the flag changes no reward).
        self._batch = BatchedHomeostatEnv(
            task, dataclasses.replace(reward, death_is_terminal=True),
            num_envs=num_envs, seed=check_seed(seed),
            max_episode_steps=max_episode_steps, task_overrides=overrides,
            physics_threads=physics_threads)
        self.reward_config = reward
        self.task_name = task
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.single_observation_space = observation_space(
            self._batch.composer_env.observation_spec())
        self.single_action_space = action_space(self._batch.composer_env.action_spec())
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._eaten_total = np.zeros((num_envs, len(self._batch.task.config.food_kinds)),
                                     dtype=np.int64)
        self._started = False

    @property
    def batch(self) -> BatchedHomeostatEnv:
        """The batched env (e.g. ``batch.body.set_interoception(i, x)`` for tests)."""
        return self._batch

    # -------------------------------------------------------------------- infos
    def _infos(self, arrays: dict[str, np.ndarray], terminated: np.ndarray,
               present: np.ndarray | None = None) -> dict[str, Any]:
        """The info keys of :class:`HomeostatEnv`, batched; slots outside ``present``
        (every slot for None) hold zeros (None) and False masks, as gymnasium's."""
        present = np.ones(self.num_envs, dtype=bool) if present is None else present
        values = {
            "interoception": self._batch.body.interoception().astype(np.float64),
            "eaten": arrays[specs.EATEN].astype(np.int64),
            "eaten_total": self._eaten_total.copy(),
            "termination_cause": _causes(terminated, arrays[specs.PHYSICS_ERROR][:, 0]),
        }
        infos: dict[str, Any] = {}
        for key, value in values.items():
            value[~present] = None if value.dtype == object else 0
            infos[key], infos[f"_{key}"] = value, present.copy()
        return infos

    # ------------------------------------------------------------------ episodes
    def _seeds(self, seed: int | Sequence[int] | None) -> list[int] | None:
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)):
            return [check_seed(int(seed) + i) for i in range(self.num_envs)]
        seeds = [check_seed(s) for s in seed]
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        return seeds

    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets every sub-environment, or those of ``options["reset_mask"]``.

        ``seed``: an int ``s`` seeds sub-environment ``i`` with ``s + i``; a list gives
        each its own; None continues their random streams.

        Raises:
          ValueError / TypeError: bad seeds, a bad ``reset_mask`` or another option.
        """
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; "
                             f"only 'reset_mask' is taken")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif (not isinstance(mask, np.ndarray) or mask.dtype != np.bool_
              or mask.shape != (self.num_envs,)):
            raise TypeError(f"reset_mask must be a bool array of shape "
                            f"({self.num_envs},), got {mask!r}")
        elif not self._started and not mask.all():
            raise ValueError("the first reset must reset every sub-environment")
        seeds = self._seeds(seed)
        if seeds is not None:
            super().reset(seed=seeds[0])
            for i in np.flatnonzero(mask):
                self._batch.seed_slot(int(i), seeds[i])
        self._batch.reset_slots(mask)
        self._eaten_total[mask] = 0
        self._started = True
        arrays = self._batch.observation_arrays()
        return arrays[specs.OBSERVATION], self._infos(
            arrays, np.zeros(self.num_envs, dtype=bool), mask)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        """One control step of every sub-environment; ended ones start anew at once.

        Raises:
          gymnasium.error.ResetNeeded: before the first ``reset``.
          ValueError: actions of the wrong shape, or holding NaN or infinite values.
        """
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, "
                             f"got {actions.shape}")
        out = self._batch.step_arrays(actions)
        terminated = out["terminated"][:, 0].copy()
        truncated = out["truncated"][:, 0].copy()
        if self.max_episode_steps is not None:  # as gymnasium's TimeLimit: both may hold
            truncated |= out[specs.STEP_COUNT][:, 0] >= self.max_episode_steps
        rewards = out["reward"][:, 0].astype(np.float64)
        self._eaten_total += out[specs.EATEN]
        infos = self._infos(out, terminated)
        obs = out[specs.OBSERVATION]
        ended = terminated | truncated
        if ended.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = obs[i].copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
            infos["final_info"] = self._infos(out, terminated, ended)
            infos["_final_info"] = ended.copy()
            self._batch.reset_slots(ended)
            self._eaten_total[ended] = 0
            fresh = self._batch.observation_arrays()
            obs = np.where(ended[:, None], fresh[specs.OBSERVATION], obs)
            after = self._infos(fresh, np.zeros(self.num_envs, dtype=bool))
            for key in ("interoception", "eaten", "eaten_total", "termination_cause"):
                infos[key][ended] = after[key][ended]
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        self._batch.close(raise_if_closed=False)
