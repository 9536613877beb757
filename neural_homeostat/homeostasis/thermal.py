"""Heat model of the thermal task (eq. 6, SPEC 3), batched over leading axes.

The core temperature ``tau`` follows ``C dtau/dt = dQ`` with

``dQ = solar + convection + longwave + conduction + motor - evaporation``  (W),

integrated with RK4 over one control step while the action is held. Inside the model
temperatures are in kelvin; the task sees Celsius and the normalised value in [-1, 1].
Every term is a function of the state and the action only, so the model runs without a
simulator, on numpy arrays or torch tensors (:meth:`HeatModel.step`, :meth:`normalise`). Air and ground temperatures are constant fields of the model by default; a
spatial temperature field can be passed per call (``air_celsius``, ``ground_celsius``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Optional

import numpy as np

from neural_homeostat.homeostasis.constants import CELSIUS_TO_KELVIN, STEFAN_BOLTZMANN
from neural_homeostat.homeostasis.xp import array_namespace, asarray

TERMS = ("solar", "convection", "longwave", "conduction", "motor", "evaporation")
"""Keys of :meth:`HeatModel.heat_terms`, in W; evaporation enters dQ with a minus."""


def celsius_to_kelvin(celsius: np.ndarray | float) -> np.ndarray:
    """Converts a temperature from Celsius to kelvin."""
    return np.asarray(celsius, dtype=np.float64) + CELSIUS_TO_KELVIN


def kelvin_to_celsius(kelvin: np.ndarray | float) -> np.ndarray:
    """Converts a temperature from kelvin to Celsius."""
    return np.asarray(kelvin, dtype=np.float64) - CELSIUS_TO_KELVIN


def _sq_sum(motor_action: np.ndarray) -> np.ndarray:
    """``sum_i u_i^2`` over the last (motor) axis (numpy or torch)."""
    xp = array_namespace(motor_action)
    return xp.square(xp.asarray(motor_action, dtype=xp.float64)).sum(axis=-1)


class _Exchange(NamedTuple):
    """What the temperature-dependent heat terms need besides the core temperature:
    the air and ground temperatures in kelvin, their fourth powers, and each term's
    constant factor, multiplied out in the order the formulas write them (so that
    the terms are the same bits as written in one expression)."""

    air_k: Any
    ground_k: Any
    air_k4: Any
    ground_k4: Any
    convection: float
    longwave: float
    ground_longwave: float
    air_longwave: float
    conduction: float
    conduction_length: float


@dataclasses.dataclass(frozen=True)
class HeatModel:
    """Parameters of the body-temperature model (SPEC 3).

    Attributes:
      mass: body mass M, in kg.
      specific_heat: specific heat of the body, in J / (kg K).
      shape_coefficient: skin area is ``shape_coefficient * pi * M^(2/3)``, in m^2.
      absorptivity: fraction of the incoming solar flux the skin absorbs.
      skin_emissivity: long-wave emissivity of the skin; weights the up-facing
        (air) long-wave exchange.
      ground_emissivity: long-wave emissivity of the ground; weights the down-facing
        (ground) long-wave exchange.
      convection_coefficient: convective heat-transfer coefficient, in W / (m^2 K).
      conductivity: thermal conductivity K of the contact layer, in W / (m K).
      contact_layer: thickness delta of the contact layer, in m; heat is conducted
        over ``delta / 2``.
      projected_fraction: skin fraction projected towards the sun.
      down_fraction: skin fraction facing the ground (long-wave).
      up_fraction: skin fraction facing the sky (long-wave).
      air_fraction: skin fraction in air (convection).
      contact_fraction: skin fraction in contact with the ground (conduction).
      motor_heat: motor heat per unit of ``sum_i u_i^2`` over the motors, in W.
      evaporation_slope: evaporation rises by ``slope * (max - per_mass * M)`` per
        unit of ``u_ev``, so ``u_ev`` in [-1, 1] spans [per_mass * M, max].
      evaporation_max: evaporation at ``u_ev = 1``, in W.
      evaporation_per_mass: evaporation at ``u_ev = -1`` per kg of body, in W / kg.
      air_celsius: default air temperature, in Celsius.
      ground_celsius: default ground temperature, in Celsius.
      sun_cloudy: solar flux Q_sun on a cloudy episode, in W / m^2.
      sun_sunny: solar flux Q_sun on a sunny episode, in W / m^2.
      sunny_probability: chance that an episode is sunny in :meth:`draw_sun`.
      low_celsius: core temperature that normalises to -1, in Celsius.
      high_celsius: core temperature that normalises to +1, in Celsius; the setpoint
        (normalised 0) is the midpoint.
      init_low_celsius: lower end of the uniform start temperature, in Celsius.
      init_high_celsius: upper end of the uniform start temperature, in Celsius.
    """

    mass: float = 0.19
    specific_heat: float = 3762.0
    shape_coefficient: float = 0.0314
    absorptivity: float = 0.936
    skin_emissivity: float = 0.95
    ground_emissivity: float = 0.95
    convection_coefficient: float = 10.45
    conductivity: float = 0.502
    contact_layer: float = 0.015
    projected_fraction: float = 0.4
    down_fraction: float = 0.3
    up_fraction: float = 0.6
    air_fraction: float = 0.9
    contact_fraction: float = 0.1
    motor_heat: float = 5.0
    evaporation_slope: float = 0.5
    evaporation_max: float = 0.3
    evaporation_per_mass: float = 0.272
    air_celsius: float = 25.0
    ground_celsius: float = 30.0
    sun_cloudy: float = 300.0
    sun_sunny: float = 600.0
    sunny_probability: float = 0.5
    low_celsius: float = 34.0
    high_celsius: float = 42.0
    init_low_celsius: float = 38.0 - 2.0 / 3.0
    init_high_celsius: float = 38.0 + 2.0 / 3.0

    def __post_init__(self) -> None:
        positive = ("mass", "specific_heat", "shape_coefficient", "contact_layer")
        nonnegative = ("convection_coefficient", "conductivity", "motor_heat",
                       "evaporation_slope", "evaporation_max", "evaporation_per_mass",
                       "sun_cloudy", "sun_sunny")
        fractions = ("absorptivity", "skin_emissivity", "ground_emissivity",
                     "projected_fraction", "down_fraction", "up_fraction",
                     "air_fraction", "contact_fraction", "sunny_probability")
        checks = ((positive, lambda v: v > 0, "be > 0"),
                  (nonnegative, lambda v: v >= 0, "be >= 0"),
                  (fractions, lambda v: 0 <= v <= 1, "lie in [0, 1]"),
                  (("air_celsius", "ground_celsius"), lambda v: v > -CELSIUS_TO_KELVIN,
                   "be above absolute zero"))
        for names, valid, rule in checks:
            for name in names:
                value = getattr(self, name)
                if not valid(value):
                    raise ValueError(f"heat model {name} must {rule}, got {value}")
        if not self.heat_capacity > 0:
            raise ValueError(f"heat capacity must be > 0 J/K, got {self.heat_capacity}")
        if not self.low_celsius < self.high_celsius:
            raise ValueError(
                f"normalisation range needs low_celsius ({self.low_celsius}) < "
                f"high_celsius ({self.high_celsius})")
        if not self.init_low_celsius <= self.init_high_celsius:
            raise ValueError(
                f"start range needs init_low_celsius ({self.init_low_celsius}) <= "
                f"init_high_celsius ({self.init_high_celsius})")

    # Derived quantities.
    @property
    def heat_capacity(self) -> float:
        """Heat capacity C = M c of the body, in J / K."""
        return self.mass * self.specific_heat

    @property
    def skin_area(self) -> float:
        """Skin area A = shape_coefficient * pi * M^(2/3), in m^2."""
        return self.shape_coefficient * np.pi * self.mass ** (2.0 / 3.0)

    @property
    def setpoint_celsius(self) -> float:
        """Core temperature that normalises to 0 (midpoint of the range), in Celsius."""
        return 0.5 * (self.low_celsius + self.high_celsius)

    # Temperature scales and randomness.
    def normalise(self, celsius: np.ndarray | float) -> np.ndarray:
        """Maps Celsius to the normalised temperature; [low, high] goes to [-1, 1]."""
        xp = array_namespace(celsius)
        celsius = xp.asarray(celsius, dtype=xp.float64)
        span = self.high_celsius - self.low_celsius
        return 2.0 * (celsius - self.low_celsius) / span - 1.0

    def denormalise(self, normalised: np.ndarray | float) -> np.ndarray:
        """Inverse of :meth:`normalise`: normalised temperature to Celsius."""
        normalised = np.asarray(normalised, dtype=np.float64)
        span = self.high_celsius - self.low_celsius
        return self.low_celsius + 0.5 * (normalised + 1.0) * span

    def initial_celsius(self, random_state: np.random.RandomState,
                        shape: tuple[int, ...] = ()) -> np.ndarray:
        """Draws start temperatures in Celsius, uniform in the start range."""
        return random_state.uniform(self.init_low_celsius, self.init_high_celsius,
                                    size=shape)

    def draw_sun(self, random_state: np.random.RandomState,
                 shape: tuple[int, ...] = ()) -> np.ndarray:
        """Draws the episode's solar flux Q_sun in W / m^2: sunny or cloudy."""
        sunny = random_state.uniform(size=shape) < self.sunny_probability
        return np.where(sunny, self.sun_sunny, self.sun_cloudy)

    # Heat flow.
    def _held_flows(self, motor_sq_sum: np.ndarray, u_ev: np.ndarray,
                    q_sun: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(solar, motor, evaporation) in W: the terms that do not depend on the core
        temperature (constant over one control step's RK4 stages)."""
        basal = self.evaporation_per_mass * self.mass
        solar = self.absorptivity * self.projected_fraction * self.skin_area * q_sun
        motor = self.motor_heat * motor_sq_sum
        evaporation = (self.evaporation_slope * (self.evaporation_max - basal)
                       * (u_ev + 1.0) + basal)
        return solar, motor, evaporation

    def _exchange(self, air_celsius: Optional[np.ndarray],
                  ground_celsius: Optional[np.ndarray], like: np.ndarray) -> _Exchange:
        """The coefficients of the temperature-dependent terms (:meth:`_exchanges`)."""
        xp = array_namespace(like)
        area = self.skin_area
        air = (self.air_celsius if air_celsius is None
               else asarray(xp, air_celsius, dtype=xp.float64, like=like))
        ground = (self.ground_celsius if ground_celsius is None
                  else asarray(xp, ground_celsius, dtype=xp.float64, like=like))
        air_k, ground_k = air + CELSIUS_TO_KELVIN, ground + CELSIUS_TO_KELVIN
        return _Exchange(
            air_k=air_k, ground_k=ground_k, air_k4=air_k ** 4, ground_k4=ground_k ** 4,
            convection=self.convection_coefficient * self.air_fraction * area,
            longwave=STEFAN_BOLTZMANN * area,
            ground_longwave=self.ground_emissivity * self.down_fraction,
            air_longwave=self.skin_emissivity * self.up_fraction,
            conduction=self.contact_fraction * area * self.conductivity,
            conduction_length=0.5 * self.contact_layer)

    @staticmethod
    def _exchanges(tau_k: np.ndarray, c: _Exchange
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(convection, longwave, conduction) in W at core temperature ``tau_k``."""
        tau4 = tau_k ** 4
        return (c.convection * (c.air_k - tau_k),
                c.longwave * (c.ground_longwave * (c.ground_k4 - tau4)
                              + c.air_longwave * (c.air_k4 - tau4)),
                c.conduction * (c.ground_k - tau_k) / c.conduction_length)

    def _flows(self, tau_k: np.ndarray, motor_sq_sum: np.ndarray, u_ev: np.ndarray,
               q_sun: np.ndarray, air_celsius: Optional[np.ndarray],
               ground_celsius: Optional[np.ndarray]) -> dict[str, np.ndarray]:
        """The heat terms in W as the arithmetic gives them (numpy or torch, shapes
        not broadcast against each other)."""
        solar, motor, evaporation = self._held_flows(motor_sq_sum, u_ev, q_sun)
        convection, longwave, conduction = self._exchanges(
            tau_k, self._exchange(air_celsius, ground_celsius, tau_k))
        return {"solar": solar, "convection": convection, "longwave": longwave,
                "conduction": conduction, "motor": motor, "evaporation": evaporation}

    def _terms(self, tau_k: np.ndarray, motor_sq_sum: np.ndarray, u_ev: np.ndarray,
               q_sun: np.ndarray, air_celsius: Optional[np.ndarray],
               ground_celsius: Optional[np.ndarray]) -> dict[str, np.ndarray]:
        """:meth:`_flows`, each term as a numpy array of the broadcast batch shape."""
        terms = self._flows(tau_k, motor_sq_sum, u_ev, q_sun, air_celsius,
                            ground_celsius)
        shaped = np.broadcast_arrays(tau_k, *terms.values())[1:]
        return {key: np.array(value, dtype=np.float64)
                for key, value in zip(terms, shaped)}

    @staticmethod
    def _net(terms: dict[str, np.ndarray]) -> np.ndarray:
        return (terms["solar"] + terms["convection"] + terms["longwave"]
                + terms["conduction"] + terms["motor"] - terms["evaporation"])

    def heat_terms(self, tau_k: np.ndarray | float, motor_action: np.ndarray,
                   u_ev: np.ndarray | float, q_sun: np.ndarray | float, *,
                   air_celsius: Optional[np.ndarray] = None,
                   ground_celsius: Optional[np.ndarray] = None
                   ) -> dict[str, np.ndarray]:
        """Every heat term, in W, each of the broadcast batch shape.

        Args:
          tau_k: core temperature in kelvin, shape ``(...)``.
          motor_action: motor commands in [-1, 1], shape ``(..., n_motors)``.
          u_ev: evaporative action in [-1, 1], shape ``(...)``.
          q_sun: solar flux in W / m^2, scalar or ``(...)``.
          air_celsius: air temperature field in Celsius overriding the constant.
          ground_celsius: ground temperature field in Celsius overriding the constant.

        Returns:
          A dict with the keys of ``TERMS``; evaporation is positive (a loss).
        """
        return self._terms(np.asarray(tau_k, dtype=np.float64), _sq_sum(motor_action),
                           np.asarray(u_ev, dtype=np.float64),
                           np.asarray(q_sun, dtype=np.float64), air_celsius,
                           ground_celsius)

    def heat_flow(self, tau_k: np.ndarray | float, motor_action: np.ndarray,
                  u_ev: np.ndarray | float, q_sun: np.ndarray | float, *,
                  air_celsius: Optional[np.ndarray] = None,
                  ground_celsius: Optional[np.ndarray] = None) -> np.ndarray:
        """Net heat flow dQ into the body, in W (arguments as in :meth:`heat_terms`)."""
        return self._net(self.heat_terms(tau_k, motor_action, u_ev, q_sun,
                                         air_celsius=air_celsius,
                                         ground_celsius=ground_celsius))

    def step(self, tau_k: np.ndarray | float, motor_action: np.ndarray,
             u_ev: np.ndarray | float, q_sun: np.ndarray | float, dt: float,
             substeps: int = 1, *, air_celsius: Optional[np.ndarray] = None,
             ground_celsius: Optional[np.ndarray] = None) -> np.ndarray:
        """Advances the core temperature (kelvin) by ``dt`` seconds, action held.

        Integrates ``C dtau/dt = dQ`` with ``substeps`` classical RK4 steps of
        ``dt / substeps`` each (``dt`` is the control step, 0.05 s in the task).
        Arguments other than ``dt`` and ``substeps`` are as in :meth:`heat_terms`.
        """
        if not dt > 0:
            raise ValueError(f"heat step dt must be > 0 s, got {dt}")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(
                f"heat step substeps must be an integer >= 1, got {substeps}")
        xp = array_namespace(tau_k, motor_action, u_ev, q_sun)
        tau = asarray(xp, tau_k, dtype=xp.float64)
        motor_sq_sum = _sq_sum(asarray(xp, motor_action, like=tau))
        u_ev = asarray(xp, u_ev, dtype=xp.float64, like=tau)
        q_sun = asarray(xp, q_sun, dtype=xp.float64, like=tau)
        capacity = self.heat_capacity
        # The held terms once per step; the rate adds the terms in _net's order.
        solar, motor, evaporation = self._held_flows(motor_sq_sum, u_ev, q_sun)
        exchange = self._exchange(air_celsius, ground_celsius, tau)

        def rate(tau: np.ndarray) -> np.ndarray:
            convection, longwave, conduction = self._exchanges(tau, exchange)
            return (solar + convection + longwave + conduction + motor
                    - evaporation) / capacity

        h = dt / substeps
        for _ in range(substeps):
            k1 = rate(tau)
            k2 = rate(tau + 0.5 * h * k1)
            k3 = rate(tau + 0.5 * h * k2)
            k4 = rate(tau + h * k3)
            tau = tau + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return tau

    def equilibrium_celsius(self, motor_sq_sum: np.ndarray | float,
                            u_ev: np.ndarray | float, q_sun: np.ndarray | float, *,
                            air_celsius: Optional[np.ndarray] = None,
                            ground_celsius: Optional[np.ndarray] = None,
                            xtol: float = 1e-12) -> np.ndarray:
        """Core temperature in Celsius at which dQ = 0 for a held action.

        dQ falls strictly with the core temperature, so the root is unique; it is
        bracketed and then bisected to ``xtol`` kelvin (or to round-off).

        Args:
          motor_sq_sum: ``sum_i u_i^2`` over the motors, shape ``(...)``.
          u_ev, q_sun, air_celsius, ground_celsius: as in :meth:`heat_terms`.
        """
        if not (self.convection_coefficient > 0 or self.conductivity > 0
                or self.skin_emissivity * self.up_fraction
                + self.ground_emissivity * self.down_fraction > 0):
            raise ValueError("heat model exchanges no heat with its surroundings")
        args = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                     for a in (motor_sq_sum, u_ev, q_sun)))

        def flow(tau: np.ndarray) -> np.ndarray:
            return self._net(self._terms(tau, *args, air_celsius, ground_celsius))

        ambient = celsius_to_kelvin(np.stack(np.broadcast_arrays(
            args[0], self.air_celsius if air_celsius is None else air_celsius,
            self.ground_celsius if ground_celsius is None else ground_celsius)[1:]))
        lo, hi = np.min(ambient, axis=0), np.max(ambient, axis=0) + 100.0
        if np.any(flow(np.zeros_like(lo)) <= 0):
            raise ValueError("heat model loses heat even at 0 K: no equilibrium")
        for _ in range(200):  # Widen the bracket until dQ(lo) > 0 > dQ(hi).
            low_bad, high_bad = flow(lo) <= 0, flow(hi) >= 0
            if not (low_bad.any() or high_bad.any()):
                break
            lo = np.where(low_bad, 0.5 * lo, lo)
            hi = np.where(high_bad, 2.0 * hi, hi)
        else:
            raise ValueError("could not bracket the heat-model equilibrium")
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if np.all((hi - lo <= xtol) | (mid <= lo) | (mid >= hi)):
                break
            warm = flow(mid) > 0
            lo, hi = np.where(warm, mid, lo), np.where(warm, hi, mid)
        return kelvin_to_celsius(0.5 * (lo + hi))
