"""The fast path: many copies of one compiled task model stepped in one process.

The batched environment steps ``num_envs`` ``MjData`` of the composer task's own
compiled ``MjModel`` with ``mj_step`` and hands the step to the transition the composer
task runs (:func:`~neural_homeostat.homeostasis.transition.homeostatic_step`) over all
slots at once.
Resets go through the composer task itself (a rare event), so initial states are
exactly composer's. A parity test proves that the batch matches composer's ``step``.

What makes this valid: food balls never collide, so the physics does not depend on
where they are, and the walker owns every degree of freedom of the model, so
``qpos[2:]`` and ``qvel`` are the proprioception.
"""

from __future__ import annotations

import copy
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Mapping

import mujoco
import numpy as np
import torch
from dm_control import composer
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from neural_homeostat.composer.tasks.base import PHYSICS_WARNINGS
from neural_homeostat.composer.tasks.config import integrator_name
from neural_homeostat.envs import specs
from neural_homeostat.envs.episodes import count_step, step_limit, step_outcome
from neural_homeostat.homeostasis.actions import ActionGate
from neural_homeostat.homeostasis.bodies import Body
from neural_homeostat.homeostasis.foraging import quat_yaw
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.homeostasis.transition import (PhysicsOut, exteroception,
                                                     homeostatic_step, lattice_respawn)
from neural_homeostat.registry import load

_BADQACC, _BADQVEL, _BADQPOS = PHYSICS_WARNINGS
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""The part of ``MjData`` that determines the next steps (state, controls, forces,
warm start)."""
MJ_INTEGRATORS = {"rk4": mujoco.mjtIntegrator.mjINT_RK4,
                  "euler": mujoco.mjtIntegrator.mjINT_EULER,
                  "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                  "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT}
"""MuJoCo's ``opt.integrator`` of each name of ``PhysicsConfig.integrator``."""


def available_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class BodyState:
    """The internal states of every slot: the task's body over ``(num_envs, ...)``
    arrays. The body (:attr:`definition`) alone knows what the arrays mean."""

    def __init__(self, body: Body, num_envs: int) -> None:
        self.definition = body
        self.num_envs = num_envs
        self.arrays: dict[str, np.ndarray] = body.zeros(num_envs)

    def state(self) -> dict[str, torch.Tensor]:
        return {name: torch.from_numpy(np.array(value))
                for name, value in self.arrays.items()}

    def load_state(self, state: Mapping[str, torch.Tensor]) -> None:
        for name, current in self.arrays.items():
            value = np.asarray(state[name], dtype=np.float64)
            if value.shape != current.shape:
                raise ValueError(f"body state {name!r} has shape {value.shape}, "
                                 f"expected {current.shape}")
        # asarray + copy: np.array(tensor, dtype=...) warns under numpy 2 (torch's
        # __array__ takes no copy keyword).
        self.arrays = {name: np.asarray(state[name], dtype=np.float64).copy()
                       for name in self.arrays}

    def load(self, i: int, row: Mapping[str, np.ndarray]) -> None:
        """Copies one environment's state (``(1, ...)`` arrays) into slot ``i``."""
        for name, value in self.arrays.items():
            value[i] = row[name][0]

    def interoception(self) -> np.ndarray:
        """The internal state of every slot, ``(N, k)`` float64."""
        return self.definition.interoception(self.arrays)

    def set_interoception(self, i: int, x: np.ndarray) -> None:
        """Overwrites slot ``i``'s interoception (for experiments and tests)."""
        self.definition.write_interoception(self.arrays, i, x)

    def add_heat(self, i: int, joules: float) -> None:
        """Adds ``joules`` of heat to slot ``i``'s body (negative removes heat); the
        thermal body only."""
        self.definition.add_heat(self.arrays, i, joules)

    def temperature_celsius(self) -> np.ndarray:
        """Every slot's core temperature, in Celsius; the thermal body only."""
        return self.definition.temperature_celsius(self.arrays)


class BatchedHomeostatEnv(EnvBase):
    """``num_envs`` homeostatic tasks in one process, batch ``[num_envs]``.

    Keys and semantics are those of :class:`ComposerHomeostatEnv`. With
    ``physics_threads > 1`` the slots' ``mj_step`` calls run in that many threads
    (MuJoCo releases the GIL), so one process can use several cores; results do not
    depend on the thread count. Environments that end
    are reset through TorchRL's ``_reset`` mask; the others keep their state.
    Episodes are truncated at ``max_episode_steps`` or at the task's ``time_limit``,
    on the step composer's would end (:mod:`neural_homeostat.envs.episodes`).
    Slot ``i`` draws from its own ``RandomState(slot_seeds[i])``, so a composer env
    seeded with ``slot_seeds[i]`` and given the same actions sees the same episode.
    ``config``, the task's config dataclass, is used as it is (``task_overrides`` on
    top); None takes the task's defaults.

    Actions must have shape ``(num_envs, action_dim)``; values outside [-1, 1] are
    clipped to it before anything reads them (see
    :mod:`neural_homeostat.homeostasis.actions`). ``nonfinite_actions`` picks what an
    action holding NaN or an infinity does: ``"raise"`` (ValueError naming the
    environments) or ``"physics_error"``: each such slot steps as a slot whose physics
    diverged (motors at zero, reward 0, the episode ends, ``physics_error`` set), and a
    warning is logged the first time.

    Every slot steps the task's compiled model, on the integrator of the task's
    ``physics.integrator``, unless :meth:`set_slot_integrators` gives slots others
    (copies of the model that differ in ``opt.integrator`` only; the training recipe's
    carry-over options, ``training.integrators``). Resets, and so initial states, are
    the task's whatever a slot's integrator.
    """

    def __init__(self, task: str, reward: RewardConfig, num_envs: int = 1,
                 seed: int = 0, max_episode_steps: int | None = None,
                 task_overrides: Mapping[str, Any] | None = None,
                 device: torch.device | str = "cpu", physics_threads: int = 1,
                 config: Any = None, nonfinite_actions: str = "raise") -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if physics_threads < 1:
            raise ValueError(f"physics_threads must be >= 1, got {physics_threads}")
        batch = torch.Size([num_envs])
        super().__init__(device=device, batch_size=batch)
        overrides = dict(task_overrides or {})
        overrides.pop("seed", None)
        if config is not None:
            overrides["config"] = config
        # The shared model (and, for the thermal task, its one terrain) comes from
        # ``seed``; each slot's episodes come from its own slot seed.
        self._composer = load(task, reward=reward, seed=seed, **overrides)
        self._task = self._composer.task
        self._gate = ActionGate((num_envs, self._task.action_size), nonfinite_actions)
        if getattr(self._task.config, "terrain_per_episode", False):
            raise ValueError("the batched env shares one terrain across its "
                             "environments: use terrain_per_episode=False or the "
                             "composer backend")
        self._composer.reset()  # compiles the model once
        self._physics = self._composer.physics
        self._model = self._physics.model.ptr
        if self._model.nq != 15 or self._model.nv != 14:
            raise ValueError("the batched env needs a model whose only degrees of "
                             f"freedom are the walker's (nq={self._model.nq})")
        self.num_envs = num_envs
        self.physics_threads = min(int(physics_threads), num_envs)
        self._pool = (ThreadPoolExecutor(self.physics_threads,
                                         thread_name_prefix="mj_step")
                      if self.physics_threads > 1 else None)
        self.reward_config = reward
        self.death_is_terminal = bool(reward.death_is_terminal)
        self.max_episode_steps = max_episode_steps
        cfg = self._task.config
        self._cfg = cfg
        self.step_limit = step_limit(max_episode_steps, cfg.time_limit,
                                     self._model.opt.timestep, cfg.physics.substeps)
        """The control step that truncates an episode: ``max_episode_steps`` or the
        task's ``time_limit``, whichever comes first (None: never)."""
        self._n_motors = self._task.n_motors
        self._n_kinds = len(cfg.food_kinds)
        self._food_kind = self._task.food_kind
        self._points = self._task.lattice
        self._data = [mujoco.MjData(self._model) for _ in range(num_envs)]
        self._task_integrator = integrator_name(cfg.physics.integrator)
        self._models = {self._task_integrator: self._model}
        """The model of each integrator a slot has used, by name."""
        self._slot_models = [self._model] * num_envs
        self._slot_integrators = [self._task_integrator] * num_envs
        # Views into each MjData's own buffers (they never move): no lookups per step.
        self._views = [(d.ctrl, d.qpos, d.qvel, d.warning.number) for d in self._data]
        self._world = self._task.world
        self._body = BodyState(self._task.body, num_envs)
        n_food = len(self._food_kind)
        self._food_xy = np.zeros((num_envs, n_food, 2))
        self._qpos = np.zeros((num_envs, 15))
        self._qvel = np.zeros((num_envs, 14))
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._last_eaten = np.zeros((num_envs, self._n_kinds), dtype=np.int64)
        self._physics_error = np.zeros(num_envs, dtype=bool)
        self._rs: list[np.random.RandomState] = []
        self.slot_seeds: list[int] = []
        self._seed_slots(seed)
        self._respawn = lattice_respawn(self._rs, self._points, cfg.respawn_min_distance)

        self._layout = self._task.observation_layout
        self.obs_dim = self._layout.size
        self.action_dim = self._task.action_size
        self.observation_spec = specs.observation_spec(
            self.obs_dim, self._layout.n_intero, self._n_kinds, batch, device)
        self.action_spec = specs.action_spec(self.action_dim, batch, device)
        self.reward_spec = specs.reward_spec(batch, device)
        self.done_spec = specs.done_spec(batch, device)

    @property
    def nonfinite_actions(self) -> str:
        """What an action holding NaN or an infinity does (see the class docstring)."""
        return self._gate.nonfinite

    def close(self, *, raise_if_closed: bool = True) -> None:
        pool, self._pool = getattr(self, "_pool", None), None
        if pool is not None:
            pool.shutdown(wait=True)
        super().close(raise_if_closed=raise_if_closed)

    # ------------------------------------------------------------------ seeding
    @staticmethod
    def derive_seeds(seed: int, num_envs: int) -> list[int]:
        """Per-slot seeds derived from one seed (independent streams)."""
        seq = np.random.SeedSequence(int(seed))
        return [int(s.generate_state(1)[0]) for s in seq.spawn(num_envs)]

    def _seed_slots(self, seed: int) -> None:
        self.slot_seeds = self.derive_seeds(seed, self.num_envs)
        # In place: the respawn rule holds this list.
        self._rs[:] = [np.random.RandomState(s) for s in self.slot_seeds]

    def seed_slot(self, i: int, seed: int) -> None:
        """Gives slot ``i`` the random state ``RandomState(seed)`` (seed in [0, 2**32)),
        as a composer env seeded with ``seed`` has: the slot's next reset and its
        respawns draw from it."""
        self._rs[i] = np.random.RandomState(int(seed))
        self.slot_seeds[i] = int(seed)

    def _set_seed(self, seed: int | None) -> None:
        self._seed_slots(0 if seed is None else seed)

    @property
    def task(self):
        """The composer task whose model and rules this batch shares."""
        return self._task

    @property
    def composer_env(self) -> composer.Environment:
        """The composer env whose compiled model the slots share and whose reset they
        use (its physics holds the last slot reset, not a live slot: read its specs)."""
        return self._composer

    @property
    def slot_integrators(self) -> list[str]:
        """The integrator each slot steps with (names of ``PhysicsConfig.integrator``,
        lower case)."""
        return list(self._slot_integrators)

    def set_slot_integrators(self, names: str | list[str]) -> None:
        """Steps slot ``i`` with integrator ``names[i]`` from the next step on (one
        name: every slot). The timestep, the substeps and every other field of the
        model stay the task's; the slots' states carry over unchanged.

        Raises:
          ValueError: an unknown integrator, or not one name per slot.
        """
        if isinstance(names, str):
            names = [names] * self.num_envs
        keys = [integrator_name(n) for n in names]
        if len(keys) != self.num_envs:
            raise ValueError(f"set_slot_integrators needs {self.num_envs} names, "
                             f"got {len(keys)}")
        for key in set(keys) - set(self._models):
            model = copy.copy(self._model)
            model.opt.integrator = MJ_INTEGRATORS[key]
            self._models[key] = model
        self._slot_models = [self._models[k] for k in keys]
        self._slot_integrators = keys

    @property
    def body(self) -> BodyState:
        return self._body

    @property
    def data(self) -> list:
        """The ``MjData`` of every slot (read-only use, please)."""
        return self._data

    @property
    def food_xy(self) -> np.ndarray:
        """Ball positions of every slot, ``(num_envs, n_food, 2)`` in metres."""
        return self._food_xy.copy()

    def set_food_xy(self, i: int, food_xy: np.ndarray) -> None:
        """Moves slot ``i``'s balls (on or off the lattice), e.g. for clamping trials."""
        self._food_xy[i] = np.asarray(food_xy, dtype=np.float64).reshape(
            self._food_xy.shape[1:])

    def set_walker_xy(self, i: int, xy: np.ndarray) -> None:
        """Moves slot ``i``'s torso to ``xy`` (metres) keeping the rest of its state."""
        d = self._data[i]
        d.qpos[:2] = xy
        mujoco.mj_forward(self._model, d)
        self._qpos[i] = d.qpos

    def observe(self) -> TensorDict:
        """The current observation of every slot (after edits made between steps)."""
        return self._tensordict(self.observation_arrays())

    def _tensordict(self, arrays: Mapping[str, np.ndarray]) -> TensorDict:
        return TensorDict({k: torch.from_numpy(v) for k, v in arrays.items()},
                          batch_size=self.batch_size, device=self.device)

    # -------------------------------------------------------------------- state
    def env_state(self) -> dict[str, Any]:
        """Every slot's dynamic state: MuJoCo's integration state, the food, the body,
        the counters and the random streams (tensors, numbers and lists only).

        Loaded with :meth:`load_env_state` into an env built with the same arguments,
        the following steps and resets are exactly those this env would have taken.
        (Not ``state_dict``: the env is a ``torch.nn.Module``, whose ``state_dict``
        torchrl's collectors call with their own arguments.)
        """
        size = mujoco.mj_stateSize(self._model, _STATE_SPEC)
        physics = np.empty((self.num_envs, size))
        for i, d in enumerate(self._data):
            mujoco.mj_getState(self._model, d, physics[i], _STATE_SPEC)
        random = []
        for rs in self._rs:
            _, keys, pos, has_gauss, gauss = rs.get_state(legacy=True)
            random.append([torch.from_numpy(keys.astype(np.int64)), int(pos),
                           int(has_gauss), float(gauss)])
        return {"physics": torch.from_numpy(physics),
                "food_xy": torch.from_numpy(self._food_xy.copy()),
                "steps": torch.from_numpy(self._steps.copy()),
                "last_eaten": torch.from_numpy(self._last_eaten.copy()),
                "physics_error": torch.from_numpy(self._physics_error.copy()),
                "body": self._body.state(), "random": random,
                "slot_seeds": list(self.slot_seeds)}

    def load_env_state(self, state: Mapping[str, Any]) -> None:
        """Restores what :meth:`env_state` saved.

        Raises:
          ValueError: the state is of an env with another number of slots or model.
        """
        physics = np.asarray(state["physics"], dtype=np.float64)
        size = mujoco.mj_stateSize(self._model, _STATE_SPEC)
        if physics.shape != (self.num_envs, size):
            raise ValueError(f"env state of shape {physics.shape} does not fit this env "
                             f"({self.num_envs} slots, physics state size {size})")
        self._body.load_state(state["body"])
        for i, d in enumerate(self._data):
            mujoco.mj_setState(self._model, d, physics[i], _STATE_SPEC)
            self._qpos[i] = d.qpos
            self._qvel[i] = d.qvel
        self._food_xy = np.asarray(state["food_xy"], dtype=np.float64).copy()
        self._steps = np.asarray(state["steps"], dtype=np.int64).copy()
        self._last_eaten = np.asarray(state["last_eaten"], dtype=np.int64).copy()
        self._physics_error = np.asarray(state["physics_error"], dtype=bool).copy()
        self.slot_seeds = [int(s) for s in state["slot_seeds"]]
        for rs, (keys, pos, has_gauss, gauss) in zip(self._rs, state["random"]):
            rs.set_state(("MT19937", np.asarray(keys).astype(np.uint32), int(pos),
                          int(has_gauss), float(gauss)))

    # ------------------------------------------------------------------- resets
    def _reset_slot(self, i: int) -> None:
        # Composer's reset, drawing from this slot's random stream: the env's own
        # RandomState (the one its hooks are handed) takes the slot's state and gives
        # it back after the draws, so the slot's stream runs on as if composer had
        # drawn from it directly.
        stream = self._composer.random_state
        stream.set_state(self._rs[i].get_state())
        self._composer.reset()
        self._rs[i].set_state(stream.get_state())
        mujoco.mj_copyData(self._data[i], self._model, self._physics.data.ptr)
        self._body.load(i, self._task.body_state)
        self._food_xy[i] = self._task.food_xy
        self._steps[i] = 0
        self._last_eaten[i] = 0
        self._physics_error[i] = False
        self._qpos[i] = self._data[i].qpos
        self._qvel[i] = self._data[i].qvel

    def reset_slots(self, mask: np.ndarray | None = None) -> None:
        """Resets the slots where ``mask`` is True (every slot for None)."""
        indices = range(self.num_envs) if mask is None else np.flatnonzero(mask)
        for i in indices:
            self._reset_slot(int(i))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        if tensordict is not None and "_reset" in tensordict.keys():
            self.reset_slots(tensordict["_reset"].reshape(self.num_envs).cpu().numpy())
        else:
            self.reset_slots()
        out = self.observation_arrays()
        for key in ("done", "terminated", "truncated"):
            out[key] = np.zeros((self.num_envs, 1), dtype=bool)
        return self._tensordict(out)

    # -------------------------------------------------------------------- steps
    def observation_arrays(self) -> dict[str, np.ndarray]:
        """The observation keys of every slot as numpy arrays (fresh, owned by the
        caller): ``observation``, ``interoception`` (float32), ``eaten``,
        ``physics_error`` and ``step_count``."""
        return self._observation(self._body.interoception())

    def _observation(self, intero: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`observation_arrays` given the body's current interoception."""
        qpos, qvel = self._qpos, self._qvel
        extero = exteroception(self._world, qpos[:, :2], quat_yaw(qpos[:, 3:7]),
                               self._food_xy)
        obs = self._layout.flatten((qpos[:, 2:], qvel), extero, intero)
        return {
            specs.OBSERVATION: obs,
            specs.INTEROCEPTION: intero.astype(np.float32),
            specs.EATEN: self._last_eaten.copy(),
            specs.PHYSICS_ERROR: self._physics_error[:, None].copy(),
            specs.STEP_COUNT: self._steps[:, None].copy(),
        }

    def _step_slots(self, lo: int, hi: int, motors: np.ndarray,
                    diverged: np.ndarray) -> None:
        """Steps slots ``lo..hi-1`` (``mj_step`` releases the GIL, so chunks can run in
        threads: every slot owns its ``MjData`` and its rows of the arrays)."""
        models, substeps = self._slot_models, self._cfg.physics.substeps
        for i in range(lo, hi):
            d, (ctrl, qpos, qvel, warnings) = self._data[i], self._views[i]
            ctrl[:] = motors[i]
            mujoco.mj_step(models[i], d, substeps)
            self._qpos[i] = qpos
            self._qvel[i] = qvel
            if warnings[_BADQACC] or warnings[_BADQVEL] or warnings[_BADQPOS]:
                diverged[i] = True

    def _step_physics(self, action: np.ndarray) -> np.ndarray:
        """Steps every slot's physics; returns the mask of diverged slots."""
        diverged = np.zeros(self.num_envs, dtype=bool)
        motors = action[:, :self._n_motors]
        if self._pool is None:
            self._step_slots(0, self.num_envs, motors, diverged)
        else:
            # The first chunk runs in this thread while the pool runs the others.
            bounds = np.linspace(0, self.num_envs, self.physics_threads + 1).astype(int)
            futures = [self._pool.submit(self._step_slots, lo, hi, motors, diverged)
                       for lo, hi in zip(bounds[1:-1], bounds[2:]) if hi > lo]
            self._step_slots(bounds[0], bounds[1], motors, diverged)
            for f in futures:
                f.result()
        diverged |= ~(np.isfinite(self._qpos).all(1) & np.isfinite(self._qvel).all(1))
        return diverged

    def step_arrays(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """One control step of every slot, without TensorDicts (the fast collector's
        path; :meth:`_step` wraps it).

        Args:
          action: ``(num_envs, action_dim)`` in the env's [-1, 1] space (clipped to
            it; NaN or infinite values per ``nonfinite_actions``).

        Returns:
          The keys of :meth:`observation_arrays` after the step, plus ``reward``
          (float32) and ``done``, ``terminated``, ``truncated``, each ``(num_envs, 1)``.
          Slots that are done are not reset: call :meth:`reset_slots`.

        Raises:
          ValueError: the action's shape is not ``(num_envs, action_dim)``, or (with
            ``nonfinite_actions="raise"``) it holds NaN or infinite values.
        """
        action, bad = self._gate(np.asarray(action, dtype=np.float64))
        diverged = self._step_physics(action) | bad
        physics = PhysicsOut(walker_xy=self._qpos[:, :2], quat=self._qpos[:, 3:7],
                             diverged=diverged)
        step = homeostatic_step(self._world, self._body.definition, self._body.arrays,
                                self._food_xy, physics, action, self.reward_config,
                                self._respawn)
        # The env is an nn.Module, whose attribute assignment is slow: the per-step
        # arrays are updated in place.
        self._body.arrays = step.state
        if step.food_xy is not self._food_xy:
            self._food_xy[...] = step.food_xy
        count_step(self._steps, self._last_eaten, self._physics_error, step.eaten,
                   diverged)
        out = self._observation(step.interoception)
        out.update(step_outcome(step.reward, step.died, self._steps, self.step_limit,
                                self.death_is_terminal))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict["action"].detach().cpu().numpy()
        return self._tensordict(self.step_arrays(action))
