"""Small factories the training loop is written over: env, models, loss, collector.

Each reads its own part of the config; none hides a number of its own. The networks
(:func:`~neural_homeostat.training.policy.make_models`) are built in
:mod:`~neural_homeostat.training.policy`, below this module, which rebuilds a stored
policy with them.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable, Mapping

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType
from torchrl.objectives.value import GAE

from neural_homeostat.agents import ClipKLPPOLoss
from neural_homeostat.agents.normalization import ReturnScaler, RunningObservationNorm
from neural_homeostat.envs.batched import available_cores
from neural_homeostat.envs.factory import make_env
from neural_homeostat.training.collector import BatchCollector
from neural_homeostat.training.policy import load_policy, make_models, policy_state
from neural_homeostat.training.config import ConfigError, reward_config, task_config

EnvFn = Callable[[int, int, "int | None"], EnvBase]
"""``env_fn(num_envs, seed, max_episode_steps)`` -> a batched env, actions in [0, 1]."""


def pick_device(name: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu; ``cuda`` must be available."""
    name = str(name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device=cuda but CUDA is not available here; "
                          "use device=auto or device=cpu")
    return torch.device(name)


def physics_threads(collector: DictConfig) -> int:
    """``collector.physics_threads``, with 0 resolved: one per core in-process, else 1."""
    n = int(collector.physics_threads)
    if n < 0:
        raise ConfigError(f"collector.physics_threads must be >= 0, got {n}")
    if n == 0:
        n = available_cores() if int(collector.workers) <= 1 else 1
    return n


def env_maker(cfg: DictConfig, evaluation: bool = False) -> EnvFn:
    """The env factory of a run: task, reward, backend and physics threads fixed by
    ``cfg``. With ``env.backend=warp`` the training envs simulate on the run's device;
    the test runs (``evaluation``: a few long episodes) use the batched CPU env.
    An action holding NaN or an infinity (a policy that diverged) ends that episode as
    a physics error, counted in ``train/physics_errors`` (``eval/`` for the test runs),
    instead of crashing the run or writing NaN rewards into the batch."""
    task = task_config(cfg.env)
    backend = str(cfg.env.backend)
    device = "cpu"
    if backend == "warp":
        if evaluation:
            backend = "batched"
        else:
            device = str(pick_device(cfg.device))
    return functools.partial(make_env, task.name, reward_config(cfg.reward),
                             config=task, backend=backend, device=device,
                             physics_threads=physics_threads(cfg.collector),
                             nonfinite_actions="physics_error")


def make_loss(agent: DictConfig, actor, critic) -> ClipKLPPOLoss:
    """Clipped surrogate + clipped value loss + entropy bonus + KL penalty."""
    return ClipKLPPOLoss(actor, critic, clip_epsilon=agent.clip_epsilon,
                         critic_coeff=agent.critic_coeff, clip_value=agent.clip_value,
                         entropy_coeff=agent.entropy_coeff, kl_coeff=agent.kl_coeff,
                         loss_critic_type=str(agent.loss_critic_type))


def make_gae(agent: DictConfig, critic) -> GAE:
    """GAE over a whole batch; bootstraps unless ``("next", "terminated")``."""
    return GAE(gamma=agent.gamma, lmbda=agent.lmbda, value_network=critic,
               average_gae=False)


def make_optimizer(agent: DictConfig, params) -> torch.optim.Optimizer:
    """One Adam (or AdamW, ``agent.optimizer``) over actor and critic; the learning
    rate starts at ``agent.lr`` and is set by the schedule (``agent.lr_schedule``)."""
    if str(agent.optimizer) == "adamw":
        return torch.optim.AdamW(params, lr=agent.lr, eps=agent.adam_eps,
                                 weight_decay=float(agent.weight_decay))
    return torch.optim.Adam(params, lr=agent.lr, eps=agent.adam_eps)


@dataclasses.dataclass
class Learner:
    """What the update changes: the networks, their loss, GAE and the optimiser."""

    actor: ProbabilisticTensorDictSequential
    critic: TensorDictModule
    loss: ClipKLPPOLoss
    gae: GAE
    optimizer: torch.optim.Optimizer
    params: list
    """Actor and critic parameters together (the optimiser's and the clipping's)."""
    obs_norm: RunningObservationNorm | None = None
    """The networks' shared observation normalisation (``agent.obs_norm``)."""
    reward_scaler: ReturnScaler | None = None
    """Divides each batch's rewards before GAE (``agent.reward_scale``)."""

    def state_dict(self) -> dict[str, Any]:
        state = {**policy_state(self.actor), "critic": self.critic.state_dict(),
                 "optimizer": self.optimizer.state_dict()}
        if self.reward_scaler is not None:
            state["reward_scaler"] = self.reward_scaler.state_dict()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        load_policy(self.actor, state)
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        if self.reward_scaler is not None:
            self.reward_scaler.load_state_dict(state["reward_scaler"])

    def observe(self, batch) -> None:
        """After an iteration's update: folds its batch's observations into the
        observation statistics (the next iteration collects with them)."""
        if self.obs_norm is not None:
            self.obs_norm.update(batch.get("observation"))

    def set_lr(self, lr: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    @property
    def lr(self) -> float:
        """The optimiser's learning rate now (saved with its state)."""
        return float(self.optimizer.param_groups[0]["lr"])


def make_learner(agent: DictConfig, obs_dim: int, action_dim: int,
                 device: torch.device, num_envs: int = 1) -> Learner:
    """Models, loss, GAE and optimiser of one run (seed torch before calling);
    ``num_envs``: the training batches' environments (for ``agent.reward_scale``)."""
    actor, critic = make_models(agent, obs_dim, action_dim, device)
    params = list(actor.parameters()) + list(critic.parameters())
    norms = [m for m in actor.modules() if isinstance(m, RunningObservationNorm)]
    scaler = (ReturnScaler(num_envs, float(agent.gamma)).to(device)
              if agent.reward_scale else None)
    return Learner(actor=actor, critic=critic, loss=make_loss(agent, actor, critic),
                   gae=make_gae(agent, critic), optimizer=make_optimizer(agent, params),
                   params=params, obs_norm=norms[0] if norms else None,
                   reward_scaler=scaler)


def env_sizes(env_fn: EnvFn) -> tuple[int, int]:
    """(observation size, action size) of the run's environment.

    Raises:
      ConfigError: the environment cannot be built from the config.
    """
    try:
        probe = env_fn(1, 0, None)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"env: {err}") from None
    sizes = (int(probe.observation_spec["observation"].shape[-1]),
             int(probe.action_spec.shape[-1]))
    probe.close()
    return sizes


def worker_seeds(seed: int, workers: int) -> list[int]:
    """Independent environment seeds of the collector's workers."""
    return [int(s.generate_state(1)[0] & 0x7FFFFFFF)
            for s in np.random.SeedSequence(int(seed)).spawn(workers)]


def make_collector(collector: DictConfig, env_fn: EnvFn, policy,
                   device: torch.device, seed: int):
    """Collects ``frames_per_batch`` steps per call to ``next()``.

    With ``backend`` fast, a :class:`~neural_homeostat.training.collector.BatchCollector`
    in this process steps a batched env of ``num_envs``. With torchrl and ``workers``
    <= 1, one :class:`~torchrl.collectors.Collector` does the same; otherwise a
    :class:`~torchrl.collectors.MultiSyncCollector` runs ``workers`` processes, each
    with ``num_envs / workers`` environments, and concatenates their batches along the
    environment axis. Batches have shape ``[num_envs, frames_per_batch / num_envs]``.
    """
    common = dict(frames_per_batch=int(collector.frames_per_batch), total_frames=-1,
                  env_device="cpu", policy_device=device, storing_device=device,
                  exploration_type=ExplorationType.RANDOM, split_trajs=False,
                  auto_register_policy_transforms=False)
    cap = collector.max_episode_steps
    if str(collector.backend) == "fast":
        return BatchCollector(env_fn(int(collector.num_envs), seed, cap), policy,
                              int(collector.frames_per_batch), policy_device=device,
                              storing_device=device,
                              exploration_type=ExplorationType.RANDOM)
    if collector.workers <= 1:
        return Collector(env_fn(int(collector.num_envs), seed, cap), policy, **common)
    per_worker = int(collector.num_envs) // int(collector.workers)
    fns = [functools.partial(env_fn, per_worker, s, cap)
           for s in worker_seeds(seed, int(collector.workers))]
    return MultiSyncCollector(fns, policy, cat_results=0, **common)


__all__ = ["EnvFn", "Learner", "env_maker", "env_sizes", "make_collector",
           "make_gae", "make_learner", "make_loss", "make_models", "make_optimizer",
           "pick_device", "worker_seeds"]
