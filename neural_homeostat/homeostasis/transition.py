"""One homeostatic transition, for N environments at once (SPEC 2's step order).

Given the physics of a control step (where the torso ended up, its orientation, and
whether the simulation diverged), :func:`homeostatic_step` computes what follows it:
meals, the body's internal dynamics, respawn, viability, reward and termination;
:func:`exteroception` is what the walker then senses of the food.
The composer task calls it with ``N = 1``, the batched env with its ``N`` slots; it
runs on numpy arrays or torch tensors (float64) alike.

Order inside one control step: remember ``x_t``; physics (the caller's); meals (a ball
is eaten when the torso is strictly closer than ``eat_radius``; none on a diverged
step); the body's dynamics (decay, meals, heat); respawn of the eaten balls; the
death check on ``x_{t+1}``; the reward (0 on a diverged step, which also ends the
episode).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable, Mapping, NamedTuple, Optional

import numpy as np

from neural_homeostat.homeostasis import foraging
from neural_homeostat.homeostasis.bodies import Body, State
from neural_homeostat.homeostasis.rewards import RewardConfig, total_reward
from neural_homeostat.homeostasis.xp import array_namespace, constant

Respawn = Callable[[Any, Any, Any], Any]
"""``respawn(food_xy, eaten, walker_xy) -> food_xy``: moves the eaten balls
``(N, n_food)`` to fresh places (see :func:`lattice_respawn`)."""


@dataclasses.dataclass(frozen=True)
class World:
    """The food of a foraging world, as the transition sees it.

    Attributes:
      food_kind: kind index of each ball slot, ``(n_food,)``.
      n_kinds: number of food kinds (the body's meals come per kind).
      eat_radius: a ball is eaten when the torso's xy is strictly closer, in metres.
      n_motors: the action's first ``n_motors`` entries are the walker's motors (the
        control cost's ``u``); any others are the body's own (the thermal u_ev).
      sensor_bins: angular bins of the food sensor, per kind.
      sensor_range: range of the food sensor, in metres.
    """

    food_kind: np.ndarray
    n_kinds: int
    eat_radius: float
    n_motors: int
    sensor_bins: int
    sensor_range: float

    @functools.cached_property
    def kind_onehot(self) -> np.ndarray:
        """``(n_food, n_kinds)``: True where ball slot i is of kind k."""
        return np.asarray(self.food_kind)[:, None] == np.arange(self.n_kinds)[None, :]


class PhysicsOut(NamedTuple):
    """What the transition needs of a control step's physics, for N environments."""

    walker_xy: Any
    """Torso position after the step, ``(N, 2)`` in metres."""
    quat: Any
    """Torso orientation ``(w, x, y, z)`` after the step, ``(N, 4)``."""
    diverged: Any
    """True where the physics diverged (non-finite state or a MuJoCo warning), ``(N,)``."""


class Step(NamedTuple):
    """The outcome of one transition of N environments."""

    state: State
    """The body's state after the step."""
    food_xy: Any
    """Ball positions after respawn, ``(N, n_food, 2)`` in metres."""
    interoception: Any
    """``x_{t+1}``, the value that decided death, ``(N, k)`` float64."""
    eaten: Any
    """Balls eaten per kind this step, ``(N, n_kinds)`` int64."""
    died: Any
    """The episode ends: ``x_{t+1}`` left the viable range or the physics diverged."""
    reward: Any
    """``r_homeo + r_cost`` (0 where the physics diverged), ``(N,)`` float64."""


def exteroception(world: World, walker_xy: Any, yaw: Any, food_xy: Any) -> Any:
    """What the walker senses of the food: the range sensor, ``(N, n_kinds * bins)``
    float32, from torso positions ``(N, 2)``, headings ``(N,)`` in radians and ball
    positions ``(N, n_food, 2)`` (see :func:`foraging.range_sensor`)."""
    return foraging.range_sensor(walker_xy, yaw, food_xy, world.food_kind,
                                 world.n_kinds, world.sensor_bins, world.sensor_range)


def homeostatic_step(world: World, body: Body, state: Mapping[str, Any], food_xy: Any,
                     physics: PhysicsOut, action: Any, reward: RewardConfig,
                     respawn: Optional[Respawn] = None) -> Step:
    """One control step of N environments after their physics.

    Args:
      world: the food layout and the eating rule.
      body: the internal state's definition; ``state`` is its state before the step.
      food_xy: ball positions before the step, ``(N, n_food, 2)``.
      physics: the physics of the step.
      action: the action applied, ``(N, action_dim)`` in [-1, 1], float64.
      reward: the reward definition.
      respawn: moves the eaten balls (it may do so in place); None leaves them.
    """
    xp = array_namespace(food_xy, action)
    x_prev = body.interoception(state)
    eaten = foraging.eaten_mask(physics.walker_xy, food_xy, world.eat_radius)
    eaten &= ~physics.diverged[:, None]  # eaten_mask's own array
    onehot = constant(xp, world.kind_onehot, like=food_xy)
    per_kind = (eaten[:, :, None] & onehot[None]).sum(axis=1)
    new_state = body.step(state, action, per_kind)
    if respawn is not None:
        food_xy = respawn(food_xy, eaten, physics.walker_xy)
    x_next = body.interoception(new_state)
    died = ~body.viable(x_next) | physics.diverged
    r = total_reward(reward, x_prev, x_next, per_kind, died, physics.quat,
                     action[:, :world.n_motors])
    r = xp.where(physics.diverged, 0.0, r)
    return Step(new_state, food_xy, x_next, per_kind, died, r)


def lattice_respawn(random_states, points: np.ndarray, min_distance: float) -> Respawn:
    """The SPEC's respawn: every eaten ball moves to a fresh lattice point, drawn
    from its environment's own random state (``random_states[i]``), environments in
    order and balls in slot order (numpy arrays, ``food_xy`` changed in place; see
    :func:`foraging.respawn`)."""

    def respawn(food_xy: np.ndarray, eaten: np.ndarray, walker_xy: np.ndarray
                ) -> np.ndarray:
        for i in np.flatnonzero(eaten.any(axis=1)):
            food_xy[i] = foraging.respawn(random_states[i], points, food_xy[i],
                                          eaten[i], walker_xy[i], min_distance)
        return food_xy

    return respawn


__all__ = ["PhysicsOut", "Respawn", "Step", "World", "exteroception",
           "homeostatic_step", "lattice_respawn"]
