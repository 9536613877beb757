"""Structured configs: every value of a training run, typed and declared once.

The dataclasses here own their defaults, and Hydra's ConfigStore serves them as the
config groups' options, so a misspelt key, a wrong type or an unknown choice fails
when Hydra composes the config, with Hydra's message naming the key:

- ``env=<task>``: the task's own config dataclass (one per registered task, see
  ``neural_homeostat.registry``) plus ``backend``;
- ``reward=<name>``: the paper's presets, :data:`~neural_homeostat.homeostasis.rewards.
  PAPER_REWARDS`;
- ``agent=ppo``: :class:`PPOConfig`.

``conf/`` keeps only what differs: ``config.yaml`` picks the options (and Hydra's own
settings), and the ``experiment/*.yaml`` overlays set the scale of a run, the fields
left ``MISSING`` here. ``python train.py --cfg job`` prints every value.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import typing
from typing import Any, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from neural_homeostat.agents.loss import CRITIC_LOSSES
from neural_homeostat.agents.models import ACTIVATIONS
from neural_homeostat.composer.tasks.config import INTEGRATORS
from neural_homeostat.envs.factory import BACKENDS
from neural_homeostat.homeostasis.rewards import PAPER_REWARDS, REWARDS, RewardConfig
from neural_homeostat.registry import TASKS, validate_config
from neural_homeostat.seeds import check_seed
from neural_homeostat.runs.directory import claim_sweep_dir, unused_path


class ConfigError(ValueError):
    """A configuration that types allow but the training run cannot use."""


# ------------------------------------------------------------------------- enums
class _Choice(str, enum.Enum):
    """A string choice that prints as its value (in paths and interpolations)."""

    def __str__(self) -> str:
        return str(self.value)


RewardName = _Choice("RewardName", {name: name for name in REWARDS})
"""The homeostatic reward terms (``neural_homeostat.homeostasis.rewards.REWARDS``)."""


Activation = _Choice("Activation", {name: name for name in ACTIVATIONS})
"""The activations of the networks (``neural_homeostat.agents.models.ACTIVATIONS``)."""

CriticLoss = _Choice("CriticLoss", {name: name for name in CRITIC_LOSSES})
"""The value errors (``neural_homeostat.agents.loss.CRITIC_LOSSES``)."""


class Optimizer(_Choice):
    """The optimiser of actor and critic together."""

    adam = "adam"
    adamw = "adamw"


class LRSchedule(_Choice):
    """How the learning rate moves over a run."""

    linear = "linear"
    """From ``lr`` at the first iteration to ``lr_final`` at the last (the paper)."""
    adaptive = "adaptive"
    """Steered toward ``desired_kl`` before every gradient step (RSL-RL, Brax)."""
    adaptive_update = "adaptive_update"
    """Steered toward ``desired_kl`` once per update, on the KL of the whole update: the
    rate is constant within an update and carried over to the next (ladder rung o)."""


ADAPTIVE_SCHEDULES = frozenset({LRSchedule.adaptive.value,
                                LRSchedule.adaptive_update.value})
"""The schedules whose rate the update steers and the optimiser keeps across iterations."""


EnvBackend = _Choice("EnvBackend", {name: name for name in BACKENDS})
"""How the environments are stepped (``neural_homeostat.envs.factory.BACKENDS``)."""

Integrator = _Choice("Integrator", {name: name for name in INTEGRATORS})
"""MuJoCo's integrators (``neural_homeostat.composer.tasks.config.INTEGRATORS``)."""


class CollectorBackend(_Choice):
    """What collects the experience (``neural_homeostat.training.factories``)."""

    fast = "fast"
    torchrl = "torchrl"


class Device(_Choice):
    """Where the networks run; environments always step on the CPU."""

    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


# ----------------------------------------------------------------------- groups
def env_schema(config_cls: type) -> type:
    """The env group's schema of a task: its config dataclass plus ``backend``.

    The class is made a global of this module under its own name, so pickle (and
    submitit's cloudpickle, which sends the config to Slurm jobs) finds it by
    reference instead of copying it into another class the job would not recognise.
    """
    schema = dataclasses.make_dataclass(
        f"{config_cls.__name__}Env",
        [("backend", EnvBackend, dataclasses.field(default=EnvBackend.batched))],
        bases=(config_cls,),
        namespace={"__doc__": f"``env={config_cls.name}``: the fields of "
                              f":class:`{config_cls.__name__}`, plus ``backend``: "
                              "``batched`` (many MjData in one process, the fast "
                              "path), ``composer`` (one composer environment each, "
                              "the reference) or ``warp`` (MuJoCo Warp on a GPU)."})
    schema.__module__ = __name__  # make_dataclass's module= needs Python 3.12
    globals()[schema.__name__] = schema
    return schema


ENV_SCHEMAS: dict[str, type] = {name: env_schema(spec.config)
                                for name, spec in TASKS.items()}
"""Schema of each option of the env group, by task name (one per registered task)."""

_TASK_CONFIGS: dict[type, type] = {ENV_SCHEMAS[name]: spec.config
                                   for name, spec in TASKS.items()}


def _reward_schema() -> type:
    """The ``reward`` group's schema, made from the fields of the frozen
    :class:`~neural_homeostat.homeostasis.rewards.RewardConfig` (SPEC 4), which alone
    declares them: same names and types, ``name`` as :data:`RewardName` (so Hydra
    names the choices of a wrong one), mutable for Hydra and without defaults, since
    every option (a preset of ``PAPER_REWARDS``) sets every value.

    A global of this module under its own name, for pickle (see :func:`env_schema`).
    """
    types = typing.get_type_hints(RewardConfig)
    fields = [(f.name, RewardName if f.name == "name" else types[f.name],
               dataclasses.field(default=MISSING))
              for f in dataclasses.fields(RewardConfig)]
    schema = dataclasses.make_dataclass(
        "RewardSchema", fields,
        namespace={"__doc__": "The ``reward`` group's schema: the fields of "
                              ":class:`~neural_homeostat.homeostasis.rewards."
                              "RewardConfig`, mutable for Hydra; its options are the "
                              "paper's presets, values from ``PAPER_REWARDS``."})
    schema.__module__ = __name__
    return schema


RewardSchema = _reward_schema()


@dataclasses.dataclass
class PPOConfig:
    """``agent=ppo``: networks, PPO objective and optimiser (SPEC 5). The scale
    (``epochs``, ``minibatch_size``) comes from the experiment overlay."""

    hidden: List[int] = dataclasses.field(default_factory=lambda: [256, 64])
    """Hidden widths of the policy MLP and of the (separate) value MLP."""
    activation: Activation = Activation.tanh
    """Activation after every hidden layer (tanh, relu, elu, silu, gelu)."""
    head_gain: float = 0.01
    """Orthogonal gain of the policy's alpha and beta heads."""
    gamma: float = 0.99
    """Discount factor of GAE."""
    lmbda: float = 0.95
    """GAE's lambda."""
    clip_epsilon: float = 0.3
    """Surrogate clipping: the ratio is clipped to [1 - eps, 1 + eps]."""
    critic_coeff: float = 0.5
    """c1, weight of the value loss."""
    clip_value: Optional[float] = 10.0
    """Value clipping, in reward units around the collection-time value; null: off."""
    entropy_coeff: float = 0.001
    """c2, weight of the entropy bonus."""
    kl_coeff: float = 0.001
    """c3, weight of the KL penalty mean((rho - 1) - log rho)."""
    loss_critic_type: CriticLoss = CriticLoss.l2
    """Value error: l2 (squared, not halved), l1 or smooth_l1."""
    optimizer: Optimizer = Optimizer.adam
    """adam (the paper) or adamw (decoupled weight decay, ``weight_decay``)."""
    weight_decay: float = 0.0
    """AdamW's decoupled weight decay per step (times the learning rate); adamw only."""
    lr: float = 3.0e-4
    """Learning rate at the first iteration."""
    lr_final: float = 1.0e-5
    """Learning rate at the last iteration with ``lr_schedule=linear``."""
    lr_schedule: LRSchedule = LRSchedule.linear
    """linear (``lr`` -> ``lr_final``), adaptive (toward ``desired_kl`` before every
    step, from ``lr``) or adaptive_update (toward it once per update, from ``lr``)."""
    desired_kl: float = 0.01
    """With an adaptive ``lr_schedule``: the KL estimate steered to (per minibatch with
    adaptive, of the whole update with adaptive_update); the rate falls when the KL is
    above twice this and rises when it is below half."""
    adaptive_lr_factor: float = 1.5
    """With an adaptive ``lr_schedule``: the factor of one change of the rate."""
    adaptive_lr_min: float = 1.0e-5
    """With an adaptive ``lr_schedule``: the lowest rate."""
    adaptive_lr_max: float = 1.0e-2
    """With an adaptive ``lr_schedule``: the highest rate."""
    target_kl: Optional[float] = None
    """Early stop (SB3): an iteration's epochs end at the first minibatch whose KL
    estimate, measured before its step, exceeds 1.5 x this (that step is not taken);
    null: every epoch runs (the paper)."""
    adam_eps: float = 1.0e-5
    """The optimiser's epsilon."""
    max_grad_norm: float = 0.5
    """Gradient-norm clipping over actor and critic parameters together."""
    epochs: int = MISSING
    """Passes over the whole batch per iteration."""
    minibatch_size: int = MISSING
    """Steps per gradient step; must divide collector.frames_per_batch."""
    grad_chunk: int = 10000
    """Samples per forward/backward pass inside a minibatch; the gradients of the chunks
    are accumulated, weighted by their size, into the minibatch's one step (same maths,
    less memory traffic); 0: the whole minibatch at once."""
    obs_norm: bool = False
    """Running observation normalisation at the input of both networks (part of the
    policy: its statistics are saved with the actor and applied wherever it acts).
    The statistics are frozen within an iteration and updated from each batch after
    its update. False (the paper): the raw observation."""
    obs_norm_clip: float = 10.0
    """With ``obs_norm``: bound on a normalised element, in standard deviations."""
    reward_scale: bool = False
    """Divide each batch's rewards by the running standard deviation of the
    discounted return (``gamma``) before GAE. False (the paper): raw rewards."""
    layer_norm: bool = False
    """A LayerNorm after every hidden linear layer of both networks."""


@dataclasses.dataclass
class CollectorConfig:
    """How experience is gathered each iteration."""

    num_envs: int = MISSING
    """Environments stepped in parallel, all workers together."""
    frames_per_batch: int = MISSING
    """Environment steps per iteration, all environments together."""
    workers: int = 0
    """Collector processes: 0 or 1 collects in the training process (see backend);
    n >= 2 uses torchrl's MultiSyncCollector, num_envs / n environments each."""
    reset_each_iteration: bool = False
    """Start fresh episodes, seeded from (seed, iteration), at every iteration: an
    iteration's data then depend only on the parameters and (seed, iteration). False
    (the paper): episodes run on across iterations, and the checkpoint holds the
    environments' state (backend fast). A resumed run repeats an uninterrupted one
    exactly either way, except with backend torchrl and False, where it restarts its
    episodes."""
    max_episode_steps: Optional[int] = None
    """Cap on a training episode (a truncation), in control steps; null: none."""
    physics_threads: int = 0
    """Threads stepping each batched env's physics (MuJoCo releases the GIL); 0: one
    per core when collecting in-process (workers <= 1), else 1 per worker."""
    backend: CollectorBackend = CollectorBackend.fast
    """fast: this package's in-process collector over the batched env (the same batches
    as torchrl's Collector, without its per-step TensorDicts; needs workers <= 1 and
    env.backend=batched). torchrl: torchrl's Collector or MultiSyncCollector."""
    rk4_from: Optional[float] = None
    """Carry-over to the paper's physics: the fraction of the run, in [0, 1], after
    which every training environment steps RK4, the first ``ceil(rk4_from *
    iterations)`` iterations stepping ``env.physics.integrator`` (a cheap one:
    ``env.physics.integrator=euler collector.rk4_from=0.7``); null: never
    (``neural_homeostat.training.integrators``)."""
    rk4_share: float = 0.0
    """Carry-over to the paper's physics: the share of the training environments, in
    [0, 1], that step RK4 throughout (the first ``round(rk4_share * num_envs)``), the
    others ``env.physics.integrator``. Both options need collector.backend=fast and
    env.backend=batched."""


@dataclasses.dataclass
class ThreadsConfig:
    """Torch intra-op threads of the training process (0: torch's default, about one
    per core). On a small or shared machine one is fastest by far: torch's threads
    spin while they wait for a core."""

    collect: int = 1
    """While collecting and evaluating (the policy sees batches of num_envs)."""
    learn: int = 1
    """For GAE and the PPO epochs."""


@dataclasses.dataclass
class EvalConfig:
    """Test runs of the current policy (SPEC 6)."""

    interval: int = MISSING
    """Evaluate after every this many iterations, and after the last one."""
    episodes: int = MISSING
    """Episodes per evaluation, run together as one batched environment."""
    max_steps: int = MISSING
    """Cap on an evaluation episode, in control steps."""
    integrator: Optional[Integrator] = Integrator.rk4
    """The integrator of the test runs: rk4, the paper's physics, whatever the
    training integrator (``env.physics.integrator``), so a run trained on a cheap
    integrator is tested, and its curve drawn, on the paper's physics; null: the
    training integrator. Everything else (experiments, rollouts) steps the
    integrator of the config it is given."""


@dataclasses.dataclass
class LoggerConfig:
    """Where metrics go besides ``metrics.csv`` and TorchRL's CSV logger (always on)."""

    tensorboard: bool = False
    """Also write TensorBoard events (needs the tensorboard package)."""
    wandb: bool = False
    """Also log to Weights & Biases (needs the wandb package)."""
    wandb_project: str = "neural_homeostat"
    """W&B project name."""
    wandb_offline: bool = False
    """Write the W&B run locally (``wandb sync`` it later) instead of streaming it."""


@dataclasses.dataclass
class CheckpointConfig:
    """``checkpoints/last.pt`` is rewritten after every iteration."""

    interval: int = 10
    """Also keep ``checkpoints/iter_NNNNN.pt`` every this many iterations (0: never)."""


@dataclasses.dataclass
class TrainConfig:
    """The whole training run (``conf/config.yaml`` picks the groups' options)."""

    env: Any = MISSING
    """The task and its fields (group ``env``: one option per registered task)."""
    reward: RewardSchema = dataclasses.field(default_factory=RewardSchema)
    """The reward (group ``reward``: shaped, homeo, biased, cartpole, food)."""
    agent: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    """The learner (group ``agent``: ppo)."""
    collector: CollectorConfig = dataclasses.field(default_factory=CollectorConfig)
    eval: EvalConfig = dataclasses.field(default_factory=EvalConfig)
    logger: LoggerConfig = dataclasses.field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = dataclasses.field(default_factory=CheckpointConfig)
    threads: ThreadsConfig = dataclasses.field(default_factory=ThreadsConfig)
    iterations: int = MISSING
    """PPO iterations (collect, then update) in the whole run."""
    seed: int = 0
    """Seeds everything: network initialisation, environments, sampling, shuffling."""
    device: Device = Device.auto
    """auto (cuda when available), cpu or cuda: where the networks run."""
    progress: bool = True
    """Show a progress bar (only on a terminal)."""
    resume: Optional[str] = None
    """A run directory to continue from its ``checkpoints/last.pt``; null: a new run."""


def register_configs() -> None:
    """Stores the schemas in Hydra's ConfigStore (idempotent): ``train_schema``, the
    primary schema, and the options of the ``env``, ``reward`` and ``agent`` groups."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    for name, schema in ENV_SCHEMAS.items():
        cs.store(group="env", name=name, node=schema)
    for name, preset in PAPER_REWARDS.items():
        cs.store(group="reward", name=name, node=reward_schema(preset))
    cs.store(group="agent", name="ppo", node=PPOConfig)
    _register_resolvers()


def _run_dir(resume: Optional[str], fresh: str, stamp: str) -> str:
    """``hydra.run.dir``: ``fresh`` for a new run; a resumed run keeps its own directory
    and Hydra's files of the resuming call go to ``<run>/resumed/<stamp>``. Either name
    gets a suffix ``_1``, ``_2``, ... if it exists already (two calls in one second)."""
    if resume in (None, "", "None", "null"):
        return unused_path(fresh)
    return unused_path(f"{resume}/resumed/{stamp}")


def _register_resolvers() -> None:
    if not OmegaConf.has_resolver("nh_run_dir"):
        OmegaConf.register_new_resolver("nh_run_dir", _run_dir)
    if not OmegaConf.has_resolver("nh_sweep_dir"):  # cached: the same in every job
        OmegaConf.register_new_resolver("nh_sweep_dir", claim_sweep_dir, use_cache=True)


# ------------------------------------------------------------------ conversions
def reward_schema(reward: RewardConfig) -> RewardSchema:
    """The ``reward`` node of a :class:`RewardConfig`."""
    values = dataclasses.asdict(reward)
    values["name"] = RewardName(values["name"])
    return RewardSchema(**values)


def reward_config(cfg: DictConfig | RewardSchema) -> RewardConfig:
    """The frozen :class:`RewardConfig` of a ``reward`` node: each field converted to
    its declared type (``name``, a :data:`RewardName`, to its string)."""
    node = OmegaConf.to_object(cfg) if isinstance(cfg, DictConfig) else cfg
    types = typing.get_type_hints(RewardConfig)
    return RewardConfig(**{f.name: types[f.name](getattr(node, f.name))
                           for f in dataclasses.fields(RewardConfig)})


def task_config(cfg: DictConfig) -> Any:
    """The task's own config dataclass (``TRPConfig``, ``ThermalConfig``) of an ``env``
    node, without ``backend``."""
    node = OmegaConf.to_object(cfg)
    base = _TASK_CONFIGS[type(node)]
    if node.name != base.name:
        raise ConfigError(f"env.name is {node.name!r} but the env option chosen is "
                          f"{base.name!r}; pick the task with env=<task>")
    return base(**{f.name: getattr(node, f.name) for f in dataclasses.fields(base)})


def unknown_keys(cfg: DictConfig, prefix: str = "") -> list[str]:
    """Keys of ``cfg`` that its schema does not declare, dotted: what ``+key=value``
    adds to a structured config (Hydra accepts it, and nothing would read it)."""
    found: list[str] = []
    schema = OmegaConf.get_type(cfg)
    declared = ({f.name for f in dataclasses.fields(schema)}
                if dataclasses.is_dataclass(schema) else None)
    for key in cfg.keys():
        if declared is not None and key not in declared:
            found.append(f"{prefix}{key}")
            continue
        node = _section(cfg, key)
        if node is not None:
            found.extend(unknown_keys(node, f"{prefix}{key}."))
    return found


def _section(cfg: DictConfig, key: str) -> DictConfig | None:
    """The config under ``cfg[key]`` if it is one to walk into: not for a value, a
    missing (``???``) or null section, or an interpolation (its target is walked where
    it is declared). Public OmegaConf only, and nothing is resolved but a section."""
    if OmegaConf.is_missing(cfg, key) or OmegaConf.is_interpolation(cfg, key):
        return None
    value = cfg[key]
    return value if isinstance(value, DictConfig) else None


def validate(cfg: DictConfig) -> None:
    """Checks what the schema's types cannot; a :class:`ConfigError` names the key."""
    unknown = sorted(unknown_keys(cfg))
    if unknown:
        raise ConfigError(f"unknown config key{'s' if len(unknown) > 1 else ''} "
                          f"{', '.join(unknown)} (added with +key=value?); "
                          "`python train.py --cfg job` lists every key")
    c, a, e = cfg.collector, cfg.agent, cfg.eval

    def positive(key: str, value: int) -> None:
        if value < 1:
            raise ConfigError(f"{key} must be >= 1, got {value}")

    positive("iterations", cfg.iterations)
    positive("collector.num_envs", c.num_envs)
    positive("collector.frames_per_batch", c.frames_per_batch)
    positive("agent.epochs", a.epochs)
    positive("agent.minibatch_size", a.minibatch_size)
    positive("eval.interval", e.interval)
    positive("eval.episodes", e.episodes)
    positive("eval.max_steps", e.max_steps)
    for key in ("collect", "learn"):
        if cfg.threads[key] < 0:
            raise ConfigError(f"threads.{key} must be >= 0, got {cfg.threads[key]}")
    if a.grad_chunk < 0:
        raise ConfigError(f"agent.grad_chunk must be >= 0, got {a.grad_chunk}")
    if c.workers < 0:
        raise ConfigError(f"collector.workers must be >= 0, got {c.workers}")
    if cfg.checkpoint.interval < 0:
        raise ConfigError(f"checkpoint.interval must be >= 0, got "
                          f"{cfg.checkpoint.interval}")
    if str(c.backend) == CollectorBackend.fast.value:
        if c.workers > 1:
            raise ConfigError(f"collector.backend=fast collects in this process; with "
                              f"collector.workers={c.workers} set collector.backend="
                              "torchrl")
        if str(cfg.env.backend) not in (EnvBackend.batched.value, EnvBackend.warp.value):
            raise ConfigError("collector.backend=fast steps the batched env; with "
                              f"env.backend={cfg.env.backend} set collector.backend="
                              "torchrl")
    if str(cfg.env.backend) == EnvBackend.warp.value:
        if str(c.backend) != CollectorBackend.fast.value:
            raise ConfigError("env.backend=warp keeps the batch on its device and is "
                              "collected by collector.backend=fast; set it")
        from neural_homeostat.envs.warp_physics import WarpUnavailableError, require_warp
        try:
            require_warp()
        except WarpUnavailableError as err:
            raise ConfigError(str(err)) from None
    workers = max(1, c.workers)
    if c.num_envs % workers:
        raise ConfigError(f"collector.num_envs ({c.num_envs}) must be a multiple of "
                          f"collector.workers ({c.workers})")
    if c.frames_per_batch % c.num_envs:
        raise ConfigError(f"collector.frames_per_batch ({c.frames_per_batch}) must be a "
                          f"multiple of collector.num_envs ({c.num_envs})")
    if c.frames_per_batch % a.minibatch_size:
        raise ConfigError(f"agent.minibatch_size ({a.minibatch_size}) must divide "
                          f"collector.frames_per_batch ({c.frames_per_batch})")
    _check_carry_over(cfg)
    if c.max_episode_steps is not None and c.max_episode_steps < 1:
        raise ConfigError(f"collector.max_episode_steps must be >= 1 or null, got "
                          f"{c.max_episode_steps}")
    if not 0.0 < a.gamma <= 1.0:
        raise ConfigError(f"agent.gamma must lie in (0, 1], got {a.gamma}")
    if not 0.0 <= a.lmbda <= 1.0:
        raise ConfigError(f"agent.lmbda must lie in [0, 1], got {a.lmbda}")
    for key in ("lr", "lr_final", "adam_eps", "max_grad_norm", "clip_epsilon",
                "obs_norm_clip", "desired_kl", "adaptive_lr_min", "adaptive_lr_max"):
        if not a[key] > 0:
            raise ConfigError(f"agent.{key} must be > 0, got {a[key]}")
    if a.target_kl is not None and not a.target_kl > 0:
        raise ConfigError(f"agent.target_kl must be > 0 or null, got {a.target_kl}")
    if not a.adaptive_lr_factor > 1:
        raise ConfigError(f"agent.adaptive_lr_factor must be > 1, got "
                          f"{a.adaptive_lr_factor}")
    if (str(a.lr_schedule) in ADAPTIVE_SCHEDULES
            and not a.adaptive_lr_min <= a.lr <= a.adaptive_lr_max):
        raise ConfigError(f"agent.lr ({a.lr}) must lie in [agent.adaptive_lr_min, "
                          f"agent.adaptive_lr_max] ([{a.adaptive_lr_min}, "
                          f"{a.adaptive_lr_max}]) with agent.lr_schedule="
                          f"{a.lr_schedule}")
    if a.weight_decay < 0:
        raise ConfigError(f"agent.weight_decay must be >= 0, got {a.weight_decay}")
    if a.weight_decay > 0 and str(a.optimizer) != Optimizer.adamw.value:
        raise ConfigError(f"agent.weight_decay={a.weight_decay} needs "
                          "agent.optimizer=adamw (adam's weight decay is not decoupled)")
    _check_finite(cfg)
    try:
        check_seed(cfg.seed)
    except (TypeError, ValueError) as err:
        raise ConfigError(str(err)) from None
    try:
        reward_config(cfg.reward)
    except ValueError as err:
        raise ConfigError(f"reward: {err}") from None
    try:
        validate_config(task_config(cfg.env), prefix="env.")
    except TypeError as err:
        raise ConfigError(f"env: {err}") from None
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _check_carry_over(cfg: DictConfig) -> None:
    """``collector.rk4_from`` and ``rk4_share`` lie in [0, 1] and, when set, the
    fast collector steps the batched env (whose slots can change integrator)."""
    c = cfg.collector
    if c.rk4_from is not None and not 0.0 <= c.rk4_from <= 1.0:
        raise ConfigError(f"collector.rk4_from must lie in [0, 1] or be null, got "
                          f"{c.rk4_from}")
    if not 0.0 <= c.rk4_share <= 1.0:
        raise ConfigError(f"collector.rk4_share must lie in [0, 1], got {c.rk4_share}")
    if (c.rk4_from is not None or c.rk4_share > 0) and (
            str(c.backend) != CollectorBackend.fast.value
            or str(cfg.env.backend) != EnvBackend.batched.value):
        raise ConfigError("collector.rk4_from and collector.rk4_share switch the "
                          "integrator of the batched env's slots: they need "
                          "collector.backend=fast and env.backend=batched")


_OWN_CHECKS = ("env", "reward")
"""Sections whose values their own dataclasses check (the task config, RewardConfig)."""


def _check_finite(cfg: DictConfig, prefix: str = "") -> None:
    """Every float of ``cfg`` outside :data:`_OWN_CHECKS` is finite (``agent.lr=nan``
    or ``inf`` is refused); a :class:`ConfigError` names the key."""
    for key in cfg.keys():
        if (not prefix and key in _OWN_CHECKS) or OmegaConf.is_missing(cfg, key):
            continue
        value = cfg[key]
        if isinstance(value, DictConfig):
            _check_finite(value, f"{prefix}{key}.")
        elif isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{prefix}{key} must be finite, got {value}")


__all__ = ["ADAPTIVE_SCHEDULES", "Activation", "CheckpointConfig", "CollectorBackend",
           "CollectorConfig", "ConfigError", "CriticLoss", "Device", "ENV_SCHEMAS",
           "EnvBackend", "EvalConfig", "Integrator", "LRSchedule", "LoggerConfig",
           "Optimizer",
           "PPOConfig", "RewardName", "RewardSchema",
           "ThreadsConfig", "TrainConfig", "env_schema", "register_configs",
           "reward_config", "reward_schema", "task_config", "unknown_keys", "validate"]
