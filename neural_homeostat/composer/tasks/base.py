"""A homeostatic foraging task: food on a lattice, an internal state, and its reward.

Subclasses pick the arena and the body (two nutrients for TRP; a nutrient and the
core temperature for the thermal task, from :mod:`neural_homeostat.homeostasis.bodies`);
this class places things at reset, applies the action, and after the physics hands the
step to :func:`~neural_homeostat.homeostasis.transition.homeostatic_step` with one
environment (``N = 1``): the batched env runs the same function over its slots, so
meals, the body, respawn, viability, reward and termination are written once.
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable

from neural_homeostat.composer.props.food import FoodBall
from neural_homeostat.composer.tasks.config import INTEGRATORS, integrator_name
from neural_homeostat.composer.walkers.low_gear_ant import LowGearAnt
from neural_homeostat.homeostasis import foraging
from neural_homeostat.homeostasis.actions import ActionGate
from neural_homeostat.homeostasis.bodies import Body
from neural_homeostat.homeostasis.observation import ObservationLayout
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.homeostasis.transition import (PhysicsOut, World, exteroception,
                                                     homeostatic_step, lattice_respawn)

PHYSICS_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC,
                                           mujoco.mjtWarning.mjWARN_BADQVEL,
                                           mujoco.mjtWarning.mjWARN_BADQPOS))
"""MuJoCo warnings that mean the physics diverged (dm_control raises on them)."""

TERMINATION_VIABILITY = "viability"
"""Termination cause: an interoceptive variable left the viable range."""
TERMINATION_PHYSICS = "physics"
"""Termination cause: the physics diverged (non-finite state or a MuJoCo warning), or
the action was not finite (in the ``"physics_error"`` mode of ``nonfinite_actions``)."""


class HomeostaticForagingTask(composer.Task):
    """Base of the TRP and thermal tasks: ``config``, ``reward``, the arena and the
    body define a task.

    Observations (enabled by default): ``walker/proprioception`` (27),
    ``exteroception`` (n_kinds * n_bins), ``interoception`` (k), and
    ``observation``, their concatenation in that order (69 for TRP, 49 thermal).

    Actions (:meth:`before_step`) must have the shape of :meth:`action_spec`; values
    outside [-1, 1] are clipped to it before anything reads them. An action holding NaN
    or an infinity raises ValueError, or, with ``nonfinite_actions = "physics_error"``,
    the step is a physics error (motors at zero, reward 0, the episode ends).
    """

    def __init__(self, config, reward: RewardConfig, arena: composer.Arena, body: Body,
                 walker: LowGearAnt | None = None) -> None:
        self._config = config
        self._body = body
        self._state = body.zeros(1)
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
            integrator=INTEGRATORS[integrator_name(phys.integrator)], cone=phys.cone,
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

        self._world = World(food_kind=self._food_kind, n_kinds=self._n_kinds,
                            eat_radius=config.eat_radius, n_motors=self.n_motors,
                            sensor_bins=config.sensor_bins,
                            sensor_range=config.sensor_range)
        self._layout = ObservationLayout.of(config)
        self._reward = 0.0
        self._died = False
        self.termination_cause: str | None = None
        self.last_eaten = np.zeros(self._n_kinds, dtype=np.int64)
        self.eaten_total = np.zeros(self._n_kinds, dtype=np.int64)
        self._last_action = np.zeros(self.action_size)
        self._action_error = False
        self._gate = ActionGate((self.action_size,))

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

    @property
    def nonfinite_actions(self) -> str:
        """What a step does with an action holding NaN or an infinity: ``"raise"``
        (ValueError, the default) or ``"physics_error"`` (the step ends the episode as a
        diverged physics step does; see :mod:`neural_homeostat.homeostasis.actions`)."""
        return self._gate.nonfinite

    @nonfinite_actions.setter
    def nonfinite_actions(self, mode: str) -> None:
        self._gate.nonfinite = mode

    # --------------------------------------------------------------- body state
    @property
    def body(self) -> Body:
        """The definition of the internal state (its dynamics, sensing, viability)."""
        return self._body

    @property
    def body_state(self) -> dict[str, np.ndarray]:
        """The body's state, each array ``(1, ...)`` (see :attr:`body`)."""
        return self._state

    @property
    def observation_layout(self) -> ObservationLayout:
        """Sizes and order of the flat ``observation``."""
        return self._layout

    @property
    def world(self) -> World:
        """The food layout and the eating rule, as the transition sees them."""
        return self._world

    @property
    def interoception(self) -> np.ndarray:
        """The current internal state ``x``, normalised so that viability is |x| <= 1."""
        return self._body.interoception(self._state)[0]

    def set_interoception(self, x: np.ndarray) -> None:
        """Overwrites the interoception (for experiments and tests)."""
        x = np.asarray(x, dtype=np.float64).reshape(self._body.n_interoception)
        self._body.write_interoception(self._state, 0, x)

    # --------------------------------------------------------------- observables
    def torso_xy(self, physics) -> np.ndarray:
        return np.array(physics.bind(self._walker.root_body).xpos[:2])

    def _exteroception(self, physics) -> np.ndarray:
        body = physics.bind(self._walker.root_body)
        return exteroception(self._world, body.xpos[None, :2],
                             foraging.heading(body.xmat)[None], self._food_xy[None])[0]

    def flat_observation(self, physics) -> np.ndarray:
        """Proprioception, exteroception, interoception, as one float32 vector (see
        :attr:`observation_layout`)."""
        proprio = self._walker.observables.proprioception(physics)
        return self._layout.flatten(proprio, self._exteroception(physics),
                                    self.interoception)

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
        self._state = self._body.initial(random_state)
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
        self._action_error = False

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
        action, bad = self._gate(np.asarray(action, dtype=np.float64))
        self._action_error = bool(bad)
        self._last_action = action
        self._walker.apply_action(physics, action[:self.n_motors], None)

    def after_step(self, physics, random_state) -> None:
        diverged = self._action_error or self._physics_diverged(physics)
        root = physics.bind(self._walker.root_body)
        out = PhysicsOut(walker_xy=np.array(root.xpos[None, :2]),
                         quat=np.array(root.xquat[None]), diverged=np.array([diverged]))
        step = homeostatic_step(
            self._world, self._body, self._state, self._food_xy[None].copy(), out,
            self._last_action[None], self._reward_config,
            lattice_respawn([random_state], self._points,
                            self._config.respawn_min_distance))
        self._state = step.state
        per_kind = step.eaten[0]
        if per_kind.any():
            self.set_food_positions(physics, step.food_xy[0])
        self.last_eaten = per_kind
        self.eaten_total += per_kind
        self._died = bool(step.died[0])
        if self._died:
            self.termination_cause = (TERMINATION_PHYSICS if diverged
                                      else TERMINATION_VIABILITY)
        self._reward = float(step.reward[0])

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
