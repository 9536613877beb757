"""Configuration schemas of the homeostatic tasks.

The defaults are the paper's values (SPEC 1-3), each declared once: here, or, for the
body's dynamics, in the simulator-free model the field feeds (``NutrientModel``,
``HeatModel``), whose default the field takes. Hydra serves these dataclasses
themselves as the options of the ``env`` group (``training.config``), so
``env.nutrient_decay=...`` on the command line sets the same field.

Each number field declares the values it may take with its default
(``declared(default, ge=..., gt=..., le=..., lt=...)``): every float must also be
finite, unless it says ``inf=True`` (``time_limit``: no limit). A class's rules
between fields are its ``check()``. :func:`check_values` applies both, and
``neural_homeostat.registry.validate_config`` (every entry point: ``load``, the
gymnasium ids, ``train.py``) calls it after checking the types.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Optional

from neural_homeostat.homeostasis.nutrients import NutrientModel
from neural_homeostat.homeostasis.thermal import HeatModel
from neural_homeostat.seeds import check_seed

CHECK = "check"
"""Key of a field's metadata: ``check(name, value)`` raises ValueError for a value the
field cannot take (see :class:`Bounds`)."""

ABSOLUTE_ZERO_CELSIUS = -273.15
"""No temperature lies below it (the heat model works in kelvin)."""


@dataclasses.dataclass(frozen=True)
class Bounds:
    """The values a number field may take: within the bounds given (``ge``: >=,
    ``gt``: >, ``le``: <=, ``lt``: <) and, for a float, finite, unless ``inf`` lets
    +infinity through. Called as ``bounds(name, value)``: raises ValueError naming
    the field and the rule."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    inf: bool = False
    unit: str = ""

    def rule(self, finite: bool = True) -> str:
        """The rule as the message words it (``finite``: the field is a float)."""
        low = (f"[{self.ge:g}" if self.ge is not None
               else f"({self.gt:g}" if self.gt is not None else None)
        high = (f"{self.le:g}]" if self.le is not None
                else f"{self.lt:g})" if self.lt is not None else None)
        unit = f" {self.unit}" if self.unit else ""
        if low is not None and high is not None:
            text = f"lie in {low}, {high}{unit}"
        elif low is not None:
            text = f"be {'>=' if self.ge is not None else '>'} {low[1:]}{unit}"
        elif high is not None:
            text = f"be {'<=' if self.le is not None else '<'} {high[:-1]}{unit}"
        else:
            text = "be finite"
        if self.inf:
            text += " (or inf)"
        elif finite and (low is not None or high is not None):
            text += " and finite"
        return text

    def __call__(self, name: str, value: Any) -> None:
        if value is None:
            return
        x = float(value)
        ok = not math.isnan(x) and (math.isfinite(x) or (self.inf and x > 0))
        ok = ok and (self.ge is None or x >= self.ge) and (self.gt is None or x > self.gt)
        ok = ok and (self.le is None or x <= self.le) and (self.lt is None or x < self.lt)
        if not ok:
            raise ValueError(f"{name} must {self.rule(isinstance(value, float))}, "
                             f"got {value}")


def declared(default: Any, check: Callable[[str, Any], None] | None = None, *,
             ge: float | None = None, gt: float | None = None, le: float | None = None,
             lt: float | None = None, inf: bool = False, unit: str = ""
             ) -> Any:
    """A dataclass field with ``default`` and the values it may take: ``check`` or
    :class:`Bounds` of the keywords."""
    if check is None:
        check = Bounds(ge=ge, gt=gt, le=le, lt=lt, inf=inf, unit=unit)
    return dataclasses.field(default=default, metadata={CHECK: check})


def _seed(name: str, value: Any) -> None:
    if value is not None:
        check_seed(value, name)


FINITE = Bounds()
"""The rule of a float field that declares none."""


def check_values(config: Any, prefix: str = "") -> None:
    """Checks the values of a task config (its types already checked): each field's
    declared rule, finiteness of every float field that declares none, the fields
    of a sub-config (``physics``), and the class's ``check()`` of the rules between
    fields. Raises ValueError naming the field (``prefix`` + its name)."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        name = prefix + field.name
        if dataclasses.is_dataclass(value):
            check_values(value, f"{name}.")
            continue
        check = field.metadata.get(CHECK)
        if check is None and isinstance(value, float):
            check = FINITE
        if check is not None:
            check(name, value)
    consistent = getattr(config, "check", None)
    if callable(consistent):
        try:
            consistent()
        except ValueError as err:
            if not prefix:
                raise
            raise ValueError(f"{prefix}{err}") from None


INTEGRATORS: dict[str, str] = {"rk4": "RK4", "euler": "Euler",
                               "implicitfast": "implicitfast", "implicit": "implicit"}
"""MuJoCo's integrators, by the name :attr:`PhysicsConfig.integrator` takes (in any
case), each with the spelling of MJCF's ``<option integrator=...>``. ``rk4`` is the
paper's (and Gym's Ant's); MuJoCo's own default is ``euler``."""


def integrator_name(value: str) -> str:
    """The key of :data:`INTEGRATORS` a value of :attr:`PhysicsConfig.integrator` names
    (``"RK4"`` -> ``"rk4"``). Raises ValueError for another name."""
    key = str(value).lower()
    if key not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)} "
                         f"(MuJoCo's), got {value!r}")
    return key


def _integrator(name: str, value: Any) -> None:
    try:
        integrator_name(value)
    except ValueError:
        raise ValueError(f"{name} must be one of {', '.join(INTEGRATORS)} (MuJoCo's "
                         f"integrators), got {value!r}") from None


@dataclasses.dataclass
class PhysicsConfig:
    """Time stepping. ``control_timestep = timestep * substeps`` (0.05 s, 20 Hz)."""

    timestep: float = declared(0.01, gt=0, unit="s")
    """Physics timestep, in seconds."""
    substeps: int = declared(5, ge=1)
    """Physics steps per control step."""
    integrator: str = declared("RK4", _integrator)
    """MuJoCo's integrator, one of :data:`INTEGRATORS` in any case (``env.physics.
    integrator=euler``): ``rk4``, the paper's, evaluates the dynamics four times a
    physics step; ``euler``, ``implicitfast`` and ``implicit`` once (the measured
    rates and what a policy carries from one to another: ``docs/integrators.md``).
    The timestep and substeps stay as they are.
    The default keeps MJCF's spelling ``RK4``, as every committed run's
    ``config.yaml`` holds it."""
    cone: str = "pyramidal"
    """Friction cone. MuJoCo's default, as in the reference (composer arenas use
    elliptic cones with noslip, which cost 8x the physics time)."""
    noslip_iterations: int = declared(0, ge=0)
    """Noslip solver iterations (MuJoCo's default 0, as in the reference)."""
    arena_margin: float = declared(0.01, ge=0, unit="m")
    """Contact margin of the floor and the walls, in metres, as in the reference.
    MuJoCo adds the two geoms' margins, so with the walker's own 0.01 its ground
    contacts start at 0.02 m."""


@dataclasses.dataclass
class ForagingConfig:
    """What every homeostatic foraging task shares: the food lattice, eating, sensing,
    nutrients, death, reset noise and physics. Distances in metres, times in control
    steps (time_limit in seconds)."""

    name: str = ""
    """The task's registry name."""
    lattice_extent: float = declared(6.0, ge=0, unit="m")
    """Food sits on the lattice {-extent, ..., extent}^2."""
    lattice_spacing: float = declared(2.0, gt=0, unit="m")
    """Distance between lattice points."""
    wall_distance: float = declared(7.0, gt=0, unit="m")
    """Walls are centred at +-wall_distance and 1 m thick: the free area is +-6.5 m."""
    eat_radius: float = declared(1.0, gt=0, unit="m")
    """A ball is eaten when the torso's xy is strictly closer than this."""
    respawn_min_distance: float = declared(2.0, ge=0, unit="m")
    """Balls are never placed closer than this to the walker."""
    sensor_range: float = declared(16.0, gt=0, unit="m")
    """Range of the food sensor."""
    sensor_bins: int = declared(20, ge=1)
    """Angular bins of the food sensor, per kind of food."""
    nutrient_decay: float = declared(NutrientModel.decay, ge=0)
    """Subtracted from every nutrient each control step (eq. 5)."""
    nutrient_gain: float = declared(NutrientModel.food_gain, ge=0)
    """Added to a nutrient per ball of its kind eaten (eq. 5)."""
    nutrient_init: float = declared(NutrientModel.init_high, ge=0)
    """Initial nutrients are uniform in [-nutrient_init, nutrient_init]."""
    viability_bound: float = declared(1.0, gt=0)
    """Death when any interoceptive variable leaves [-bound, bound]."""
    reset_qpos_noise: float = declared(0.1, ge=0)
    """Every qpos coordinate at reset gets U(-noise, noise)."""
    reset_qvel_noise: float = declared(0.1, ge=0)
    """Every qvel coordinate at reset gets noise * N(0, 1)."""
    time_limit: float = declared(math.inf, gt=0, inf=True, unit="s")
    """Episode time limit, in seconds (no limit in training)."""
    seed: Optional[int] = declared(None, _seed)
    """Seed of the environment's random state; None draws one."""
    physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)

    def check(self) -> None:
        """The rules between fields: the initial nutrients lie strictly inside the
        viable range (else the walker dies at its first step)."""
        if not self.nutrient_init < self.viability_bound:
            raise ValueError(f"nutrient_init ({self.nutrient_init}) must be below "
                             f"viability_bound ({self.viability_bound}): the initial "
                             f"nutrients must lie inside the viable range")


@dataclasses.dataclass
class TRPConfig(ForagingConfig):
    """The two-resource problem (SPEC 2). Distances in metres, times in control steps."""

    name: str = "trp"
    n_blue: int = declared(6, ge=0)
    """Number of blue balls; an eaten ball is replaced, so the count stays constant."""
    n_red: int = declared(4, ge=0)
    """Number of red balls."""

    @property
    def food_counts(self) -> tuple[int, ...]:
        return (self.n_blue, self.n_red)

    @property
    def food_kinds(self) -> tuple[str, ...]:
        return ("blue", "red")

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return ("blue", "red")


@dataclasses.dataclass
class TRP3Config(TRPConfig):
    """Three resources: blue, red and green food, one nutrient each (the TRP task and
    body with a third kind). Distances in metres, times in control steps."""

    name: str = "trp3"
    n_blue: int = declared(5, ge=0)
    n_red: int = declared(4, ge=0)
    n_green: int = declared(3, ge=0)
    """Number of green balls."""

    @property
    def food_counts(self) -> tuple[int, ...]:
        return (self.n_blue, self.n_red, self.n_green)

    @property
    def food_kinds(self) -> tuple[str, ...]:
        return ("blue", "red", "green")

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return ("blue", "red", "green")


CLIMATES = ("random", "cloudy", "sunny")
"""Values of :attr:`ThermalConfig.climate`."""


@dataclasses.dataclass
class ThermalConfig(ForagingConfig):
    """Body-temperature regulation while foraging (SPEC 3). Distances in metres, times
    in control steps, temperatures in Celsius."""

    name: str = "thermal"
    n_food: int = declared(6, ge=0)
    """Number of (green) food balls; an eaten ball is replaced, so the count stays
    constant."""
    terrain_seed: Optional[int] = declared(None, _seed)
    """Seed of the terrain drawn when the environment is built; None derives it from
    ``seed`` (fresh entropy when both are None)."""
    terrain_per_episode: bool = False
    """Redraw the terrain every episode from the episode's random state (else every
    episode of an environment shares the terrain drawn when it was built)."""
    terrain_size: float = declared(20.0, gt=0, unit="m")
    """Side of the square heightfield, in metres."""
    terrain_resolution: int = declared(50, ge=2)
    """Heightfield samples per side."""
    terrain_relief: float = declared(0.25, gt=0, unit="m")
    """Height of the terrain's highest sample above its lowest, in metres."""
    terrain_bumps: int = declared(10, ge=1)
    """Gaussian bumps (hills and dips) summed into each terrain."""
    terrain_bump_width: float = declared(1.5, gt=0, unit="m")
    """Typical bump width (standard deviation), in metres; each bump's width is uniform
    in [0.5, 1.5] times this."""
    climate: str = "random"
    """Either "random" (sunny or cloudy, drawn per episode), "cloudy" or "sunny"."""
    sunny_probability: float = declared(HeatModel.sunny_probability, ge=0, le=1)
    """Chance that a "random" episode is sunny."""
    sun_cloudy: float = declared(HeatModel.sun_cloudy, ge=0, unit="W/m^2")
    """Solar flux Q_sun on a cloudy episode, in W / m^2."""
    sun_sunny: float = declared(HeatModel.sun_sunny, ge=0, unit="W/m^2")
    """Solar flux Q_sun on a sunny episode, in W / m^2."""
    air_celsius: float = declared(HeatModel.air_celsius, gt=ABSOLUTE_ZERO_CELSIUS,
                                  unit="C")
    """Air temperature (convection, up-facing long-wave exchange), constant."""
    ground_celsius: float = declared(HeatModel.ground_celsius,
                                     gt=ABSOLUTE_ZERO_CELSIUS, unit="C")
    """Ground temperature (conduction, down-facing long-wave exchange), constant."""
    temperature_low: float = declared(HeatModel.low_celsius, gt=ABSOLUTE_ZERO_CELSIUS,
                                      unit="C")
    """Core temperature that normalises to -1 (the paper's 307 K)."""
    temperature_high: float = declared(HeatModel.high_celsius,
                                       gt=ABSOLUTE_ZERO_CELSIUS, unit="C")
    """Core temperature that normalises to +1 (315 K); the setpoint 0 is the midpoint."""
    temperature_init_spread: float = declared(2.0 / 3.0, ge=0, unit="C")
    """The start temperature is uniform in setpoint +- spread."""
    motor_heat: float = declared(HeatModel.motor_heat, ge=0, unit="W")
    """Heat of the motors per unit of sum_i u_i^2 over the 8 motors, in W."""
    evaporation_max: float = declared(HeatModel.evaporation_max, ge=0, unit="W")
    """Evaporative heat loss at u_ev = 1, in W (at u_ev = -1 it is 0.272 W/kg times the
    body's 0.19 kg)."""
    heat_substeps: int = declared(1, ge=1)
    """RK4 steps of the heat model per control step."""

    def check(self) -> None:
        """The rules between fields: the climate is one of :data:`CLIMATES`, the
        viable temperatures an interval, the start temperature inside it, and the
        terrain reaches past the walls."""
        super().check()
        if self.climate not in CLIMATES:
            raise ValueError(f"climate must be one of {list(CLIMATES)}, "
                             f"got {self.climate!r}")
        if not self.temperature_low < self.temperature_high:
            raise ValueError(
                f"temperature_low ({self.temperature_low} C) must be below "
                f"temperature_high ({self.temperature_high} C)")
        half = 0.5 * (self.temperature_high - self.temperature_low)
        if not self.temperature_init_spread < self.viability_bound * half:
            raise ValueError(
                f"temperature_init_spread ({self.temperature_init_spread} C) must be "
                f"below {self.viability_bound * half:g} C: the start temperature must "
                f"lie inside the viable range (temperature_low, temperature_high and "
                f"viability_bound)")
        if self.terrain_size / 2 < self.wall_distance + 0.5:
            raise ValueError(
                f"terrain_size ({self.terrain_size} m) must reach past the walls at "
                f"+-{self.wall_distance} m (and their 0.5 m half-thickness)")

    @property
    def food_counts(self) -> tuple[int, ...]:
        return (self.n_food,)

    @property
    def food_kinds(self) -> tuple[str, ...]:
        return ("green",)

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return ("nutrient", "temperature")
