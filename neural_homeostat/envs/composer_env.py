"""A TorchRL environment around one composer homeostatic task (the reference path)."""

from __future__ import annotations

import numpy as np
import torch
from dm_control import composer
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from neural_homeostat.composer.tasks.base import TERMINATION_PHYSICS
from neural_homeostat.envs import specs
from neural_homeostat.envs.episodes import step_outcome


class ComposerHomeostatEnv(EnvBase):
    """One composer environment stepped through composer's own ``step``.

    Actions are in [-1, 1] (the task clips values outside it and refuses a wrong
    shape); the episode ends on death (or the composer time limit).
    ``death_is_terminal`` picks the learner's view of death: terminal, or a reset
    that the value target bootstraps through (reported as ``truncated``).
    ``nonfinite_actions`` sets the task's answer to an action holding NaN or an
    infinity: ``"raise"`` (ValueError) or ``"physics_error"`` (the step ends the episode
    with ``physics_error`` set and reward 0).
    """

    def __init__(self, env: composer.Environment, death_is_terminal: bool = False,
                 max_episode_steps: int | None = None,
                 device: torch.device | str = "cpu",
                 nonfinite_actions: str = "raise") -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self._env = env
        self._task = env.task
        self._task.nonfinite_actions = nonfinite_actions
        self.death_is_terminal = bool(death_is_terminal)
        self.max_episode_steps = max_episode_steps
        layout = self._task.observation_layout
        self.obs_dim = layout.size
        self.n_intero = layout.n_intero
        self.n_kinds = len(self._task.config.food_kinds)
        self.action_dim = int(env.action_spec().shape[0])
        self.observation_spec = specs.observation_spec(self.obs_dim, self.n_intero,
                                                       self.n_kinds, device=device)
        self.action_spec = specs.action_spec(self.action_dim, device=device)
        self.reward_spec = specs.reward_spec(device=device)
        self.done_spec = specs.done_spec(device=device)
        self._steps = 0

    @property
    def composer_env(self) -> composer.Environment:
        return self._env

    @property
    def task(self):
        return self._task

    def _obs_td(self, observation, physics_error: bool) -> dict:
        return {
            specs.OBSERVATION: torch.as_tensor(observation["observation"],
                                               dtype=torch.float32),
            specs.INTEROCEPTION: torch.as_tensor(self._task.interoception,
                                                 dtype=torch.float32),
            specs.EATEN: torch.as_tensor(self._task.last_eaten, dtype=torch.int64),
            specs.PHYSICS_ERROR: torch.tensor([physics_error]),
            specs.STEP_COUNT: torch.tensor([self._steps], dtype=torch.int64),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        ts = self._env.reset()
        self._steps = 0
        out = self._obs_td(ts.observation, False)
        out.update({k: torch.zeros(1, dtype=torch.bool)
                    for k in ("done", "terminated", "truncated")})
        return TensorDict(out, batch_size=[], device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict["action"].detach().cpu().numpy().astype(np.float64)
        ts = self._env.step(action)
        self._steps += 1
        physics_error = self._task.termination_cause == TERMINATION_PHYSICS
        died = ts.last() and (self._task.termination_cause is not None)
        out = self._obs_td(ts.observation, physics_error)
        # The batched envs' rule, for N = 1; composer's own time limit ends the
        # episode without a death (``ended``).
        outcome = step_outcome(np.array([ts.reward or 0.0]), np.array([died]),
                               np.array([self._steps]), self.max_episode_steps,
                               self.death_is_terminal,
                               ended=np.array([ts.last() and not died]))
        out.update({key: torch.from_numpy(value[0]) for key, value in outcome.items()})
        return TensorDict(out, batch_size=[], device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        self._env.random_state.seed(seed)
