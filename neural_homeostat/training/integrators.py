"""Which integrator each training environment steps with, iteration by iteration.

A run trains on ``env.physics.integrator``. A cheap one (``euler``, ``implicitfast``)
costs about a quarter of the paper's RK4 per physics step, but a gait learnt on it is
another walker on RK4 (``docs/integrators.md``). Two options of the collector carry a
policy over to RK4 (``CollectorConfig.rk4_from`` and ``rk4_share``):

- ``collector.rk4_from=f``: iterations ``0 .. ceil(f * iterations) - 1`` collect on
  the training integrator, the rest on RK4 (cheap first, RK4 for the last part);
- ``collector.rk4_share=s``: the first ``round(s * num_envs)`` environments of the
  batch step RK4 throughout, the others the training integrator.

The integrators of iteration ``k`` are a function of ``k`` and the config alone
(:func:`slot_integrators`), set before the iteration collects, so a resumed run
repeats an unbroken one exactly. The test runs have their own integrator,
``eval.integrator`` (RK4 by default). Both options need the fast collector over the
batched env (``training.config.validate``).
"""

from __future__ import annotations

import math
from typing import Any, Optional

from neural_homeostat.composer.tasks.config import integrator_name

RK4 = "rk4"


def switch_iteration(iterations: int, rk4_from: Optional[float]) -> Optional[int]:
    """The first iteration (0-based) collected on RK4 by ``rk4_from``; None: never.
    ``ceil(rk4_from * iterations)``, rounded first so that 0.7 x 10 is 7, not 8."""
    if rk4_from is None:
        return None
    return int(math.ceil(round(float(rk4_from) * int(iterations), 9)))


def rk4_slots(num_envs: int, rk4_share: float) -> int:
    """How many environments ``rk4_share`` puts on RK4 (the first ones)."""
    return int(round(float(rk4_share) * int(num_envs)))


def slot_integrators(k: int, iterations: int, num_envs: int, integrator: str,
                     rk4_from: Optional[float] = None, rk4_share: float = 0.0
                     ) -> list[str]:
    """The integrator of every training environment in iteration ``k`` (0-based).

    Args:
      k: the iteration.
      iterations: the run's iterations.
      num_envs: the training environments.
      integrator: the training integrator, ``env.physics.integrator``.
      rk4_from: the fraction of the run after which every environment steps RK4.
      rk4_share: the share of environments on RK4 throughout.
    """
    base = integrator_name(integrator)
    switch = switch_iteration(iterations, rk4_from)
    if switch is not None and k >= switch:
        return [RK4] * int(num_envs)
    n_rk4 = rk4_slots(num_envs, rk4_share)
    return [RK4] * n_rk4 + [base] * (int(num_envs) - n_rk4)


def carries_over(collector: Any) -> bool:
    """Whether ``collector`` (a config node) sets either option."""
    return collector.rk4_from is not None or float(collector.rk4_share) > 0


def set_for_iteration(collector: Any, k: int, cfg: Any) -> None:
    """Gives ``collector``'s environments the integrators of iteration ``k`` (nothing
    when neither option is set: every environment keeps the task's)."""
    if not carries_over(cfg.collector):
        return
    collector.set_slot_integrators(slot_integrators(
        k, int(cfg.iterations), int(cfg.collector.num_envs),
        str(cfg.env.physics.integrator), cfg.collector.rk4_from,
        float(cfg.collector.rk4_share)))


def eval_integrator(cfg: Any) -> str:
    """The integrator of the run's test runs: ``eval.integrator``, or, when it is null,
    the training integrator."""
    chosen = cfg.eval.integrator
    return integrator_name(cfg.env.physics.integrator if chosen is None else chosen)


__all__ = ["carries_over", "eval_integrator", "rk4_slots", "set_for_iteration",
           "slot_integrators", "switch_iteration"]
