"""A homeostatic foraging task: food on a lattice, an internal state, and its reward.

Subclasses say what the internal state is (two nutrients for TRP; a nutrient and the
core temperature for the thermal task) and how it evolves; this class places things,
eats, respawns, keeps SPEC's step order and alone decides reward and termination.

Order inside one control step (SPEC 2): remember x_t; physics; body-state update
(decay, heat); eating; death check; reward.
"""

from __future__ import annotations

import abc
import collections

import mujoco
import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable

from neural_homeostat.composer.props.food import FoodBall
from neural_homeostat.composer.walkers.low_gear_ant import LowGearAnt
from neural_homeostat.homeostasis import foraging
from neural_homeostat.homeostasis.drive import is_viable
from neural_homeostat.homeostasis.rewards import RewardConfig, total_reward

PHYSICS_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC,
                                           mujoco.mjtWarning.mjWARN_BADQVEL,
                                           mujoco.mjtWarning.mjWARN_BADQPOS))
"""MuJoCo warnings that mean the physics diverged (dm_control raises on them)."""

TERMINATION_VIABILITY = "viability"
"""Termination cause: an interoceptive variable left the viable range."""
TERMINATION_PHYSICS = "physics"
"""Termination cause: the physics diverged (non-finite state or a MuJoCo warning)."""


class HomeostaticForagingTask(composer.Task, metaclass=abc.ABCMeta):
    """Base of the TRP and thermal tasks.

    Observations (enabled by default): ``walker/proprioception`` (27),
    ``exteroception`` (n_kinds * n_bins), ``interoception`` (k), and
    ``observation``, their concatenation in that order (69 for TRP, 49 thermal).
    """

    def __init__(self, config, reward: RewardConfig, arena: composer.Arena,
                 walker: LowGearAnt | None = None) -> None:
        self._config = config
        self._reward_config = reward
        self._arena = arena
        self._walker = walker if walker is not None else LowGearAnt()
        self._arena.add_free_entity(self._walker)
        self._points = foraging.lattice_points(config.lattice_extent,
                                               config.lattice_spacing)
        foraging.check_capacity(sum(config.food_counts), len(self._points),
                                config.lattice_spacing, config.respawn_min_distance)
        free = getattr(arena, "free_half_size", config.wall_distance)
        if config.lattice_extent > free:
            raise ValueError(
                f"lattice_extent ({config.lattice_extent} m) puts food outside the "
                f"free area inside the walls (+-{free} m)")
        self._food: list[FoodBall] = []
        kinds = []
        for k, (kind, count) in enumerate(zip(config.food_kinds, config.food_counts)):
            for i in range(count):
                ball = FoodBall(kind=kind, kind_index=k, name=f"{kind}_{i}")
                self._arena.attach(ball)
                self._food.append(ball)
                kinds.append(k)
        self._food_kind = np.asarray(kinds, dtype=np.int64)
        self._n_kinds = len(config.food_kinds)
        self._food_xy = np.zeros((len(self._food), 2))

        phys = config.physics
        self._arena.mjcf_model.option.set_attributes(
            integrator=phys.integrator, cone=phys.cone,
            noslip_iterations=phys.noslip_iterations)
        self.set_timesteps(control_timestep=phys.timestep * phys.substeps,
                           physics_timestep=phys.timestep)

        self._walker.observables.proprioception.enabled = True
        self._task_observables = collections.OrderedDict(
            exteroception=observable.Generic(self._exteroception),
            interoception=observable.Generic(lambda physics: self.interoception.copy()),
            observation=observable.Generic(self.flat_observation),
        )
        for obs in self._task_observables.values():
            obs.enabled = True

        self._x_prev = np.zeros(len(config.interoception_names))
        self._reward = 0.0
        self._died = False
        self.termination_cause: str | None = None
        self.last_eaten = np.zeros(self._n_kinds, dtype=np.int64)
        self.eaten_total = np.zeros(self._n_kinds, dtype=np.int64)
        self._last_action = np.zeros(self.action_size)

    # ------------------------------------------------------------------ structure
    @property
    def root_entity(self) -> composer.Arena:
        return self._arena

    @property
    def walker(self) -> LowGearAnt:
        return self._walker

    @property
    def arena(self) -> composer.Arena:
        return self._arena

    @property
    def config(self):
        return self._config

    @property
    def reward_config(self) -> RewardConfig:
        return self._reward_config

    @property
    def task_observables(self):
        return self._task_observables

    @property
    def food(self) -> list[FoodBall]:
        return list(self._food)

    @property
    def food_kind(self) -> np.ndarray:
        """Kind index of each food slot, ``(n_food,)``."""
        return self._food_kind.copy()

    @property
    def food_xy(self) -> np.ndarray:
        """Current ball positions, ``(n_food, 2)`` in metres."""
        return self._food_xy.copy()

    @property
    def lattice(self) -> np.ndarray:
        """The lattice food is drawn from, ``(n_points, 2)``."""
        return self._points.copy()

    @property
    def n_motors(self) -> int:
        return len(self._walker.actuators)

    @property
    def action_size(self) -> int:
        """Length of the action vector (motors, then any task-specific actions)."""
        return self.n_motors

    # ----------------------------------------------------------- body-state hooks
    @property
    @abc.abstractmethod
    def interoception(self) -> np.ndarray:
        """The current internal state ``x``, normalised so that viability is |x| <= 1."""

    @abc.abstractmethod
    def _initialize_body(self, physics, random_state: np.random.RandomState) -> None:
        """Draws the internal state at the start of an episode."""

    @abc.abstractmethod
    def _update_body(self, physics, action: np.ndarray, eaten: np.ndarray) -> None:
        """Advances the internal state by one control step given the meals eaten."""

    def _body_state_before_meal(self, physics, action: np.ndarray) -> None:
        """Hook for dynamics that run between physics and eating (none by default)."""

    # --------------------------------------------------------------- observables
    def torso_xy(self, physics) -> np.ndarray:
        return np.array(physics.bind(self._walker.root_body).xpos[:2])

    def torso_yaw(self, physics) -> float:
        return float(foraging.heading(physics.bind(self._walker.root_body).xmat))

    def _exteroception(self, physics) -> np.ndarray:
        body = physics.bind(self._walker.root_body)
        return foraging.range_sensor(
            body.xpos[None, :2], foraging.heading(body.xmat)[None],
            self._food_xy[None], self._food_kind, self._n_kinds,
            self._config.sensor_bins, self._config.sensor_range)[0]

    def flat_observation(self, physics) -> np.ndarray:
        """Proprioception, exteroception, interoception, as one float32 vector."""
        proprio = self._walker.observables.proprioception(physics)
        return np.concatenate([proprio, self._exteroception(physics),
                               self.interoception]).astype(np.float32)

    # ------------------------------------------------------------------ episodes
    def initialize_episode_mjcf(self, random_state) -> None:
        self._arena.regenerate(random_state)

    def initialize_episode(self, physics, random_state) -> None:
        cfg = self._config
        qpos = self._walker.initial_qpos()
        qpos[2] += self._arena.ground_height(qpos[:2])
        qpos += random_state.uniform(-cfg.reset_qpos_noise, cfg.reset_qpos_noise,
                                     size=qpos.shape)
        qvel = cfg.reset_qvel_noise * random_state.standard_normal(14)
        physics.bind(self._walker.root_joint).qpos = qpos[:7]
        physics.bind(self._walker.observable_joints).qpos = qpos[7:]
        physics.bind(self._walker.root_joint).qvel = qvel[:6]
        physics.bind(self._walker.observable_joints).qvel = qvel[6:]
        self._initialize_body(physics, random_state)
        walker_xy = qpos[:2]
        idx = foraging.place_all(random_state, self._points, len(self._food), walker_xy,
                                 cfg.respawn_min_distance)
        self.set_food_positions(physics, self._points[idx])
        self._reward = 0.0
        self._died = False
        self.termination_cause = None
        self.last_eaten[:] = 0
        self.eaten_total[:] = 0
        self._last_action = np.zeros(self.action_size)

    def set_food_positions(self, physics, food_xy: np.ndarray) -> None:
        """Moves the balls to ``food_xy`` (``(n_food, 2)``, metres), on or off lattice."""
        food_xy = np.asarray(food_xy, dtype=np.float64).reshape(len(self._food), 2)
        self._food_xy = food_xy.copy()
        for ball, xy in zip(self._food, food_xy):
            ball.set_position(physics, xy, self._arena.ground_height(xy))

    # --------------------------------------------------------------------- steps
    def action_spec(self, physics):
        return self._walker.action_spec

    def before_step(self, physics, action, random_state) -> None:
        del random_state
        action = np.asarray(action, dtype=np.float64)
        self._last_action = action.copy()
        self._x_prev = self.interoception.copy()
        self._walker.apply_action(physics, action[:self.n_motors], None)

    def after_step(self, physics, random_state) -> None:
        if self._physics_diverged(physics):
            self._died = True
            self.termination_cause = TERMINATION_PHYSICS
            self._reward = 0.0
            self.last_eaten[:] = 0
            return
        self._body_state_before_meal(physics, self._last_action)
        walker_xy = self.torso_xy(physics)
        eaten = foraging.eaten_mask(walker_xy, self._food_xy, self._config.eat_radius)
        per_kind = np.bincount(self._food_kind[eaten], minlength=self._n_kinds)
        self._update_body(physics, self._last_action, per_kind)
        if eaten.any():
            self.set_food_positions(physics, foraging.respawn(
                random_state, self._points, self._food_xy, eaten, walker_xy,
                self._config.respawn_min_distance))
        self.last_eaten = per_kind
        self.eaten_total += per_kind
        x_next = self.interoception
        self._died = not bool(is_viable(x_next, self._config.viability_bound))
        if self._died:
            self.termination_cause = TERMINATION_VIABILITY
        quat = physics.bind(self._walker.root_body).xquat
        self._reward = float(total_reward(
            self._reward_config, self._x_prev, x_next, per_kind, self._died, quat,
            self._last_action[:self.n_motors]))

    def _physics_diverged(self, physics) -> bool:
        data = physics.data
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            return True
        return any(data.warning[w].number > 0 for w in PHYSICS_WARNINGS)

    def get_reward(self, physics) -> float:
        return self._reward

    def should_terminate_episode(self, physics) -> bool:
        return self._died

    def get_discount(self, physics) -> float:
        return 0.0 if self._died else 1.0
