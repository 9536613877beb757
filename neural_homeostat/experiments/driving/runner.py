"""Stepping a trained policy through a batched environment, and recording what happens.

:class:`Stepper` is the loop every experiment shares: act, step, look at the step,
then reset the environments that ended (and any others the experiment wants restarted,
e.g. a clamping trial that ate). Between steps the experiment may edit the world
(move the walker or the food) and call :meth:`Stepper.refresh` so the policy sees the
edit. :func:`record` runs the loop for a fixed number of steps and keeps, per step and
environment, the quantities the figures need.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import step_mdp

from neural_homeostat.envs import specs
from neural_homeostat.envs.factory import to_env_action


class Stepper:
    """Steps ``policy`` in ``env`` (a transformed batched env, actions in [0, 1])."""

    def __init__(self, env: TransformedEnv, policy: Callable[[TensorDictBase],
                                                             TensorDictBase]) -> None:
        self.env = env
        self.base = env.base_env
        self.policy = policy
        self.n = int(env.batch_size[0])
        self.n_motors = int(self.base.task.n_motors)
        self.td: TensorDictBase = env.reset()
        self.last: TensorDictBase | None = None

    @property
    def observation(self) -> torch.Tensor:
        """What the policy reads now, ``(n, obs_dim)``."""
        return self.td.get(specs.OBSERVATION)

    @torch.no_grad()
    def step(self) -> TensorDictBase:
        """One control step of every environment; returns the step's ``"next"`` data.

        After the call the environment holds the post-step state (nothing was reset yet):
        read positions and temperatures now, then call :meth:`advance`.
        The returned data also holds ``"action"``, the action in the env's [-1, 1].
        """
        td = self.policy(self.td)
        td = self.env.step(td)
        self.last = td
        nxt = td.get("next").clone(False)
        nxt.set("action", to_env_action(td.get("action")))
        return nxt

    def torso_xy(self) -> np.ndarray:
        """Torso positions ``(n, 2)`` in metres."""
        return np.stack([d.qpos[:2] for d in self.base.data])

    def advance(self, restart: np.ndarray | None = None) -> np.ndarray:
        """Moves to the next step; resets environments that ended or are in ``restart``.

        Returns the mask of environments that start a new episode.
        """
        td = step_mdp(self.last, keep_other=True, exclude_action=True)
        mask = td.get("done").reshape(self.n).numpy().copy()
        if restart is not None:
            mask |= np.asarray(restart, dtype=bool)
        if mask.any():
            td.set("_reset", torch.from_numpy(mask).reshape(self.n, 1))
            td = self.env.reset(td)
            td.pop("_reset", None)
        self.td = td
        return mask

    def refresh(self) -> None:
        """Re-reads every observation after the world was edited between steps.

        The base env's fresh observations go through the env's transforms as data
        (``transform(td)``, TorchRL's public ``forward``), which applies each
        transform's ``_apply_transform`` to its keys: for the transforms the
        experiments use (the clamp; the action and heat transforms touch no
        observation) that is what a reset applies, so the policy sees the edited world
        as it would after a reset. Keys the observation lacks are tolerated.
        """
        fresh = self.base.observe()
        with torch.no_grad():
            self.env.transform.set_missing_tolerance(True)
            try:
                fresh = self.env.transform(fresh)
            finally:
                self.env.transform.set_missing_tolerance(False)
        for key in fresh.keys():
            self.td.set(key, fresh.get(key))


def record(env: TransformedEnv, policy, steps: int, bar=None) -> dict[str, np.ndarray]:
    """Runs ``steps`` control steps and returns per-step arrays, axis 0 time, axis 1 env.

    Environments that end are reset and keep going; ``done`` marks the step that ended
    an episode (row t is the state after step t, before any reset).

    Keys: ``interoception`` (T, N, k), the true state; ``observed`` (T, N, k), the
    interoception the policy read when it chose action t (clamped, if clamped);
    ``torso_xy`` (T, N, 2) in metres; ``eaten`` (T, N, n_kinds); ``action`` (T, N, A)
    in [-1, 1]; ``motor_rms`` (T, N), the root mean square of the motor actions;
    ``reward`` (T, N); ``done`` and ``physics_error`` (T, N); and, for the thermal
    task, ``temperature_celsius`` (T, N).
    """
    stepper = Stepper(env, policy)
    base, n = stepper.base, stepper.n
    k = int(base.observation_spec[specs.INTEROCEPTION].shape[-1])
    thermal = hasattr(base.body.definition, "temperature_celsius")
    rows: dict[str, list] = {key: [] for key in (
        "interoception", "observed", "torso_xy", "eaten", "action", "reward", "done",
        "physics_error")}
    if thermal:
        rows["temperature_celsius"] = []
    for _ in range(steps):
        rows["observed"].append(stepper.observation[:, -k:].numpy().copy())
        nxt = stepper.step()
        rows["interoception"].append(nxt.get(specs.INTEROCEPTION).numpy())
        rows["torso_xy"].append(stepper.torso_xy())
        rows["eaten"].append(nxt.get(specs.EATEN).numpy().astype(np.int16))
        rows["action"].append(nxt.get("action").numpy())
        rows["reward"].append(nxt.get("reward").reshape(n).numpy())
        rows["done"].append(nxt.get("done").reshape(n).numpy())
        rows["physics_error"].append(nxt.get(specs.PHYSICS_ERROR).reshape(n).numpy())
        if thermal:
            rows["temperature_celsius"].append(base.body.temperature_celsius().copy())
        stepper.advance()
        if bar is not None:
            bar.update(1)
    out = {key: np.stack(value) for key, value in rows.items()}
    motors = out["action"][..., :stepper.n_motors].astype(np.float64)
    out["motor_rms"] = np.sqrt(np.mean(motors ** 2, axis=-1)).astype(np.float32)
    return out


def first_episode_mask(done: np.ndarray) -> np.ndarray:
    """``(T, N)`` mask of the steps that belong to each environment's first episode."""
    ended_before = np.cumsum(done, axis=0) - done
    return ended_before == 0


__all__ = ["Stepper", "first_episode_mask", "record"]
