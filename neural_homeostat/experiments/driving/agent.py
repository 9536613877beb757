"""A trained agent read back from a run: its policy, and the environment it was trained in.

``load_agent(path)`` accepts a checkpoint file (``<run>/checkpoints/last.pt`` or an
``iter_NNNNN.pt``), a run directory or its ``checkpoints/`` folder, or a policy file
written by :func:`save_policy` (the actor and the run's config only, a few hundred kB:
what the package's pretrained agents are). The returned
:class:`Agent` rebuilds the task, reward and networks from the resolved config stored
in the checkpoint, so an experiment runs the policy in the world it learned in; the
experiment may change a few task fields (e.g. ``n_red=6`` for the clamping trials)
that leave the observation's size alone. An agent of another task, or whose policy
reads another number of observation values than its environment gives, is refused
with an :class:`AgentError` that says which.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from neural_homeostat import training
from neural_homeostat.envs.factory import make_env, to_env_action
from neural_homeostat.homeostasis.observation import ObservationLayout
from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.registry import validate_config
from neural_homeostat.runs.layout import CHECKPOINTS

EXPLORATION = {"random": ExplorationType.RANDOM, "mean": ExplorationType.DETERMINISTIC,
               "mode": ExplorationType.MODE}
"""How the policy picks actions: ``random`` samples the Beta (the paper's test runs),
``mean`` takes its mean, ``mode`` its mode."""


class AgentError(ValueError):
    """A checkpoint that cannot drive the requested experiment (one-line message)."""


def save_policy(checkpoint: str | Path, path: str | Path,
                provenance: Mapping[str, Any]) -> Path:
    """Writes the actor of a run's checkpoint, with the parts of its config that
    rebuild its task, reward and networks, to ``path`` (no critic, optimiser or
    environment state). ``provenance`` (run, command, frames, test episode length,
    ...) is stored with it and comes back as :attr:`Agent.provenance`."""
    return training.write_policy_file(_read(resolve_checkpoint(checkpoint)), path,
                                      provenance)


def _read(source: Path) -> dict[str, Any]:
    """A checkpoint's or a policy file's payload."""
    try:
        policy = training.read_policy_file(source)
        if policy is not None:
            return policy
        return training.load_checkpoint(source)
    except (ValueError, training.CheckpointError) as err:
        raise AgentError(str(err)) from None


def resolve_checkpoint(path: str | Path) -> Path:
    """The checkpoint file behind ``path`` (a file, a run directory or its checkpoints/)."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        last = training.LAST_CHECKPOINT
        for candidate in (training.checkpoint_dir(path) / last, path / last):
            if candidate.is_file():
                return candidate
        raise AgentError(f"no checkpoint in {path} (expected "
                         f"{training.checkpoint_dir(path) / last})")
    raise AgentError(f"no such checkpoint or run directory: {path}")


def exploration_type(name: str) -> ExplorationType:
    if name not in EXPLORATION:
        raise AgentError(f"unknown exploration {name!r}; choose one of "
                         f"{sorted(EXPLORATION)}")
    return EXPLORATION[name]


class ExplorationPolicy(TensorDictModuleBase):
    """The actor acting under a fixed exploration type, whatever the caller's context."""

    def __init__(self, actor: TensorDictModuleBase, exploration: str = "random") -> None:
        super().__init__()
        self.actor = actor
        self.kind = exploration_type(exploration)
        self.in_keys = list(actor.in_keys)
        self.out_keys = list(actor.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        with set_exploration_type(self.kind):
            return self.actor(tensordict)


@dataclasses.dataclass
class Agent:
    """A trained policy and the environment configuration of its run."""

    actor: TensorDictModuleBase
    """The Beta actor: reads ``"observation"``, writes ``"action"`` in [0, 1]."""
    task: str
    """Task name: ``trp`` or ``thermal``."""
    reward: RewardConfig
    """The run's reward (death semantics included)."""
    task_config: Any
    """The run's task config dataclass (``TRPConfig`` or ``ThermalConfig``)."""
    obs_dim: int
    action_dim: int
    source: Path
    """The checkpoint file."""
    iteration: int
    """PPO iterations completed when the checkpoint was written."""
    config: dict[str, Any]
    """The run's whole resolved config (env, reward and agent for a policy file)."""
    provenance: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Where a policy file's agent came from (empty for a checkpoint)."""

    @property
    def name(self) -> str:
        """A short label: the run directory's name."""
        parent = self.source.parent
        run = parent.parent if parent.name == CHECKPOINTS else parent
        return run.name

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(self.task_config.food_kinds)

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return tuple(self.task_config.interoception_names)

    @property
    def n_intero(self) -> int:
        return len(self.task_config.interoception_names)

    def make_env(self, num_envs: int, seed: int, max_episode_steps: int | None = None,
                 transforms: Sequence[Transform] = (), **overrides: Any
                 ) -> TransformedEnv:
        """A batched env of the agent's task (actions in [0, 1]) with ``transforms``.

        ``overrides`` change task fields for this experiment; one that changes the
        observation's size is refused.
        """
        env = make_env(self.task, self.reward, num_envs=num_envs, seed=seed,
                       max_episode_steps=max_episode_steps, task_overrides=overrides,
                       backend="batched", config=self.task_config)
        size = int(env.observation_spec["observation"].shape[-1])
        actions = int(env.action_spec.shape[-1])
        if size != self.obs_dim or actions != self.action_dim:
            env.close()
            raise AgentError(f"{self.source}: the policy reads {self.obs_dim} observation "
                             f"values and acts on {self.action_dim}, but the {self.task} "
                             f"environment with {overrides or 'its config'} has {size} "
                             f"and {actions}")
        for t in transforms:
            env.append_transform(t)
        env.set_seed(seed)
        return env

    def policy(self, exploration: str = "random") -> ExplorationPolicy:
        """The actor as a TensorDict module acting with ``exploration``."""
        return ExplorationPolicy(self.actor, exploration)

    def composer_policy(self, seed: int = 0, exploration: str = "random"
                        ) -> Callable[[Mapping[str, np.ndarray]], np.ndarray]:
        """A function from a composer observation dict to an action in [-1, 1].

        Samples draw from a torch generator state of their own, seeded by ``seed``, so
        the caller's global random state is left alone.
        """
        kind = exploration_type(exploration)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            state = [torch.get_rng_state()]
        actor, obs_dim, source = self.actor, self.obs_dim, self.source

        @torch.no_grad()
        def act(observation: Mapping[str, np.ndarray]) -> np.ndarray:
            obs = np.asarray(observation["observation"], dtype=np.float32).reshape(-1)
            if obs.shape[0] != obs_dim:
                raise AgentError(f"{source}: the policy reads {obs_dim} observation "
                                 f"values, this environment gives {obs.shape[0]}")
            with torch.random.fork_rng(devices=[]):
                torch.set_rng_state(state[0])
                with set_exploration_type(kind):
                    td = actor(TensorDict({"observation": torch.from_numpy(obs)}, []))
                state[0] = torch.get_rng_state()
            return to_env_action(td["action"].double().numpy())

        return act


def load_agent(path: str | Path, task: str | None = None) -> Agent:
    """Reads a trained agent from a checkpoint file or a run directory.

    Args:
      path: ``<run>``, ``<run>/checkpoints`` or a checkpoint file.
      task: the task the caller needs (``trp``, ``thermal``); None accepts either.

    Raises:
      AgentError: no checkpoint there, an unreadable one, one trained on another task,
        or one whose policy does not fit its own environment's observation.
    """
    source = resolve_checkpoint(path)
    state = _read(source)
    config = state["config"]
    env_node = config.get("env") or {}
    trained_on = env_node.get("name")
    if trained_on not in training.ENV_SCHEMAS:
        raise AgentError(f"{source}: unknown task {trained_on!r} in the checkpoint's config")
    if task is not None and task != trained_on:
        raise AgentError(f"{source} is an agent of the {trained_on!r} task, not of "
                         f"{task!r}")
    try:
        env_cfg = OmegaConf.merge(OmegaConf.structured(training.ENV_SCHEMAS[trained_on]),
                                  env_node)
        task_config = training.task_config(env_cfg)
        validate_config(task_config)
        reward = training.reward_config(OmegaConf.merge(
            OmegaConf.structured(training.RewardSchema), config["reward"]))
    except Exception as err:  # OmegaConf and the task config raise several types
        raise AgentError(f"{source}: the checkpoint's config does not describe a task "
                         f"({str(err).splitlines()[0]})") from None
    obs_dim = ObservationLayout.of(task_config).size
    try:
        reads, action_dim = training.policy_sizes(state[training.ACTOR])
    except ValueError as err:
        raise AgentError(str(err)) from None
    if reads != obs_dim:
        raise AgentError(f"{source}: the policy reads {reads} observation values but the "
                         f"{trained_on} task of its config gives {obs_dim}; the checkpoint "
                         f"does not belong to this config")
    try:
        actor = training.read_policy(state)
    except ValueError as err:
        raise AgentError(f"{source}: {err}") from None
    return Agent(actor=actor, task=trained_on, reward=reward, task_config=task_config,
                 obs_dim=obs_dim, action_dim=action_dim, source=source,
                 iteration=int(state["iteration"]), config=config,
                 provenance=dict(state.get("provenance") or {}))


def load_agents(paths: str | Sequence[str], task: str | None = None) -> list[Agent]:
    """Several agents (a comma-separated string or a list); all of one task."""
    if isinstance(paths, str):
        paths = [p for p in paths.split(",") if p.strip()]
    if not paths:
        raise AgentError("no agent given: run=PATH[,PATH...]")
    agents = [load_agent(p.strip(), task=task) for p in paths]
    tasks = sorted({a.task for a in agents})
    if len(tasks) > 1:
        raise AgentError(f"the agents belong to different tasks ({', '.join(tasks)})")
    return agents


__all__ = ["Agent", "AgentError", "EXPLORATION", "ExplorationPolicy",
           "exploration_type", "load_agent", "load_agents", "resolve_checkpoint",
           "save_policy"]
