"""Interventions on a running agent, as TorchRL transforms of the batched environment.

- :class:`ClampInteroception` overwrites what the *policy* reads of its internal state
  (the last ``k`` entries of ``"observation"``) with fixed values, per environment and
  per variable. The true internal state (``"interoception"``) keeps its own dynamics
  inside the environment and alone decides death: the clamp changes the agent's
  belief, not its body.
- :class:`HeatPerturbation` adds heat to (or removes it from) the body of the thermal
  task when an environment's episode reaches a given control step, as an external
  source would; the agent sees the new temperature at once.

Both keep the environment itself untouched, so every experiment runs the same world
the agent was trained in.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

from neural_homeostat.envs import specs


def _as_values(values: torch.Tensor | Sequence | float | None, n_intero: int
               ) -> torch.Tensor | None:
    if values is None:
        return None
    out = torch.as_tensor(values, dtype=torch.float32)
    if out.ndim == 0:
        out = out.expand(n_intero)
    if out.shape[-1] != n_intero:
        raise ValueError(f"clamp values need {n_intero} entries per environment "
                         f"(NaN where not clamped), got shape {tuple(out.shape)}")
    return out.clone()


class ClampInteroception(Transform):
    """Holds the interoceptive part of the policy's observation at given values.

    The observation is ``proprioception | exteroception | interoception`` with the
    ``n_intero`` interoceptive values last. ``values`` has shape ``(k,)`` (every
    environment) or ``(num_envs, k)`` (one row per environment); a NaN leaves that
    variable of that environment unclamped. ``values=None`` clamps nothing.

    Only ``"observation"`` changes: ``"interoception"``, the true state, is left as
    the environment computed it.

    Args:
      n_intero: number of interoceptive variables ``k`` (2 in both tasks).
      values: the clamped values, in the normalised units the agent observes.
    """

    def __init__(self, n_intero: int, values: torch.Tensor | Sequence | float | None = None,
                 in_key: str = specs.OBSERVATION) -> None:
        super().__init__(in_keys=[in_key], out_keys=[in_key])
        self.n_intero = int(n_intero)
        self.values = _as_values(values, self.n_intero)

    def set_row(self, i: int, values: torch.Tensor | Sequence) -> None:
        """Sets environment ``i``'s clamp (needs per-environment ``values``)."""
        if self.values is None or self.values.ndim != 2:
            raise ValueError("set_row needs per-environment values of shape (n, k)")
        self.values[i] = _as_values(values, self.n_intero)

    def clamp(self, observation: torch.Tensor) -> torch.Tensor:
        """``observation`` with its last ``k`` entries clamped where values are set."""
        if self.values is None:
            return observation
        k = self.n_intero
        tail = observation[..., -k:]
        values = self.values.to(device=observation.device, dtype=observation.dtype)
        clamped = torch.where(torch.isnan(values), tail, values.expand_as(tail))
        return torch.cat([observation[..., :-k], clamped], dim=-1)

    def _apply_transform(self, observation: torch.Tensor) -> torch.Tensor:
        return self.clamp(observation)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        return self._call(tensordict_reset)


class HeatPerturbation(Transform):
    """Adds ``joules`` of heat to each environment's body at control step ``at_step``.

    Applied right after the step whose episode step count reaches ``at_step`` (once
    per episode); negative values remove heat. The temperature changes by
    ``joules / C`` (C = 714.78 J/K by default). The returned observation and
    interoception are recomputed, so the policy's next action sees the perturbed
    temperature; the environment's own viability check then decides death at the
    next step as usual. Needs the thermal task on the batched backend.

    Args:
      at_step: control step of the episode after which the heat is added.
      joules: one value for every environment, or one per environment.
    """

    def __init__(self, at_step: int, joules: float | Sequence[float]) -> None:
        super().__init__(in_keys=[], out_keys=[])
        if at_step < 1:
            raise ValueError(f"at_step must be >= 1, got {at_step}")
        self.at_step = int(at_step)
        self.joules = np.atleast_1d(np.asarray(joules, dtype=np.float64))

    def _body(self):
        base = self.parent.base_env if self.parent is not None else None
        body = getattr(base, "body", None)
        if body is None or not hasattr(body.definition, "add_heat"):
            raise ValueError("HeatPerturbation needs the thermal task's batched "
                             "environment (a body with add_heat)")
        return base, body

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
              ) -> TensorDictBase:
        steps = next_tensordict.get(specs.STEP_COUNT).reshape(-1)
        hit = (steps == self.at_step).numpy()
        if not hit.any():
            return next_tensordict
        base, body = self._body()
        joules = np.broadcast_to(self.joules, hit.shape)
        for i in np.flatnonzero(hit):
            body.add_heat(int(i), float(joules[i]))
        fresh = base.observe()
        mask = torch.from_numpy(hit)
        for key in (specs.OBSERVATION, specs.INTEROCEPTION):
            value = next_tensordict.get(key).clone()
            value[mask] = fresh.get(key)[mask]
            next_tensordict.set(key, value)
        return next_tensordict


__all__ = ["ClampInteroception", "HeatPerturbation"]
