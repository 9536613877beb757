"""Bodies: what an agent's internal state is, how it is sensed, evolves and dies.

A body is a definition (its parameters) with no state of its own. Its state is a dict
of arrays whose leading axis is the environment, ``(N, ...)``, float64: numpy arrays
or torch tensors, so one batch of environments, or one composer task (``N = 1``), is
advanced by the same lines. A body declares

- ``state_names``: the arrays of its state (the batched env saves them for a resume);
- ``interoception_names``: the variables it senses, normalised so that it lives while
  every one lies in ``[-viability_bound, viability_bound]``;
- :meth:`Body.initial`: the draws of a fresh episode, from the episode's random state;
- :meth:`Body.step`: one control step given the action and the meals eaten per kind;
- :meth:`Body.write_interoception`: its inverse of :meth:`Body.interoception`.

Two bodies cover the paper's tasks: :class:`NutrientBody` (one nutrient per food
kind: TRP, and any number of kinds) and :class:`ThermalBody` (one nutrient and the
core temperature).
"""

from __future__ import annotations

import abc
from typing import Any, Mapping

import numpy as np

from neural_homeostat.homeostasis.constants import CELSIUS_TO_KELVIN
from neural_homeostat.homeostasis.drive import is_viable
from neural_homeostat.homeostasis.nutrients import NutrientModel
from neural_homeostat.homeostasis.thermal import HeatModel
from neural_homeostat.homeostasis.xp import array_namespace

State = dict[str, Any]
"""A body's state: name -> ``(N, ...)`` float64 array (numpy or torch)."""


class Body(abc.ABC):
    """The internal state's definition; see the module docstring."""

    state_names: tuple[str, ...] = ()
    interoception_names: tuple[str, ...] = ()

    def __init__(self, viability_bound: float = 1.0) -> None:
        if not viability_bound > 0:
            raise ValueError(f"viability_bound must be > 0, got {viability_bound}")
        self.viability_bound = float(viability_bound)

    @property
    def n_interoception(self) -> int:
        return len(self.interoception_names)

    @abc.abstractmethod
    def zeros(self, n: int) -> State:
        """A numpy state of ``n`` environments, every array zero."""

    @abc.abstractmethod
    def initial(self, random_state: np.random.RandomState) -> State:
        """One environment's state at the start of an episode, ``(1, ...)`` arrays,
        drawn from the episode's random state."""

    n_initial_draws: int = 0
    """Uniform draws :meth:`initial_from_uniform` needs per environment."""

    def initial_from_uniform(self, uniform: Any) -> State:
        """A fresh episode's state of N environments from ``uniform``, ``(N,
        n_initial_draws)`` values in [0, 1) (numpy or torch): the distributions of
        :meth:`initial`, from another source of randomness (the GPU backend's
        generator). Bodies that do not support it raise NotImplementedError."""
        raise NotImplementedError(f"{type(self).__name__} draws its initial state "
                                  "from a numpy RandomState only")

    @abc.abstractmethod
    def interoception(self, state: Mapping[str, Any]) -> Any:
        """What the body senses of itself, ``(N, k)`` float64."""

    @abc.abstractmethod
    def step(self, state: Mapping[str, Any], action: Any, eaten: Any) -> State:
        """One control step: a new state from the action ``(N, action_dim)`` in
        [-1, 1] and the balls eaten per food kind ``(N, n_kinds)``."""

    @abc.abstractmethod
    def write_interoception(self, state: State, index: Any, x: Any) -> None:
        """Sets environment(s) ``index`` of ``state`` (in place, numpy) so that its
        interoception reads ``x``."""

    def viable(self, x: Any) -> Any:
        """True where every interoceptive variable of ``x`` ``(N, k)`` is in range."""
        return is_viable(x, self.viability_bound)


class NutrientBody(Body):
    """One nutrient per food kind, eq. 5: each decays every control step and gains
    ``food_gain`` per ball of its own kind eaten (TRP: ``kinds = ("blue", "red")``).

    State: ``x``, ``(N, n_kinds)``; the interoception is ``x`` itself.
    """

    state_names = ("x",)

    def __init__(self, nutrients: NutrientModel, kinds: tuple[str, ...],
                 viability_bound: float = 1.0) -> None:
        super().__init__(viability_bound)
        self.nutrients = nutrients
        self.interoception_names = tuple(kinds)

    def zeros(self, n: int) -> State:
        return {"x": np.zeros((n, self.n_interoception))}

    def initial(self, random_state: np.random.RandomState) -> State:
        return {"x": self.nutrients.initial(random_state, (self.n_interoception,))[None]}

    @property
    def n_initial_draws(self) -> int:  # type: ignore[override]
        return self.n_interoception

    def initial_from_uniform(self, uniform: Any) -> State:
        low, high = self.nutrients.init_low, self.nutrients.init_high
        return {"x": low + (high - low) * uniform}

    def interoception(self, state: Mapping[str, Any]) -> Any:
        return state["x"]

    def step(self, state: Mapping[str, Any], action: Any, eaten: Any) -> State:
        del action
        return {"x": self.nutrients.step(state["x"], eaten)}

    def write_interoception(self, state: State, index: Any, x: Any) -> None:
        state["x"][index] = x


CLIMATES = ("cloudy", "sunny")
"""The weather of a thermal episode; it sets the solar flux Q_sun."""


class ThermalBody(Body):
    """One nutrient (eq. 5) and the core temperature (eq. 6).

    State: ``nutrient``, ``tau_k`` (core temperature, in kelvin) and ``q_sun`` (this
    episode's solar flux, in W / m^2), each ``(N,)``. Interoception: ``(nutrient,
    normalised temperature)``; ``heat.low_celsius`` and ``high_celsius`` map to -1, 1.
    Each control step the nutrient decays and gains per ball eaten; the core temperature
    is advanced by the heat model over ``dt`` seconds (``substeps`` RK4 steps) with the
    step's action held, clipped to [-1, 1] as the motors clip it: the first
    ``n_motors`` entries heat the body, the next one is the evaporative action u_ev.

    Args:
      climate: "random" (sunny with ``heat.sunny_probability``, drawn per episode),
        "cloudy" or "sunny".
    """

    state_names = ("nutrient", "tau_k", "q_sun")
    interoception_names = ("nutrient", "temperature")

    def __init__(self, nutrients: NutrientModel, heat: HeatModel, n_motors: int,
                 dt: float, substeps: int = 1, climate: str = "random",
                 viability_bound: float = 1.0) -> None:
        super().__init__(viability_bound)
        if climate not in ("random", *CLIMATES):
            raise ValueError(f"climate must be one of {['random', *CLIMATES]}, "
                             f"got {climate!r}")
        self.nutrients = nutrients
        self.heat = heat
        self.n_motors = int(n_motors)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.climate = climate

    def zeros(self, n: int) -> State:
        return {name: np.zeros(n) for name in self.state_names}

    def q_sun(self, climate: str) -> float:
        """The solar flux of a climate, in W / m^2."""
        if climate not in CLIMATES:
            raise ValueError(f"climate must be 'cloudy' or 'sunny', got {climate!r}")
        return float(self.heat.sun_sunny if climate == "sunny" else self.heat.sun_cloudy)

    def initial(self, random_state: np.random.RandomState) -> State:
        """Draws, in this order: the nutrient, the start temperature and, for the
        "random" climate, the weather."""
        nutrient = float(self.nutrients.initial(random_state, ()))
        tau_k = float(self.heat.initial_celsius(random_state)) + CELSIUS_TO_KELVIN
        climate = self.climate
        if climate == "random":
            sunny = random_state.uniform() < self.heat.sunny_probability
            climate = "sunny" if sunny else "cloudy"
        return {"nutrient": np.array([nutrient]), "tau_k": np.array([tau_k]),
                "q_sun": np.array([self.q_sun(climate)])}

    n_initial_draws = 3

    def initial_from_uniform(self, uniform: Any) -> State:
        heat = self.heat
        nutrient = (self.nutrients.init_low
                    + (self.nutrients.init_high - self.nutrients.init_low) * uniform[:, 0])
        tau_k = (heat.init_low_celsius + (heat.init_high_celsius - heat.init_low_celsius)
                 * uniform[:, 1] + CELSIUS_TO_KELVIN)
        xp = array_namespace(uniform)
        if self.climate == "random":
            sunny = uniform[:, 2] < heat.sunny_probability
        else:
            sunny = uniform[:, 2] < (1.0 if self.climate == "sunny" else 0.0)
        q_sun = xp.where(sunny, float(heat.sun_sunny), float(heat.sun_cloudy))
        return {"nutrient": nutrient, "tau_k": tau_k, "q_sun": q_sun}

    def temperature_celsius(self, state: Mapping[str, Any]) -> Any:
        """Core temperature of every environment, in Celsius, ``(N,)``."""
        return state["tau_k"] - CELSIUS_TO_KELVIN

    def interoception(self, state: Mapping[str, Any]) -> Any:
        xp = array_namespace(state["tau_k"])
        return xp.stack([state["nutrient"],
                         self.heat.normalise(self.temperature_celsius(state))], axis=1)

    def step(self, state: Mapping[str, Any], action: Any, eaten: Any) -> State:
        xp = array_namespace(action)
        action = xp.clip(action, -1.0, 1.0)
        m = self.n_motors
        return {"nutrient": self.nutrients.step(state["nutrient"], eaten[:, 0]),
                "tau_k": self.heat.step(state["tau_k"], action[:, :m], action[:, m],
                                        state["q_sun"], self.dt, self.substeps),
                "q_sun": state["q_sun"]}

    def write_interoception(self, state: State, index: Any, x: Any) -> None:
        x = np.asarray(x, dtype=np.float64)
        state["nutrient"][index] = x[..., 0]
        state["tau_k"][index] = self.heat.denormalise(x[..., 1]) + CELSIUS_TO_KELVIN

    def add_heat(self, state: State, index: Any, joules: Any) -> None:
        """Adds ``joules`` of heat to environment(s) ``index`` (negative removes it):
        the core temperature jumps by ``joules / C``."""
        state["tau_k"][index] += joules / self.heat.heat_capacity


__all__ = ["Body", "CLIMATES", "NutrientBody", "State", "ThermalBody"]
