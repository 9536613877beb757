"""Configuration schemas of the homeostatic tasks.

The defaults are the paper's values (SPEC 1-3); ``conf/env/*.yaml`` states the same
values for Hydra and a test keeps the two in step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional


@dataclasses.dataclass
class PhysicsConfig:
    """Time stepping. ``control_timestep = timestep * substeps`` (0.05 s, 20 Hz)."""

    timestep: float = 0.01
    """Physics timestep, in seconds."""
    substeps: int = 5
    """Physics steps per control step."""
    integrator: str = "RK4"
    """MuJoCo integrator name."""
    cone: str = "pyramidal"
    """Friction cone. MuJoCo's default, as in the reference (composer arenas use
    elliptic cones with noslip, which cost 8x the physics time)."""
    noslip_iterations: int = 0
    """Noslip solver iterations (MuJoCo's default 0, as in the reference)."""


@dataclasses.dataclass
class TRPConfig:
    """The two-resource problem (SPEC 2). Distances in metres, times in control steps."""

    name: str = "trp"
    n_blue: int = 6
    """Number of blue balls; an eaten ball is replaced, so the count stays constant."""
    n_red: int = 4
    """Number of red balls."""
    lattice_extent: float = 6.0
    """Food sits on the lattice {-extent, ..., extent}^2."""
    lattice_spacing: float = 2.0
    """Distance between lattice points."""
    wall_distance: float = 7.0
    """Inner faces of the walls stand at +-wall_distance."""
    eat_radius: float = 1.0
    """A ball is eaten when the torso's xy is strictly closer than this."""
    respawn_min_distance: float = 2.0
    """Balls are never placed closer than this to the walker."""
    sensor_range: float = 16.0
    """Range of the food sensor."""
    sensor_bins: int = 20
    """Angular bins of the food sensor, per colour."""
    nutrient_decay: float = 0.00015
    """Subtracted from every nutrient each control step (eq. 5)."""
    nutrient_gain: float = 0.1
    """Added to a nutrient per ball of its colour eaten (eq. 5)."""
    nutrient_init: float = 1.0 / 6.0
    """Initial nutrients are uniform in [-nutrient_init, nutrient_init]."""
    viability_bound: float = 1.0
    """Death when any interoceptive variable leaves [-bound, bound]."""
    reset_qpos_noise: float = 0.1
    """Every qpos coordinate at reset gets U(-noise, noise)."""
    reset_qvel_noise: float = 0.1
    """Every qvel coordinate at reset gets noise * N(0, 1)."""
    time_limit: float = math.inf
    """Episode time limit, in seconds (no limit in training)."""
    seed: Optional[int] = None
    """Seed of the environment's random state; None draws one."""
    physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)

    @property
    def food_counts(self) -> tuple[int, ...]:
        return (self.n_blue, self.n_red)

    @property
    def food_kinds(self) -> tuple[str, ...]:
        return ("blue", "red")

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return ("blue", "red")
