"""Body-temperature regulation while foraging (paper section 3.2; SPEC 3).

The walker forages one kind of food on a random hill and must keep two internal
variables inside [-1, 1]: its nutrient (eq. 5, as in TRP) and its normalised core
temperature, which follows the heat model of eq. 6
(:class:`~neural_homeostat.homeostasis.thermal.HeatModel`). The action has a ninth
dimension, the evaporative action ``u_ev``; the motors heat the body, so regulation
means moving more or less, seeking food, and sweating.
"""

from __future__ import annotations

import numpy as np
from dm_env import specs

from neural_homeostat.composer.arenas.hill import Hill
from neural_homeostat.composer.tasks.base import HomeostaticForagingTask
from neural_homeostat.composer.tasks.config import ThermalConfig, check_values
from neural_homeostat.composer.walkers.low_gear_ant import LowGearAnt
from neural_homeostat.homeostasis.bodies import ThermalBody
from neural_homeostat.homeostasis.constants import CELSIUS_TO_KELVIN
from neural_homeostat.homeostasis.nutrients import NutrientModel
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.homeostasis.thermal import HeatModel

_TERRAIN_STREAM = 1
"""Spawn key that keeps the terrain's random stream apart from the episodes' stream."""


def check_config(config: ThermalConfig) -> None:
    """Raises ValueError, naming the field, for a thermal setting that cannot work
    (the rules the config declares, :func:`~neural_homeostat.composer.tasks.config.
    check_values`)."""
    check_values(config)


def heat_model(config: ThermalConfig) -> HeatModel:
    """The heat model with the config's values; the rest are SPEC 3's defaults."""
    setpoint = 0.5 * (config.temperature_low + config.temperature_high)
    return HeatModel(
        air_celsius=config.air_celsius, ground_celsius=config.ground_celsius,
        sun_cloudy=config.sun_cloudy, sun_sunny=config.sun_sunny,
        sunny_probability=config.sunny_probability,
        low_celsius=config.temperature_low, high_celsius=config.temperature_high,
        init_low_celsius=setpoint - config.temperature_init_spread,
        init_high_celsius=setpoint + config.temperature_init_spread,
        motor_heat=config.motor_heat, evaporation_max=config.evaporation_max)


def thermal_body(config: ThermalConfig, n_motors: int = 8) -> ThermalBody:
    """The nutrient and the core temperature with the config's values; the control
    step is ``physics.timestep * physics.substeps`` seconds."""
    check_config(config)
    nutrients = NutrientModel(decay=config.nutrient_decay,
                              food_gain=config.nutrient_gain,
                              init_low=-config.nutrient_init,
                              init_high=config.nutrient_init)
    return ThermalBody(nutrients, heat_model(config), n_motors=n_motors,
                       dt=config.physics.timestep * config.physics.substeps,
                       substeps=config.heat_substeps, climate=config.climate,
                       viability_bound=config.viability_bound)


def hill(config: ThermalConfig) -> Hill:
    """The random hill inside the walls; its terrain comes from ``terrain_seed`` (or
    ``seed``), or per episode with ``terrain_per_episode``."""
    check_config(config)
    return Hill(wall_distance=config.wall_distance, terrain_size=config.terrain_size,
                resolution=config.terrain_resolution, relief=config.terrain_relief,
                n_bumps=config.terrain_bumps, bump_width=config.terrain_bump_width,
                per_episode=config.terrain_per_episode,
                random_state=terrain_random_state(config),
                margin=config.physics.arena_margin)


def terrain_random_state(config: ThermalConfig) -> np.random.RandomState:
    """Random state of the terrain drawn at construction (see ``terrain_seed``)."""
    if config.terrain_seed is not None:
        return np.random.RandomState(config.terrain_seed)
    if config.seed is None:
        return np.random.RandomState()  # fresh entropy
    seq = np.random.SeedSequence(config.seed, spawn_key=(_TERRAIN_STREAM,))
    return np.random.RandomState(seq.generate_state(4))


class ThermalTask(HomeostaticForagingTask):
    """Forage green balls on a hill while keeping the core temperature near 38 C.

    Action, 9 values in [-1, 1]: the 8 motors, then the evaporative action ``u_ev``.
    Interoception: ``(nutrient, normalised temperature)``; 34 and 42 C map to -1 and 1.
    The body is a :class:`~neural_homeostat.homeostasis.bodies.ThermalBody`: each
    control step the nutrient decays by ``nutrient_decay`` and gains ``nutrient_gain``
    per ball eaten; the core temperature is advanced by the heat model over the control
    step (0.05 s) with the step's action held, the action clipped to [-1, 1] as the
    motors clip it. The solar flux is drawn per episode (``climate="random"``) or
    fixed. The control cost of the reward sees the 8 motors only.
    """

    def __init__(self, config: ThermalConfig, reward: RewardConfig, arena: Hill,
                 body: ThermalBody, walker: LowGearAnt | None = None) -> None:
        super().__init__(config, reward, arena, body, walker)
        if self.n_motors != body.n_motors:
            raise ValueError(f"the thermal body expects {body.n_motors} motors, the "
                             f"walker has {self.n_motors}")
        self._state["tau_k"][:] = body.heat.setpoint_celsius + CELSIUS_TO_KELVIN
        self._state["q_sun"][:] = body.q_sun(
            "sunny" if config.climate == "sunny" else "cloudy")
        motors = self._walker.action_spec
        self._action_spec = specs.BoundedArray(
            shape=(self.action_size,), dtype=motors.dtype,
            minimum=np.append(motors.minimum, -1.0),
            maximum=np.append(motors.maximum, 1.0),
            name="\t".join([motors.name, "u_ev"]))

    # ------------------------------------------------------------------ structure
    @property
    def action_size(self) -> int:
        """8 motors, then ``u_ev``."""
        return self.n_motors + 1

    def action_spec(self, physics) -> specs.BoundedArray:
        return self._action_spec

    @property
    def heat_model(self) -> HeatModel:
        return self._body.heat

    @property
    def nutrients(self) -> NutrientModel:
        return self._body.nutrients

    # ---------------------------------------------------------------- body state
    @property
    def nutrient(self) -> float:
        return float(self._state["nutrient"][0])

    @property
    def core_temperature_celsius(self) -> float:
        """Core temperature, in Celsius."""
        return float(self._body.temperature_celsius(self._state)[0])

    @property
    def core_temperature_kelvin(self) -> float:
        """Core temperature, in kelvin (the heat model's own unit)."""
        return float(self._state["tau_k"][0])

    @property
    def climate(self) -> str:
        """This episode's weather, "sunny" or "cloudy"."""
        return "sunny" if self.q_sun == self._body.q_sun("sunny") else "cloudy"

    @property
    def q_sun(self) -> float:
        """This episode's solar flux, in W / m^2."""
        return float(self._state["q_sun"][0])

    def set_nutrient(self, nutrient: float) -> None:
        """Overwrites the nutrient level."""
        self._state["nutrient"][0] = float(nutrient)

    def set_temperature_celsius(self, celsius: float) -> None:
        """Overwrites the core temperature, given in Celsius."""
        self._state["tau_k"][0] = float(celsius) + CELSIUS_TO_KELVIN

    def add_heat(self, joules: float) -> None:
        """Adds ``joules`` of heat to the body now (negative removes it): the core
        temperature jumps by ``joules / C``. The walker observes it from the next step."""
        self._body.add_heat(self._state, 0, float(joules))

    # ------------------------------------------------------------------ episodes
    def initialize_episode(self, physics, random_state) -> None:
        self._arena.initialize_terrain(physics, random_state)
        super().initialize_episode(physics, random_state)
