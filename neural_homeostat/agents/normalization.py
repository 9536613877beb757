"""Running statistics a PPO practitioner keeps beside the networks.

:class:`RunningObservationNorm` is part of the policy: a module at the input of both
networks, whose statistics are buffers, so a checkpoint, a policy file and every use
of the actor (training, test runs, rollout, gymnasium, clamping, perturbation) apply
the same normalisation. It normalises what the environment reports: a clamping
experiment sets the raw interoception, and the policy then normalises that.

:class:`ReturnScaler` divides the rewards of a batch by the running standard
deviation of the discounted return (the "reward scaling" of the PPO implementation
studies), so the value targets keep a unit scale whatever the reward's units: the
homeostatic rewards are changes of a drive, of the order of 1e-3 per step.

Both are updated from whole batches, between iterations, in float64, so a run stays
deterministic for a seed and resumes exactly from the buffers in its checkpoint.
"""

from __future__ import annotations

import torch
from torch import nn


@torch.no_grad()
def merge_moments(count: torch.Tensor, mean: torch.Tensor, var: torch.Tensor,
                  x: torch.Tensor) -> None:
    """Merges the samples ``x`` (along its first dimension) into the running
    ``count``, ``mean`` and (population) ``var``, in place: Chan et al.'s parallel
    update, exact for any split of the samples into batches."""
    n = x.shape[0]
    total = count + n
    delta = x.mean(0) - mean
    mean += delta * (n / total)
    var.copy_((var * count + x.var(0, unbiased=False) * n
               + delta.square() * (count * n / total)) / total)
    count.copy_(total)


class RunningObservationNorm(nn.Module):
    """``clamp((x - mean) / sqrt(var + eps), -clip, clip)``, per observation element.

    The mean and variance are those of every observation :meth:`update` has seen
    (Chan et al.'s parallel merge, in float64); before the first update it is the
    identity (mean 0, variance 1). The float32 ``shift`` and ``scale`` used by
    :meth:`forward` are recomputed at each update, so a forward pass costs one
    subtraction, one product and one clamp.

    Args:
      size: the observation's size.
      clip: bound on a normalised element (in standard deviations).
      eps: added to the variance.
    """

    def __init__(self, size: int, clip: float = 10.0, eps: float = 1e-8) -> None:
        super().__init__()
        if not clip > 0:
            raise ValueError(f"clip must be > 0, got {clip}")
        self.size, self.clip, self.eps = int(size), float(clip), float(eps)
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(self.size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(self.size, dtype=torch.float64))
        self.register_buffer("shift", torch.zeros(self.size))
        self.register_buffer("scale", torch.ones(self.size))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return ((observation - self.shift) * self.scale).clamp(-self.clip, self.clip)

    @torch.no_grad()
    def update(self, observations: torch.Tensor) -> None:
        """Merges a batch of observations (any leading shape, last dim ``size``)."""
        x = observations.reshape(-1, self.size).to(torch.float64)
        if x.shape[0] == 0:
            return
        merge_moments(self.count, self.mean, self.var, x)
        self.shift.copy_(self.mean.to(self.shift.dtype))
        self.scale.copy_((self.var + self.eps).rsqrt().to(self.scale.dtype))

    def extra_repr(self) -> str:
        return f"size={self.size}, clip={self.clip}, count={int(self.count)}"


class ReturnScaler(nn.Module):
    """Rewards divided by the running standard deviation of the discounted return.

    Each environment's discounted return ``G <- gamma * G + r`` runs on across
    batches and restarts at the end of its episode; the standard deviation is over
    every return :meth:`scale_` has seen. The running returns and the statistics
    are buffers (a checkpoint holds them).

    Args:
      num_envs: environments of the batches (their first dimension).
      gamma: the discount of the running return (the agent's ``gamma``).
      eps: added to the variance.
    """

    def __init__(self, num_envs: int, gamma: float, eps: float = 1e-8) -> None:
        super().__init__()
        self.gamma, self.eps = float(gamma), float(eps)
        self.register_buffer("returns", torch.zeros(int(num_envs), dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones((), dtype=torch.float64))

    @property
    def std(self) -> float:
        """The current divisor of the rewards."""
        return float((self.var + self.eps).sqrt())

    @torch.no_grad()
    def scale_(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """Updates the statistics with a batch and divides ``reward`` by the new
        standard deviation, in place; returns it.

        Args:
          reward: ``[num_envs, T, 1]`` or ``[num_envs, T]``, the batch's rewards.
          done: the same shape, True where the episode ended at that step.
        """
        r = reward.reshape(reward.shape[0], -1).to(torch.float64)
        d = done.reshape(done.shape[0], -1)
        if r.shape[0] != self.returns.shape[0]:
            raise ValueError(f"a batch of {r.shape[0]} environments for a scaler of "
                             f"{self.returns.shape[0]}")
        g = self.returns.to(r.device)
        seen = torch.empty_like(r)
        for t in range(r.shape[1]):
            g = g * self.gamma + r[:, t]
            seen[:, t] = g
            g = torch.where(d[:, t], torch.zeros_like(g), g)
        self.returns.copy_(g.to(self.returns.device))
        merge_moments(self.count, self.mean, self.var, seen.reshape(-1).cpu())
        reward.div_(self.std)
        return reward


__all__ = ["ReturnScaler", "RunningObservationNorm", "merge_moments"]
