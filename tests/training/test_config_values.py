"""Every value of a task, reward and agent config is checked once, where it is
declared: non-finite, out-of-range and inconsistent physiology is refused by
``neural_homeostat.load``, the gymnasium ids and ``train.py``'s validation alike, with
one message naming the field; and seeds follow one rule, [0, 2**32), everywhere."""

from __future__ import annotations

import dataclasses
import math
import typing

import gymnasium
import pytest

import neural_homeostat as nh
import neural_homeostat.gym  # noqa: F401  (registers the ids)
from neural_homeostat.composer.tasks.config import PhysicsConfig
from neural_homeostat.gym import HomeostatEnv, HomeostatVectorEnv
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.registry import TASKS
from neural_homeostat.training.config import ConfigError, validate

NAN, INF = math.nan, math.inf
PAPER_TASKS = ("trp", "trp3", "thermal")


def _float_fields(cls: type, prefix: str = "") -> list[tuple[str, str]]:
    """``(name, key)`` of every float field of ``cls`` and its sub-configs: the name
    ``make_config`` takes (physics fields flat) and the key the message names."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out += _float_fields(hints[f.name], f"{prefix}{f.name}.")
        elif hints[f.name] is float:
            out.append((f.name, prefix + f.name))
    return out


FLOAT_FIELDS = [(task, name, key) for task in PAPER_TASKS
                for name, key in _float_fields(TASKS[task].config)]
FIELD_IDS = [f"{task}.{key}" for task, _, key in FLOAT_FIELDS]


def test_the_table_covers_the_physics_and_the_heat_parameters():
    keys = {(task, key) for task, _, key in FLOAT_FIELDS}
    assert {("trp", "physics.timestep"), ("trp", "physics.arena_margin"),
            ("thermal", "sun_sunny"), ("thermal", "motor_heat"),
            ("thermal", "temperature_init_spread"), ("trp3", "nutrient_gain")} <= keys


@pytest.mark.parametrize("task, name, key", FLOAT_FIELDS, ids=FIELD_IDS)
def test_nan_in_any_float_field_of_a_task_is_refused_naming_it(task, name, key):
    with pytest.raises(ValueError, match=rf"^{key} must .*got nan$"):
        nh.make_config(task, **{name: NAN})


@pytest.mark.parametrize("task, name, key", FLOAT_FIELDS, ids=FIELD_IDS)
def test_infinity_in_any_float_field_of_a_task_is_refused_but_time_limit(task, name,
                                                                         key):
    if name == "time_limit":  # inf is its "no limit", the default
        assert nh.make_config(task, time_limit=INF).time_limit == INF
        return
    for value in (INF, -INF):
        with pytest.raises(ValueError, match=rf"^{key} must .*got -?inf$"):
            nh.make_config(task, **{name: value})


OUT_OF_RANGE = [
    ("trp", dict(nutrient_init=5.0), r"nutrient_init \(5\.0\) must be below"),
    ("trp", dict(nutrient_init=1.0), r"nutrient_init \(1\.0\) must be below"),
    ("trp", dict(nutrient_init=0.5, viability_bound=0.5), "below viability_bound"),
    ("trp", dict(nutrient_init=-0.1), "nutrient_init must be >= 0"),
    ("trp", dict(time_limit=0.0), r"time_limit must be > 0 s \(or inf\), got 0\.0"),
    ("trp", dict(time_limit=-5.0), "time_limit must be > 0"),
    ("trp", dict(time_limit=-INF), "time_limit must be > 0"),
    ("trp", dict(reset_qpos_noise=-1.0), "reset_qpos_noise must be >= 0"),
    ("trp", dict(reset_qvel_noise=-0.1), "reset_qvel_noise must be >= 0"),
    ("trp", dict(nutrient_gain=-0.1), "nutrient_gain must be >= 0"),
    ("trp", dict(viability_bound=0.0), "viability_bound must be > 0"),
    ("trp", dict(eat_radius=0.0), "eat_radius must be > 0"),
    ("trp", dict(respawn_min_distance=-1.0), "respawn_min_distance must be >= 0"),
    ("trp", dict(lattice_extent=-1.0), "lattice_extent must be >= 0"),
    ("trp", dict(arena_margin=-0.01), "physics.arena_margin must be >= 0"),
    ("trp", dict(noslip_iterations=-1), "physics.noslip_iterations must be >= 0"),
    ("trp3", dict(n_green=-1), "n_green must be >= 0"),
    ("thermal", dict(n_food=-1), "n_food must be >= 0"),
    ("thermal", dict(temperature_init_spread=4.0),
     r"temperature_init_spread \(4\.0 C\) must be below 4 C"),
    ("thermal", dict(temperature_low=42.0), r"temperature_low \(42\.0 C\) must be below"),
    ("thermal", dict(air_celsius=-300.0), "air_celsius must be > -273.15 C"),
    ("thermal", dict(ground_celsius=-274.0), "ground_celsius must be > -273.15 C"),
    ("thermal", dict(sunny_probability=1.5), r"sunny_probability must lie in \[0, 1\]"),
    ("thermal", dict(sun_cloudy=-1.0), "sun_cloudy must be >= 0 W/m\\^2"),
    ("thermal", dict(terrain_size=10.0), "terrain_size .* must reach past the walls"),
    ("thermal", dict(heat_substeps=0), "heat_substeps must be >= 1"),
    ("thermal", dict(climate="rainy"), "climate must be one of"),
]


@pytest.mark.parametrize("task, overrides, message", OUT_OF_RANGE,
                         ids=[f"{t} {o}" for t, o, _ in OUT_OF_RANGE])
def test_an_out_of_range_or_inconsistent_value_is_refused_naming_it(task, overrides,
                                                                   message):
    with pytest.raises(ValueError, match=message):
        nh.make_config(task, **overrides)


@pytest.mark.parametrize("task, overrides", [
    ("trp", dict(nutrient_init=0.0, reset_qpos_noise=0.0, reset_qvel_noise=0.0)),
    ("trp", dict(nutrient_init=0.99, nutrient_gain=0.0, nutrient_decay=0.0)),
    ("trp", dict(time_limit=30.0, respawn_min_distance=0.0, lattice_extent=0.0)),
    ("thermal", dict(temperature_init_spread=0.0, sunny_probability=1.0, sun_cloudy=0.0)),
    ("thermal", dict(air_celsius=-20.0, ground_celsius=60.0,
                    temperature_init_spread=3.9)),
], ids=["zero noise", "no gain or decay", "a time limit", "thermal edges", "cold air"])
def test_values_at_the_edges_of_their_ranges_are_accepted(task, overrides):
    config = nh.make_config(task, **overrides)
    assert all(getattr(config, k) == v for k, v in overrides.items())


def test_a_bad_value_is_refused_by_load_before_any_physics_is_built():
    with pytest.raises(ValueError, match="^reset_qpos_noise must be >= 0 and finite"):
        nh.load("trp", reset_qpos_noise=NAN, seed=0)


@pytest.mark.parametrize("make", [
    lambda: gymnasium.make("neural_homeostat/TRP-v0", nutrient_gain=NAN),
    lambda: gymnasium.make("neural_homeostat/Thermal-v0", sun_sunny=INF),
    lambda: gymnasium.make_vec("neural_homeostat/TRP-v0", num_envs=2,
                               vectorization_mode="vector_entry_point",
                               nutrient_decay=INF),
    lambda: HomeostatVectorEnv(2, "trp", nutrient_init=5.0),
], ids=["make nan", "make thermal inf", "make_vec inf", "vector inconsistent"])
def test_the_gymnasium_ids_refuse_what_load_refuses(make):
    with pytest.raises(ValueError, match=r"^(nutrient|sun)_\w+ (\(5\.0\) )?must"):
        make()


REWARD_FIELDS = ["beta1", "bias", "beta2", "beta3"]


@pytest.mark.parametrize("key", REWARD_FIELDS)
@pytest.mark.parametrize("value", [NAN, INF, -INF], ids=["nan", "inf", "-inf"])
def test_a_non_finite_reward_scale_is_refused_naming_it(key, value):
    with pytest.raises(ValueError, match=rf"^{key} must be finite"):
        RewardConfig(**{key: value})


AGENT_FLOATS = ["head_gain", "gamma", "lmbda", "clip_epsilon", "critic_coeff",
                "clip_value", "entropy_coeff", "kl_coeff", "lr", "lr_final", "adam_eps",
                "max_grad_norm"]


@pytest.mark.parametrize("key", AGENT_FLOATS)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_non_finite_agent_value_fails_validation_naming_it(compose_config, key, value):
    with pytest.raises(ConfigError, match=rf"^agent\.{key} must"):
        validate(compose_config(f"agent.{key}={value}"))


@pytest.mark.parametrize("overrides, message", [
    (["env.nutrient_gain=nan"], r"^env\.nutrient_gain must be >= 0 and finite, got nan"),
    (["env.nutrient_decay=inf"], r"^env\.nutrient_decay must be >= 0 and finite"),
    (["env.reset_qpos_noise=nan"], r"^env\.reset_qpos_noise must be >= 0"),
    (["env.nutrient_init=5"], r"^env\.nutrient_init \(5\.0\) must be below"),
    (["env.time_limit=0"], r"^env\.time_limit must be > 0"),
    (["env.reset_qpos_noise=-1"], r"^env\.reset_qpos_noise must be >= 0"),
    (["env.physics.timestep=nan"], r"^env\.physics\.timestep must be > 0"),
    (["env=thermal", "env.sun_sunny=nan"], r"^env\.sun_sunny must be >= 0"),
    (["env=thermal", "env.temperature_init_spread=5"], r"^env\.temperature_init_spread"),
    (["env=trp3", "env.nutrient_gain=-inf"], r"^env\.nutrient_gain must be >= 0"),
    (["reward.beta1=nan"], r"^reward: beta1 must be finite"),
    (["reward.beta2=inf"], r"^reward: beta2 must be finite"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else "")
def test_train_validation_refuses_what_load_refuses(compose_config, overrides, message):
    with pytest.raises(ConfigError, match=message):
        validate(compose_config(*overrides))


def test_train_validation_accepts_no_time_limit(compose_config):
    validate(compose_config("env.time_limit=inf"))


# ------------------------------------------------------------------------ seeds
BAD_SEEDS = [-1, 2**32, 2**70]


def _gym_reset(seed):
    env = HomeostatEnv("trp")
    try:
        env.reset(seed=seed)
    finally:
        env.close()


SEED_ENTRY_POINTS = {
    "load": lambda s: nh.load("trp", seed=s),
    "make_config": lambda s: nh.make_config("trp", seed=s),
    "thermal terrain_seed": lambda s: nh.make_config("thermal", terrain_seed=s),
    "gymnasium.make": lambda s: gymnasium.make("neural_homeostat/TRP-v0", seed=s),
    "gym reset": _gym_reset,
    "vector env": lambda s: HomeostatVectorEnv(2, "trp", seed=s),
}


@pytest.mark.parametrize("seed", BAD_SEEDS)
@pytest.mark.parametrize("entry", sorted(SEED_ENTRY_POINTS))
def test_a_seed_outside_0_to_2_32_is_refused_with_one_message_everywhere(entry, seed):
    with pytest.raises(ValueError, match=r"seed must lie in \[0, 2\*\*32\), got "
                                         rf"{seed}$"):
        SEED_ENTRY_POINTS[entry](seed)


@pytest.mark.parametrize("key", ["seed", "env.seed", "env.terrain_seed"])
@pytest.mark.parametrize("seed", BAD_SEEDS)
def test_train_validation_refuses_the_seeds_load_refuses(compose_config, key, seed):
    overrides = [f"{key}={seed}"] + (["env=thermal"] if "terrain" in key else [])
    with pytest.raises(ConfigError, match=rf"^{key} must lie in \[0, 2\*\*32\), got "
                                          rf"{seed}$"):
        validate(compose_config(*overrides))


@pytest.mark.parametrize("seed", [0, 2**32 - 1])
def test_the_ends_of_the_seed_range_are_accepted_by_train_and_load(compose_config, seed):
    validate(compose_config(f"seed={seed}", f"env.seed={seed}"))
    assert nh.make_config("trp", seed=seed).seed == seed
