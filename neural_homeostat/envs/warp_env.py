"""The GPU backend: N environments of a task whose physics is MuJoCo Warp and whose
homeostat is the one transition, both on torch tensors on one device.

:class:`WarpHomeostatEnv` has the batched env's array interface
(:meth:`reset_slots`, :meth:`observation_arrays`, :meth:`step_arrays`, the specs), so
the fast collector drives it unchanged; its arrays are torch tensors that never leave
the device. Per control step it

1. writes the action into MuJoCo Warp's controls and steps every world
   (:class:`~neural_homeostat.envs.warp_physics.WarpPhysics`, a CUDA graph on a GPU);
2. runs :func:`~neural_homeostat.homeostasis.transition.homeostatic_step` on the
   torso's pose, the food and the body state (float64 tensors), with the respawn of
   eaten food drawn on the device (:mod:`neural_homeostat.homeostasis.placement`);
3. builds the observation (proprioception, the range sensor, interoception).

Nothing in a step or a reset reads the device back to the host (no ``if`` on a
tensor, no ``.item()``), which on a GPU would wait for the device every step; the
collector checks the actions once per batch (:meth:`deferred_checks`).

Environments that are done are reset on the device by :meth:`reset_slots`, drawing
their initial state from the composer task's distributions: qpos + U(-noise, noise),
qvel + noise * N(0, 1), the body's initial state, and food on free lattice points at
least ``respawn_min_distance`` from the walker. The draws come from one
``torch.Generator`` per env (seeded by ``seed``), not from the composer task's numpy
streams: the same distributions, other samples.
"""

from __future__ import annotations

import contextlib
from typing import Any, Iterator, Mapping, Optional

import torch

from neural_homeostat.envs import specs
from neural_homeostat.envs.episodes import count_step, step_limit, step_outcome
from neural_homeostat.envs.warp_physics import WarpPhysics
from neural_homeostat.homeostasis import placement
from neural_homeostat.homeostasis.actions import ActionGate
from neural_homeostat.homeostasis.foraging import quat_yaw
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.homeostasis.transition import (PhysicsOut, exteroception,
                                                     homeostatic_step)
from neural_homeostat.registry import load

FLOAT = torch.float64
"""The homeostat's dtype on the device (the physics runs in MuJoCo Warp's float32)."""


class WarpHomeostatEnv:
    """``num_envs`` environments of ``task`` on ``device`` (see the module docstring).

    Args:
      task: the registry name (``trp``, ``trp3``, ``thermal``: its hill's contacts
        are made MuJoCo's by :mod:`~neural_homeostat.envs.warp_hfield`; a
        ``terrain_per_episode`` is refused here: the worlds share the model's one
        terrain).
      reward: the reward definition (its death semantics set the done flags).
      num_envs: environments stepped together (thousands on a GPU).
      seed: seeds the shared model and the env's torch generator.
      max_episode_steps: truncate episodes after this many control steps (None: never);
        the task's ``time_limit`` truncates them too, on the step composer's would end
        (:mod:`neural_homeostat.envs.episodes`).
      device: ``cuda`` (or ``cuda:N``), or ``cpu`` for MuJoCo Warp's CPU device.
      config: the task's config dataclass (None: its defaults).
      unit_actions: the policy acts in [0, 1]; the collector maps its actions with
        :func:`~neural_homeostat.envs.factory.to_env_action` before :meth:`step_arrays`.
      nconmax, njmax: MuJoCo Warp's contact and constraint capacity per world.
      nonfinite_actions: an action holding NaN or an infinity raises ValueError
        ("raise") or makes that world's step a physics error ("physics_error"), as in
        the batched env (:mod:`neural_homeostat.homeostasis.actions`).
    """

    on_device = True
    """The collector keeps actions and batches as torch tensors on :attr:`device`."""

    def __init__(self, task: str, reward: RewardConfig, num_envs: int, seed: int = 0,
                 max_episode_steps: Optional[int] = None,
                 device: torch.device | str = "cuda", config: Any = None,
                 unit_actions: bool = False, nconmax: Optional[int] = 32,
                 njmax: Optional[int] = 160, nonfinite_actions: str = "raise") -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got "
                             f"{max_episode_steps}")
        overrides = {} if config is None else {"config": config}
        composer_env = load(task, reward=reward, seed=seed, **overrides)
        composer_env.reset()  # compiles the model, draws the terrain
        self._task = composer_env.task
        self._gate = ActionGate((int(num_envs), self._task.action_size),
                                nonfinite_actions)
        cfg = self._task.config
        if getattr(cfg, "terrain_per_episode", False):
            raise ValueError("the warp env shares one terrain across its environments: "
                             "use terrain_per_episode=False or env.backend=composer")
        self._cfg = cfg
        model, data = composer_env.physics.model.ptr, composer_env.physics.data.ptr
        self.physics = WarpPhysics(model, data, num_envs, cfg.physics.substeps, device,
                                   nconmax=nconmax, njmax=njmax)
        self.device = self.physics.torch_device
        self.num_envs = int(num_envs)
        self.unit_actions = bool(unit_actions)
        self.reward_config = reward
        self.death_is_terminal = bool(reward.death_is_terminal)
        self.max_episode_steps = max_episode_steps
        self.step_limit = step_limit(max_episode_steps, cfg.time_limit,
                                     model.opt.timestep, cfg.physics.substeps)
        """The control step that truncates an episode (None: never)."""
        self._world = self._task.world
        self._body = self._task.body
        self._n_motors = self._task.n_motors
        self._layout = self._task.observation_layout
        self.obs_dim = self._layout.size
        self.action_dim = self._task.action_size
        self._n_kinds = self._layout.n_kinds
        dev = self.device
        self._points = torch.as_tensor(self._task.lattice, dtype=FLOAT, device=dev)
        self._n_food = len(self._task.food_kind)
        # The walker's start pose, as the composer task builds it before its noise
        # (the ground height at the origin included).
        pose = self._task.walker.initial_qpos()
        pose[2] += self._task.arena.ground_height(pose[:2])
        self._pose = torch.as_tensor(pose, dtype=torch.float32, device=dev)
        self._generator = torch.Generator(device=dev)
        self._generator.manual_seed(int(seed))
        n = self.num_envs
        self._food_xy = torch.zeros((n, self._n_food, 2), dtype=FLOAT, device=dev)
        self._state = {name: torch.as_tensor(value, dtype=FLOAT, device=dev)
                       for name, value in self._body.zeros(n).items()}
        self._steps = torch.zeros(n, dtype=torch.int64, device=dev)
        self._last_eaten = torch.zeros((n, self._n_kinds), dtype=torch.int64, device=dev)
        self._physics_error = torch.zeros(n, dtype=torch.bool, device=dev)
        batch = torch.Size([n])
        self.observation_spec = specs.observation_spec(
            self.obs_dim, self._layout.n_intero, self._n_kinds, batch, dev)
        self.action_spec = specs.action_spec(self.action_dim, batch, dev)
        self.reward_spec = specs.reward_spec(batch, dev)
        self.done_spec = specs.done_spec(batch, dev)
        self.batch_size = batch
        self.reset_slots()

    # ---------------------------------------------------------------- plumbing
    @property
    def nonfinite_actions(self) -> str:
        """What an action holding NaN or an infinity does (see the class docstring)."""
        return self._gate.nonfinite

    @property
    def task(self):
        """The composer task whose compiled model and rules the batch shares."""
        return self._task

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        """Reseeds the env's generator (draws of resets and respawns)."""
        del static_seed
        self._generator.manual_seed(int(seed))
        return int(seed)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Nothing to release beyond what garbage collection frees."""
        del raise_if_closed

    @contextlib.contextmanager
    def deferred_checks(self) -> Iterator[None]:
        """Steps inside read nothing back to the host (which on a GPU would wait for
        the device every step): an action holding NaN or an infinity is remembered on
        the device, its rows stepped as physics errors, and the ``nonfinite_actions``
        mode applied once, on leaving (ValueError for "raise", the warning for
        "physics_error"; see :class:`~neural_homeostat.homeostasis.actions.ActionGate`).
        The collector wraps each batch in it."""
        gate = self._gate
        gate.discard()
        gate.deferred = True
        try:
            yield
        except BaseException:
            gate.discard()
            raise
        finally:
            gate.deferred = False
        gate.check()

    def _uniform(self, *shape: int) -> torch.Tensor:
        return torch.rand(shape, generator=self._generator, device=self.device,
                          dtype=FLOAT)

    # ------------------------------------------------------------------ resets
    def reset_slots(self, mask: Any = None) -> None:
        """Starts the environments where ``mask`` holds (all for None) afresh, on the
        device: pose noise, body state and food, from the env's generator.

        The same kernels and the same draws (for every environment) run whatever
        ``mask`` holds, and nothing is read back to the host, so the collector calls
        it after every step with the step's ``done``."""
        n, cfg = self.num_envs, self._cfg
        if mask is None:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        mask = torch.as_tensor(mask, device=self.device).reshape(n).to(torch.bool)
        nq, nv = self.physics.qpos.shape[1], self.physics.qvel.shape[1]
        noise_q = (2.0 * self._uniform(n, nq) - 1.0) * cfg.reset_qpos_noise
        qpos = self._pose + noise_q.to(torch.float32)
        qvel = (cfg.reset_qvel_noise * torch.randn(
            (n, nv), generator=self._generator, device=self.device,
            dtype=FLOAT)).to(torch.float32)
        self.physics.reset_worlds(mask, qpos, qvel)
        walker_xy = self.physics.qpos[:, :2].to(FLOAT)
        food = placement.place(self._generator, self._points, self._n_food, walker_xy,
                               cfg.respawn_min_distance)
        rows = mask[:, None, None]
        self._food_xy = torch.where(rows, food, self._food_xy)
        fresh = self._body.initial_from_uniform(
            self._uniform(n, self._body.n_initial_draws))
        self._state = {name: torch.where(mask.reshape((n,) + (1,) * (v.ndim - 1)),
                                         fresh[name].to(FLOAT), v)
                       for name, v in self._state.items()}
        self._steps = torch.where(mask, 0, self._steps)
        self._last_eaten = torch.where(mask[:, None], 0, self._last_eaten)
        self._physics_error = self._physics_error & ~mask

    # ------------------------------------------------------------------- steps
    def observation_arrays(self) -> dict[str, torch.Tensor]:
        """The observation keys of every environment, as tensors on the device:
        ``observation`` (float32), ``interoception`` (float32), ``eaten``,
        ``physics_error`` and ``step_count``."""
        qpos, qvel = self.physics.qpos, self.physics.qvel
        q64 = qpos.to(FLOAT)
        extero = exteroception(self._world, q64[:, :2], quat_yaw(q64[:, 3:7]),
                               self._food_xy)
        intero = self._body.interoception(self._state)
        obs = self._layout.flatten((qpos[:, 2:], qvel), extero, intero)
        return {specs.OBSERVATION: obs,
                specs.INTEROCEPTION: intero.to(torch.float32),
                specs.EATEN: self._last_eaten.clone(),
                specs.PHYSICS_ERROR: self._physics_error[:, None].clone(),
                specs.STEP_COUNT: self._steps[:, None].clone()}

    def step_arrays(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        """One control step of every environment.

        Args:
          action: ``(num_envs, action_dim)`` in [-1, 1] (clipped to it; NaN or
            infinite values per ``nonfinite_actions``), on the device.

        Returns:
          The keys of :meth:`observation_arrays` after the step, plus ``reward``
          (float32) and ``done``, ``terminated``, ``truncated``, each ``(num_envs, 1)``.
          Environments that are done are not reset: call :meth:`reset_slots`.
        """
        action, bad = self._gate(torch.as_tensor(action, device=self.device,
                                                 dtype=FLOAT))
        self.physics.ctrl.copy_(action[:, :self._n_motors])
        self.physics.step()
        diverged = self.physics.diverged() | bad
        q64 = torch.nan_to_num(self.physics.qpos.to(FLOAT))
        out = PhysicsOut(walker_xy=q64[:, :2], quat=q64[:, 3:7], diverged=diverged)
        points, gen = self._points, self._generator
        min_distance = self._cfg.respawn_min_distance

        def respawn(food_xy, eaten, walker_xy):
            return placement.respawn(gen, points, food_xy, eaten, walker_xy, min_distance)

        step = homeostatic_step(self._world, self._body, self._state, self._food_xy, out,
                                action, self.reward_config, respawn)
        self._state = {k: torch.as_tensor(v, dtype=FLOAT, device=self.device)
                       for k, v in step.state.items()}
        self._food_xy = step.food_xy
        count_step(self._steps, self._last_eaten, self._physics_error, step.eaten,
                   diverged)
        result = self.observation_arrays()
        result.update(step_outcome(step.reward, step.died, self._steps, self.step_limit,
                                   self.death_is_terminal))
        return result

    # ------------------------------------------------------------------- state
    def env_state(self) -> dict[str, Any]:
        """The environments' state for a checkpoint: MuJoCo Warp's positions and
        velocities, the food, the body, the counters and the generator. Resuming from
        it is exact up to MuJoCo Warp's own solver warm start, which is not saved."""
        return {"qpos": self.physics.qpos.cpu().clone(),
                "qvel": self.physics.qvel.cpu().clone(),
                "food_xy": self._food_xy.cpu().clone(),
                "body": {k: v.cpu().clone() for k, v in self._state.items()},
                "steps": self._steps.cpu().clone(),
                "last_eaten": self._last_eaten.cpu().clone(),
                "physics_error": self._physics_error.cpu().clone(),
                "generator": self._generator.get_state().cpu()}

    def load_env_state(self, state: Mapping[str, Any]) -> None:
        """Restores what :meth:`env_state` saved (into an env built alike)."""
        if tuple(state["qpos"].shape) != tuple(self.physics.qpos.shape):
            raise ValueError(f"env state of {tuple(state['qpos'].shape)} does not fit "
                             f"this env ({tuple(self.physics.qpos.shape)})")
        self.physics.set_state(state["qpos"], state["qvel"])
        dev = self.device
        self._food_xy = state["food_xy"].to(dev, FLOAT)
        self._state = {k: v.to(dev, FLOAT) for k, v in state["body"].items()}
        # Copies: the step counts into these in place (episodes.count_step).
        self._steps = state["steps"].to(dev, copy=True)
        self._last_eaten = state["last_eaten"].to(dev, copy=True)
        self._physics_error = state["physics_error"].to(dev, copy=True)
        self._generator.set_state(state["generator"])


__all__ = ["WarpHomeostatEnv"]
