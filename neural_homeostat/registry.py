"""Build tasks and environments by name: ``neural_homeostat.load("trp")``.

A task is one :class:`TaskSpec` in :data:`TASKS`: its config dataclass (whose defaults
are the task), the arena and the body built from that config, and the composer task
class that joins them (the world, the food, comes from the config's kinds and
counts). ``load()``, the Hydra schemas (``training.config``) and the batched env read
this registry and nothing else.
"""

from __future__ import annotations

import dataclasses
import numbers
import typing
from typing import Any, Callable

from dm_control import composer

from neural_homeostat.composer.tasks.config import (PhysicsConfig, ThermalConfig,
                                                    TRP3Config, TRPConfig, check_values)
from neural_homeostat.homeostasis.bodies import Body
from neural_homeostat.homeostasis.rewards import RewardConfig


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One homeostatic task, declared.

    Attributes:
      name: the registry name (``load(name)``, ``env=<name>`` on the command line).
      config: the config dataclass; its defaults are the task's values.
      arena: builds the arena from a config.
      body: builds the body (internal state, its dynamics and viability) from a config.
      task: the composer task class, called ``task(config, reward, arena, body)``.
    """

    name: str
    config: type
    arena: Callable[[Any], composer.Arena]
    body: Callable[[Any], Body]
    task: Callable[..., composer.Task]

    def build(self, config: Any, reward: RewardConfig) -> composer.Task:
        """The composer task of ``config`` (an instance of :attr:`config`)."""
        return self.task(config, reward, self.arena(config), self.body(config))


TASKS: dict[str, TaskSpec] = {}
"""Every task, by name."""


def register_task(spec: TaskSpec) -> None:
    """Makes ``load(spec.name)`` build ``spec``."""
    TASKS[spec.name] = spec


def task_names() -> list[str]:
    return sorted(TASKS)


def _check_type(owner: str, field: dataclasses.Field, value: Any) -> None:
    hint = field.type if not isinstance(field.type, str) else None
    if hint is None:
        hint = typing.get_type_hints(_owner_types[owner])[field.name]
    origin = typing.get_origin(hint)
    allowed = typing.get_args(hint) if origin is typing.Union else (hint,)
    for t in allowed:
        if t is type(None) and value is None:
            return
        if t is float and isinstance(value, numbers.Real) and not isinstance(value, bool):
            return
        if t is int and isinstance(value, numbers.Integral) and not isinstance(value,
                                                                               bool):
            return
        if t in (str, bool) and isinstance(value, t):
            return
        if dataclasses.is_dataclass(t) and isinstance(value, t):
            return
    names = " or ".join(getattr(t, "__name__", str(t)) for t in allowed)
    raise TypeError(f"{owner}.{field.name} must be {names}, got {value!r}")


_owner_types: dict[str, type] = {}


def validate_config(config: Any, prefix: str = "") -> None:
    """Checks every field's type, then its value: the rule it declares, finite for a
    float (:func:`~neural_homeostat.composer.tasks.config.check_values`), and the
    class's rules between fields. Raises one clear message naming the field, as
    ``prefix`` + its name (``train.py`` passes ``"env."``)."""
    _check_types(config)
    check_values(config, prefix)


def _check_types(config: Any) -> None:
    cls = type(config)
    _owner_types[cls.__name__] = cls
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        _check_type(cls.__name__, field, value)
        if dataclasses.is_dataclass(value):
            _check_types(value)


def make_config(name: str, **overrides: Any):
    """The task's config with ``overrides`` applied (physics fields are accepted flat)."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of {task_names()}")
    config = replace_fields(TASKS[name].config(), **overrides)
    validate_config(config)
    return config


def replace_fields(config: Any, **overrides: Any) -> Any:
    """``config`` (a task's config dataclass) with ``overrides`` set: its own fields,
    and the fields of its ``physics`` given flat (``integrator="euler"``). Not
    validated. Raises TypeError for an option the config does not have."""
    fields = {f.name for f in dataclasses.fields(config)}
    physics_fields = {f.name for f in dataclasses.fields(PhysicsConfig)}
    flat = {k: v for k, v in overrides.items() if k in fields}
    phys = {k: v for k, v in overrides.items() if k in physics_fields and k not in fields}
    unknown = set(overrides) - set(flat) - set(phys)
    if unknown:
        raise TypeError(f"unknown option(s) {sorted(unknown)} for task "
                        f"{config.name!r}; valid: {sorted(fields | physics_fields)}")
    config = dataclasses.replace(config, **flat)
    if phys:
        config = dataclasses.replace(
            config, physics=dataclasses.replace(config.physics, **phys))
    return config


def make_task(name: str, reward: str | RewardConfig = "shaped", **overrides: Any
              ) -> composer.Task:
    """Builds the composer task ``name`` (see :func:`load` for the arguments)."""
    config = overrides.pop("config", None)
    if config is None:
        config = make_config(name, **overrides)
    else:
        if overrides:
            config = replace_fields(config, **overrides)
        validate_config(config)
    if isinstance(reward, str):
        reward = RewardConfig.named(reward)
    return TASKS[name].build(config, reward)


def load(name: str, reward: str | RewardConfig = "shaped", seed: int | None = None,
         **overrides: Any) -> composer.Environment:
    """A ready ``composer.Environment`` of task ``name`` (see :func:`task_names`).

    Args:
      name: the task.
      reward: a reward name (``shaped``, ``homeo``, ``biased``, ``cartpole``, ``food``)
        with the paper's scales, or a :class:`RewardConfig`.
      seed: seed of the environment's random state.
      **overrides: fields of the task's config, e.g. ``n_blue=14, n_red=8,
        lattice_extent=42, wall_distance=43, sensor_bins=10, sensor_range=12.5`` for
        the larger TRP variant.

    Raises:
      ValueError / TypeError: for an unknown task, reward or option, or an impossible
        setting, with a one-line message.
    """
    if seed is not None:
        overrides["seed"] = seed
    task = make_task(name, reward, **overrides)
    return composer.Environment(
        task, time_limit=task.config.time_limit, random_state=task.config.seed,
        strip_singleton_obs_buffer_dim=True, recompile_mjcf_every_episode=False,
        raise_exception_on_physics_error=False)


def _register_paper_tasks() -> None:
    from neural_homeostat.composer.tasks.thermal import ThermalTask, hill, thermal_body
    from neural_homeostat.composer.tasks.trp import (TwoResourceTask, nutrient_body,
                                                     walled_floor)
    register_task(TaskSpec("trp", TRPConfig, walled_floor, nutrient_body,
                           TwoResourceTask))
    register_task(TaskSpec("trp3", TRP3Config, walled_floor, nutrient_body,
                           TwoResourceTask))
    register_task(TaskSpec("thermal", ThermalConfig, hill, thermal_body, ThermalTask))


_register_paper_tasks()
