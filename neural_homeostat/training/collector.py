"""The fast in-process collector: the batched env and the Beta policy, no per-step
TensorDicts.

TorchRL's :class:`~torchrl.collectors.Collector` builds, validates, copies and stacks
TensorDicts at every step. :class:`BatchCollector` drives
:meth:`~neural_homeostat.envs.batched.BatchedHomeostatEnv.step_arrays` and the actor's
own network directly, writes every step into preallocated tensors, and returns the
batch torchrl's Collector would return: the same keys, shapes and dtypes and, for the
same seeds and the same torch random state, the same values (a test holds the two to
exact equality, resets included). With the paper's 10 environments on 2 cores it
collects about 1.1 x as fast as torchrl's Collector over the same env.

The physics of a step runs in the env's physics threads (MuJoCo releases the GIL);
the policy, the homeostat and the bookkeeping run in this thread, vectorised over the
batch. Per step this thread pays per operation, not per number (10 rows are tiny), so
the loop keeps operations few: the network without module dispatch
(:meth:`~neural_homeostat.agents.models.BetaPolicyNet.direct`), the Beta's sample and
log-prob in one call without distribution objects
(:func:`~neural_homeostat.agents.beta.sample_with_log_prob`), and, for a numpy env,
``torch.inference_mode`` (no autograd bookkeeping per operation), the action mapped to
[-1, 1] in numpy and writes through numpy views of the preallocated batch. Each gives
the same values as the general path (tests hold them to it);
``neural_homeostat/diagnostics/profile_step.py`` prints the split of one step. (Splitting the batch into
groups whose physics overlaps the other groups' policy was measured slower than this
on a 2-core machine, and it would change the shapes the policy's float32 kernels see,
hence their rounding, and the random stream, so it is not offered; docs/performance.md,
"Measured figures", gives the numbers.)
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import ProbabilisticTensorDictSequential
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType

from neural_homeostat.agents.beta import IndependentBeta, sample_with_log_prob
from neural_homeostat.envs import specs
from neural_homeostat.envs.batched import BatchedHomeostatEnv
from neural_homeostat.envs.factory import UnitBoxActions, to_env_action

_OBS_KEYS = (specs.OBSERVATION, specs.INTEROCEPTION, specs.EATEN, specs.PHYSICS_ERROR,
             specs.STEP_COUNT)
_DONE_KEYS = ("done", "terminated", "truncated")
_NEXT_KEYS = (*_OBS_KEYS, "reward", *_DONE_KEYS)


def _is_batched(env) -> bool:
    """A batched env: the CPU one, or one that keeps its arrays on a device (it says so
    with ``on_device = True`` and takes and returns torch tensors in ``step_arrays``)."""
    return isinstance(env, BatchedHomeostatEnv) or getattr(type(env), "on_device", False)


def _unwrap(env) -> tuple[BatchedHomeostatEnv, bool]:
    """The batched env under ``env``, and whether the policy acts in the unit box."""
    if _is_batched(env):
        return env, bool(getattr(env, "unit_actions", False))
    if isinstance(env, TransformedEnv) and _is_batched(env.base_env):
        transforms = list(env.transform) if hasattr(env.transform, "__iter__") else [
            env.transform]
        if len(transforms) == 1 and isinstance(transforms[0], UnitBoxActions):
            return env.base_env, True
    raise ValueError("the fast collector steps a BatchedHomeostatEnv, optionally "
                     "under one UnitBoxActions; use collector.backend=torchrl for "
                     f"any other env (got {type(env).__name__})")


def _policy_parts(policy) -> tuple[torch.nn.Module, type, dict, list[str]]:
    """(network, distribution class, its kwargs, its parameter names) of a TorchRL
    probabilistic actor made of one TensorDictModule and one probabilistic module."""
    if isinstance(policy, ProbabilisticTensorDictSequential) and len(policy.module) == 2:
        net_module, dist_module = policy.module
        if (list(net_module.in_keys) == [specs.OBSERVATION]
                and list(net_module.out_keys) == list(dist_module.in_keys)):
            names = list(getattr(dist_module, "dist_keys", dist_module.in_keys))
            return (net_module.module, dist_module.distribution_class,
                    dict(dist_module.distribution_kwargs or {}), names)
    raise ValueError("the fast collector needs an actor of the form make_actor builds "
                     "(observation -> distribution parameters -> action); use "
                     "collector.backend=torchrl for another policy")


def _numpy(tensor: torch.Tensor) -> np.ndarray:
    """A CPU tensor's numpy view."""
    return tensor.numpy()


def _same(array: np.ndarray) -> np.ndarray:
    return array


class BatchCollector:
    """Collects ``frames_per_batch`` steps per :meth:`next` from one batched env.

    Args:
      env: a :class:`~neural_homeostat.envs.batched.BatchedHomeostatEnv`, bare or under
        the one ``UnitBoxActions`` that :func:`~neural_homeostat.envs.factory.make_env`
        adds (the policy then acts in [0, 1]).
      policy: the actor from :func:`~neural_homeostat.agents.make_actor`.
      frames_per_batch: steps per batch, all environments together; a multiple of the
        number of environments (asserted; ``training.config.validate`` gives the
        command line's error).
      policy_device: where the policy runs (default: where its parameters are).
      storing_device: where the batch is stored (default: ``policy_device``).
      exploration_type: ``RANDOM`` samples actions, ``DETERMINISTIC`` takes the mean
        and ``MODE`` the mode.

    Batches have batch size ``[num_envs, frames_per_batch / num_envs]`` and the keys of
    torchrl's Collector: the observation keys, ``action``, ``alpha``, ``beta``,
    ``action_log_prob``, ``done``/``terminated``/``truncated`` (always False at the
    root), ``("collector", "traj_ids")`` and, under ``"next"``, the observation keys,
    ``reward`` and the done flags. Done environments are reset between steps.
    """

    def __init__(self, env, policy, frames_per_batch: int, *,
                 policy_device: torch.device | str | None = None,
                 storing_device: torch.device | str | None = None,
                 exploration_type: ExplorationType = ExplorationType.RANDOM) -> None:
        self.env = env
        self._base, self._unit_actions = _unwrap(env)
        self._net, self._dist_cls, self._dist_kwargs, self._dist_names = _policy_parts(
            policy)
        self.policy = policy
        n = self._base.num_envs
        # The rule and its error line are training.config.validate's; this guards
        # other callers' arithmetic only.
        assert frames_per_batch >= n and frames_per_batch % n == 0, (
            f"frames_per_batch ({frames_per_batch}) is not a positive multiple of "
            f"num_envs ({n}); see training.config.validate")
        if exploration_type not in (ExplorationType.RANDOM,
                                    ExplorationType.DETERMINISTIC, ExplorationType.MODE):
            raise ValueError(f"unsupported exploration type {exploration_type}")
        self.num_envs = n
        self.frames_per_batch = int(frames_per_batch)
        self.steps_per_batch = self.frames_per_batch // n
        if policy_device is None:
            policy_device = next(self._net.parameters()).device
        self.policy_device = torch.device(policy_device)
        self.storing_device = torch.device(storing_device or self.policy_device)
        self.exploration_type = exploration_type
        self._on_device = bool(getattr(type(self._base), "on_device", False))
        # The network without nn.Module's call machinery where it offers that, and
        # sampling with its log-prob in one call for the Beta policy.
        self._forward = getattr(self._net, "direct", self._net)
        self._fused_beta = (self._dist_cls is IndependentBeta
                            and exploration_type is ExplorationType.RANDOM
                            and set(self._dist_kwargs) <= {"eps"})
        # Batches on the CPU are written through numpy views of their tensors (a
        # numpy row write costs a fraction of a torch indexed copy).
        self._numpy_writes = (not self._on_device and self.storing_device.type == "cpu"
                              and self.policy_device.type == "cpu")
        # An env on a device keeps the trajectory ids and their counter there (a
        # 0-d tensor), so that the loop never reads the device back to the host.
        self._ids_device = (torch.device(self._base.device) if self._on_device
                            else torch.device("cpu"))
        self._next_traj = (torch.zeros((), dtype=torch.int64, device=self._ids_device)
                           if self._on_device else 0)
        self._traj_ids = torch.zeros(n, dtype=torch.int64, device=self._ids_device)
        self._root: dict[str, np.ndarray] = {}
        self.reset()

    # ------------------------------------------------------------ collector API
    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        """Seeds the environments (as torchrl's Collector does)."""
        return self.env.set_seed(seed, static_seed=static_seed)

    def reset(self) -> None:
        """Resets every environment; each starts a new trajectory id."""
        self._base.reset_slots()
        self._root = self._base.observation_arrays()
        self._traj_ids = self._new_traj_ids(self.num_envs)

    def env_state(self) -> dict:
        """The environments' state and the trajectory ids (for an exact resume)."""
        return {"env": self._base.env_state(), "traj_ids": self._traj_ids.cpu().clone(),
                "next_traj": int(self._next_traj)}

    def load_env_state(self, state: dict) -> None:
        """Continues from :meth:`env_state`: the next batch is the one the saved
        collector would have collected next (for the same policy and torch state)."""
        self._base.load_env_state(state["env"])
        self._traj_ids = state["traj_ids"].to(self._ids_device, copy=True)
        self._next_traj = int(state["next_traj"])
        if self._on_device:
            self._next_traj = torch.tensor(self._next_traj, dtype=torch.int64,
                                           device=self._ids_device)
        self._root = self._base.observation_arrays()

    def set_slot_integrators(self, names: list[str]) -> None:
        """Steps environment ``i`` with integrator ``names[i]`` from the next step on
        (the batched env's :meth:`~neural_homeostat.envs.batched.BatchedHomeostatEnv.
        set_slot_integrators`; the recipe's carry-over options)."""
        setter = getattr(self._base, "set_slot_integrators", None)
        if setter is None:
            raise ValueError(f"{type(self._base).__name__} steps one integrator for "
                             "every environment")
        setter(names)

    def update_policy_weights_(self, *args, **kwargs) -> None:
        """Nothing to do: the collector uses the training process's policy itself."""

    def shutdown(self, raise_on_error: bool = True) -> None:
        """Closes the env (and its physics threads)."""
        self.env.close(raise_if_closed=raise_on_error)

    def __iter__(self) -> Iterator[TensorDict]:
        while True:
            yield self.next()

    def _new_traj_ids(self, count: int) -> torch.Tensor:
        if self._on_device:
            ids = self._next_traj + torch.arange(count, device=self._ids_device)
        else:
            ids = torch.arange(self._next_traj, self._next_traj + count)
        self._next_traj += count
        return ids

    # -------------------------------------------------------------- the loop
    def _act(self, obs: np.ndarray) -> tuple[torch.Tensor, ...]:
        """(policy action in its own space, env action as numpy, alpha, beta, log-prob).
        Called without autograd (:meth:`next`)."""
        if self._on_device:
            o = torch.as_tensor(obs).to(self.policy_device)
        else:  # a numpy array: its tensor view, moved only if the policy lives elsewhere
            o = torch.from_numpy(obs)
            if self.policy_device.type != "cpu":
                o = o.to(self.policy_device)
        params = self._forward(o)
        if self._fused_beta:
            action, log_prob = self._sample_with_log_prob(*params)
        else:
            dist = self._dist_cls(**dict(zip(self._dist_names, params)),
                                  **self._dist_kwargs)
            if self.exploration_type is ExplorationType.RANDOM:
                action = dist.sample()
            elif self.exploration_type is ExplorationType.DETERMINISTIC:
                action = dist.deterministic_sample
            else:
                action = dist.mode
            log_prob = dist.log_prob(action)
        # For a numpy env, 2a - 1 in numpy: the same float32 operations as in torch,
        # so the same bits, at a fraction of two torch calls' overhead.
        env_action = action if self._on_device else action.cpu().numpy()
        if self._unit_actions:
            env_action = to_env_action(env_action)
        return action, env_action, *params, log_prob

    def _sample_with_log_prob(self, alpha: torch.Tensor, beta: torch.Tensor
                              ) -> tuple[torch.Tensor, torch.Tensor]:
        """The Beta policy's sample and log-prob, as its distribution would give them."""
        return sample_with_log_prob(alpha, beta, **self._dist_kwargs)

    def _allocate(self) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        n, t, dev = self.num_envs, self.steps_per_batch, self.storing_device
        obs_specs = self._base.observation_spec
        shapes = {k: (tuple(obs_specs[k].shape[1:]), obs_specs[k].dtype)
                  for k in _OBS_KEYS}
        d = self._base.action_dim
        root = {k: torch.empty((n, t, *s), dtype=dt, device=dev)
                for k, (s, dt) in shapes.items()}
        for key in _DONE_KEYS:
            root[key] = torch.zeros((n, t, 1), dtype=torch.bool, device=dev)
        for key in ("action", *self._dist_names):
            root[key] = torch.empty((n, t, d), dtype=torch.float32, device=dev)
        root["action_log_prob"] = torch.empty((n, t), dtype=torch.float32, device=dev)
        root["traj_ids"] = torch.empty((n, t), dtype=torch.int64, device=dev)
        nxt = {k: torch.empty((n, t, *s), dtype=dt, device=dev)
               for k, (s, dt) in shapes.items()}
        nxt["reward"] = torch.empty((n, t, 1), dtype=torch.float32, device=dev)
        for key in _DONE_KEYS:
            nxt[key] = torch.empty((n, t, 1), dtype=torch.bool, device=dev)
        return root, nxt

    def next(self) -> TensorDict:
        """Collects one batch (``frames_per_batch`` steps)."""
        root_buf, next_buf = self._allocate()
        # Inference mode skips autograd's bookkeeping per operation (the same kernels,
        # so the same values). Not for an env that keeps tensors of its own: those it
        # made here could not be updated in place outside inference mode.
        # An env on a device checks the batch's actions once, at its end (a check
        # per step would wait for the device at every step).
        checks = (getattr(self._base, "deferred_checks", None) if self._on_device
                  else None)
        with torch.no_grad() if self._on_device else torch.inference_mode():
            with checks() if checks is not None else contextlib.nullcontext():
                self._collect(root_buf, next_buf)
        traj = root_buf.pop("traj_ids")
        batch = TensorDict(root_buf, batch_size=[self.num_envs, self.steps_per_batch],
                           device=None)
        batch.set("next", TensorDict(next_buf, batch_size=batch.batch_size))
        batch.set("collector", TensorDict({"traj_ids": traj},
                                          batch_size=batch.batch_size))
        return batch

    def _collect(self, root_buf: dict, next_buf: dict) -> None:
        base = self._base
        if self._numpy_writes:
            root_buf = {k: v.numpy() for k, v in root_buf.items()}
            next_buf = {k: v.numpy() for k, v in next_buf.items()}
            policy_out, env_out = _numpy, _same
        else:
            policy_out = env_out = torch.as_tensor
        root_obs = [(key, root_buf[key]) for key in _OBS_KEYS]
        policy_keys = ("action", *self._dist_names, "action_log_prob")
        policy_bufs = [root_buf[key] for key in policy_keys]
        traj_buf = root_buf["traj_ids"]
        next_keys = [(key, next_buf[key]) for key in _NEXT_KEYS]
        for t in range(self.steps_per_batch):
            root = self._root
            action, env_action, *params, log_prob = self._act(root[specs.OBSERVATION])
            for key, buf in root_obs:
                buf[:, t] = env_out(root[key])
            for buf, value in zip(policy_bufs, (action, *params, log_prob)):
                buf[:, t] = policy_out(value)
            traj_buf[:, t] = policy_out(self._traj_ids)
            out = base.step_arrays(env_action)
            for key, buf in next_keys:
                buf[:, t] = env_out(out[key])
            self._root = self._after_step(out)

    def _after_step(self, out: dict) -> dict:
        """Resets the environments that are done; the next step's root observation
        (torchrl's step_and_maybe_reset, and its new trajectory ids in env order)."""
        done = out["done"][:, 0]
        if self._on_device:
            return self._after_step_on_device(done)
        if not done.any():
            return out
        self._base.reset_slots(done)
        self._traj_ids[torch.as_tensor(done, device=self._traj_ids.device)] = (
            self._new_traj_ids(int(done.sum())))
        return self._base.observation_arrays()

    def _after_step_on_device(self, done: torch.Tensor) -> dict:
        """:meth:`_after_step` without reading the device: every step resets the
        environments where ``done`` holds (a masked reset, none when none is done)
        and gives the i-th of them in env order the id ``next + i`` (a cumulative
        sum), as the host path does."""
        self._base.reset_slots(done)
        count = torch.cumsum(done.to(self._ids_device), 0)
        self._traj_ids = torch.where(done.to(self._ids_device),
                                     self._next_traj + count - 1, self._traj_ids)
        self._next_traj = self._next_traj + count[-1]
        return self._base.observation_arrays()
