"""The one factory of the TorchRL environments training and experiments use, and the
one map of the policy's actions to the environment's.

The policy acts in the unit box ``[0, 1]^d`` (a Beta sample, SPEC 5); every
environment acts in ``[-1, 1]^d``. :func:`to_env_action` is that map, and
:class:`UnitBoxActions` applies it as the transform :func:`make_env` puts in front of
the environment; the fast collector and the experiments call the same function.
"""

from __future__ import annotations

from typing import Any, Mapping

import torch
from torchrl.data import Bounded, Composite, TensorSpec
from torchrl.envs import EnvBase, SerialEnv, Transform, TransformedEnv

from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.registry import load

BACKENDS = ("batched", "composer", "warp")
"""How the environments are stepped: the batched fast path (MuJoCo on the CPU),
composer's own step, or MuJoCo Warp with the homeostat on torch tensors (a GPU)."""


def to_env_action(action: Any) -> Any:
    """The environment's action, in [-1, 1], of a policy action in [0, 1]: ``2a - 1``
    (numpy arrays and torch tensors alike)."""
    return action * 2 - 1


class UnitBoxActions(Transform):
    """The policy acts in ``[0, 1]^d``; the environment below in ``[-1, 1]^d``.

    On the way in (``inv``), ``action`` goes through :func:`to_env_action`; the action
    spec above is the unit box.
    """

    def __init__(self) -> None:
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=["action"],
                         out_keys_inv=["action"])

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        return to_env_action(action)

    @staticmethod
    def _unit(spec: TensorSpec) -> Bounded:
        return Bounded(low=0.0, high=1.0, shape=spec.shape, dtype=spec.dtype,
                       device=spec.device)

    def transform_action_spec(self, action_spec: TensorSpec) -> TensorSpec:
        if isinstance(action_spec, Composite):
            action_spec = action_spec.clone()
            action_spec["action"] = self._unit(action_spec["action"])
            return action_spec
        return self._unit(action_spec)


def make_env(task: str, reward: RewardConfig, num_envs: int = 1, seed: int = 0,
             max_episode_steps: int | None = None, *, config: Any = None,
             task_overrides: Mapping[str, Any] | None = None, backend: str = "batched",
             device: str = "cpu", physics_threads: int = 1,
             unit_actions: bool = True, nonfinite_actions: str = "raise") -> EnvBase:
    """An environment of ``num_envs`` copies of task ``task``, batch ``[num_envs]``.

    Args:
      task: a registered task name (``neural_homeostat.task_names()``).
      reward: the reward definition; its ``death_is_terminal`` sets death semantics.
      num_envs: environments stepped together in this process.
      seed: seed of the first environment; the others are derived from it.
      max_episode_steps: cap on episode length (truncation), None for no cap.
      config: the task's config dataclass (e.g. a ``TRPConfig``), used as it is;
        None: the task's defaults.
      task_overrides: fields of the task's config set on top (see
        ``neural_homeostat.load``).
      backend: "batched" (the fast path), "composer" (composer's own step) or "warp"
        (MuJoCo Warp on ``device``; needs the ``gpu`` extra).
      device: where the environment's tensors live (warp: where it simulates).
      physics_threads: threads stepping the batched env's physics (batched only).
      unit_actions: put :class:`UnitBoxActions` in front (the policy's [0, 1]); False
        gives the bare environment, acting in [-1, 1]. Either way the environment
        clips its own [-1, 1] actions, which clips the policy's to [0, 1].
      nonfinite_actions: what an action holding NaN or an infinity does: "raise"
        (ValueError) or "physics_error" (that environment's step is a physics error:
        reward 0, the episode ends; see :mod:`neural_homeostat.homeostasis.actions`).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown env backend {backend!r}; choose one of "
                         f"{', '.join(BACKENDS)}")
    overrides = dict(task_overrides or {})
    if backend == "warp":
        from neural_homeostat.envs.warp_env import WarpHomeostatEnv
        from neural_homeostat.registry import make_config, replace_fields
        if overrides:
            config = (make_config(task, **overrides) if config is None
                      else replace_fields(config, **overrides))
        # Not a TorchRL EnvBase: the fast collector drives its array interface, and
        # maps the policy's unit-box actions itself (unit_actions).
        return WarpHomeostatEnv(task, reward, num_envs=num_envs, seed=seed,
                                max_episode_steps=max_episode_steps, device=device,
                                config=config, unit_actions=unit_actions,
                                nonfinite_actions=nonfinite_actions)
    if backend == "composer":
        from neural_homeostat.envs.composer_env import ComposerHomeostatEnv
        if config is not None:
            overrides["config"] = config

        def one(i: int) -> ComposerHomeostatEnv:
            return ComposerHomeostatEnv(
                load(task, reward=reward, seed=seed + i, **overrides),
                death_is_terminal=reward.death_is_terminal,
                max_episode_steps=max_episode_steps, device=device,
                nonfinite_actions=nonfinite_actions)
        env = one(0) if num_envs == 1 else SerialEnv(
            num_envs, [lambda i=i: one(i) for i in range(num_envs)])
    else:
        from neural_homeostat.envs.batched import BatchedHomeostatEnv
        env = BatchedHomeostatEnv(task, reward, num_envs=num_envs, seed=seed,
                                  max_episode_steps=max_episode_steps,
                                  task_overrides=overrides, device=device,
                                  physics_threads=physics_threads, config=config,
                                  nonfinite_actions=nonfinite_actions)
    return TransformedEnv(env, UnitBoxActions()) if unit_actions else env


__all__ = ["BACKENDS", "UnitBoxActions", "make_env", "to_env_action"]
