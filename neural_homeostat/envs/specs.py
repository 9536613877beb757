"""TensorDict specs shared by the single and the batched homeostat environments."""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Categorical, Composite, Unbounded

OBSERVATION = "observation"
"""Flat float32 observation: proprioception, exteroception, interoception."""
INTEROCEPTION = "interoception"
"""The true internal state (what decides death), float32."""
EATEN = "eaten"
"""Balls eaten in the last step, per food kind, int64."""
PHYSICS_ERROR = "physics_error"
"""True on a step whose physics diverged; such an end counts apart from deaths."""
STEP_COUNT = "step_count"
"""Control steps since the episode began, int64."""


def observation_spec(obs_dim: int, n_intero: int, n_kinds: int,
                     batch: torch.Size = torch.Size([]),
                     device: torch.device | str = "cpu") -> Composite:
    b = tuple(batch)
    return Composite(
        {
            OBSERVATION: Unbounded(shape=b + (obs_dim,), dtype=torch.float32),
            INTEROCEPTION: Unbounded(shape=b + (n_intero,), dtype=torch.float32),
            EATEN: Unbounded(shape=b + (n_kinds,), dtype=torch.int64),
            PHYSICS_ERROR: Categorical(2, shape=b + (1,), dtype=torch.bool),
            STEP_COUNT: Unbounded(shape=b + (1,), dtype=torch.int64),
        },
        shape=batch, device=device)


def action_spec(action_dim: int, batch: torch.Size = torch.Size([]),
                device: torch.device | str = "cpu") -> Bounded:
    return Bounded(low=-1.0, high=1.0, shape=tuple(batch) + (action_dim,),
                   dtype=torch.float32, device=device)


def reward_spec(batch: torch.Size = torch.Size([]),
                device: torch.device | str = "cpu") -> Unbounded:
    return Unbounded(shape=tuple(batch) + (1,), dtype=torch.float32, device=device)


def done_spec(batch: torch.Size = torch.Size([]),
              device: torch.device | str = "cpu") -> Composite:
    b = tuple(batch)
    return Composite(
        {k: Categorical(2, shape=b + (1,), dtype=torch.bool)
         for k in ("done", "terminated", "truncated")},
        shape=batch, device=device)


def death_flags(died, truncated, death_is_terminal: bool) -> dict:
    """done / terminated / truncated for a step (bool torch tensors or numpy arrays).

    With ``death_is_terminal`` a death is a terminal state (no bootstrap); otherwise a
    death is a reset the value target bootstraps through, i.e. a truncation.
    """
    if death_is_terminal:
        terminated = died
        trunc = truncated & ~died
    else:
        terminated = died & False
        trunc = died | truncated
    return {"done": terminated | trunc, "terminated": terminated, "truncated": trunc}
