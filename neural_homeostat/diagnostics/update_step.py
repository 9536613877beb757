"""What one PPO minibatch step costs: the project's, and the same maths in plain torch.

    python -m neural_homeostat.diagnostics.update_step
    python -m neural_homeostat.diagnostics.update_step sizes=[256,512,2048] repeats=7 out=step.json

Builds the learner of ``experiment=fast`` (the Beta actor and the critic, 256-64, on the
TRP task's observation and action sizes) and a synthetic minibatch, then times, on one
thread and interleaved (project, plain, project, plain, ...), for each size:

- ``project``: :func:`~neural_homeostat.training.update.minibatch_step`, the step
  training takes (TorchRL's ``ClipPPOLoss`` through the project's loss, the
  tensordict indexing, the metrics);
- ``plain``: the same arithmetic written in plain torch on the same networks: the Beta
  log-probability and entropy (the project's closed forms), the clipped surrogate, the
  clipped value loss, the entropy bonus and the KL penalty, the same diagnostics
  (clip fraction, KL estimate, explained variance), the backward pass, the adaptive
  learning rate where the overlay has it (``experiment=fast`` does), norm clipping and
  the optimiser's step.

The two alternate step by step (project, plain, project, ...), ``steps x repeats``
steps each; each figure is the median step, in milliseconds of this thread's CPU time
(one thread: the whole step's work), with the quartiles in the JSON; the ratio project / plain is what the project's step costs beyond its
arithmetic (the issue's target: at most 1.15 at 256 and 512 samples).
"""

from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import sys
import time
from typing import Optional, Sequence, Tuple

import torch

from neural_homeostat.cli import parse_args, run_main


@dataclasses.dataclass
class UpdateStepConfig:
    """Time one PPO minibatch step, the project's against plain torch's."""

    sizes: Tuple[int, ...] = (256, 512, 2048)
    """Minibatch sizes, in samples."""
    steps: int = 40
    """Steps timed per size and implementation, times ``repeats``."""
    repeats: int = 5
    """Multiplies ``steps`` (kept for the command line of earlier versions)."""
    threads: int = 1
    """torch threads (training's ``threads.learn``)."""
    experiment: str = "fast"
    """The overlay whose agent is timed."""
    obs_dim: int = 69
    """Observation size (69: TRP)."""
    action_dim: int = 8
    """Action size (8: TRP)."""
    seed: int = 0
    out: Optional[str] = None
    """Where the JSON goes (null: printed only)."""


def _agent(cfg: UpdateStepConfig):
    from neural_homeostat.diagnostics.timing import compose_config
    return compose_config(f"experiment={cfg.experiment}").agent


def synthetic_batch(learner, n: int, obs_dim: int, generator: torch.Generator):
    """A minibatch as the update sees it: the policy's own actions and log-probs
    (moved a little, so some ratios are clipped), advantages, targets, values."""
    from tensordict import TensorDict
    obs = torch.randn(n, obs_dim, generator=generator)
    with torch.no_grad():
        td = learner.actor(TensorDict({"observation": obs}, [n]))
    return TensorDict({
        "observation": obs, "action": td["action"],
        "action_log_prob": td["action_log_prob"] + 0.2 * torch.randn(n, generator=generator),
        "advantage": torch.randn(n, 1, generator=generator),
        "value_target": torch.randn(n, 1, generator=generator),
        "state_value": torch.randn(n, 1, generator=generator),
    }, [n])


def plain_step(learner, data, index, agent) -> dict[str, torch.Tensor]:
    """The arithmetic of one minibatch step (the rows ``index`` of ``data``), in plain
    torch, on ``learner``'s networks."""
    from neural_homeostat.agents.beta import IndependentBeta
    actor_net = learner.actor.module[0].module
    critic_net = learner.critic.module
    obs, action, old_log_prob, adv, old_value, target = (
        data[key].index_select(0, index) for key in (
            "observation", "action", "action_log_prob", "advantage", "state_value",
            "value_target"))
    adv = adv.squeeze(-1)
    eps = float(agent.clip_epsilon)
    learner.optimizer.zero_grad(set_to_none=True)
    alpha, beta = actor_net(obs)
    dist = IndependentBeta(alpha, beta)
    log_ratio = dist.log_prob(action) - old_log_prob
    ratio = log_ratio.exp()
    surrogate = torch.minimum(ratio * adv, ratio.clamp(1 - eps, 1 + eps) * adv)
    entropy = dist.entropy().mean()
    value = critic_net(obs)
    clipped = old_value + (value - old_value).clamp(-float(agent.clip_value),
                                                    float(agent.clip_value))
    value_loss = torch.maximum((value - target).square(), (clipped - target).square())
    kl = (torch.expm1(log_ratio) - log_ratio).mean()
    loss = (-surrogate.mean() + float(agent.critic_coeff) * value_loss.mean()
            - float(agent.entropy_coeff) * entropy + float(agent.kl_coeff) * kl)
    loss.backward()
    if str(agent.lr_schedule) == "adaptive":  # RSL-RL's rule, on the KL before the step
        from neural_homeostat.training.update import adapted_lr  # floats, no tensordict
        lr = adapted_lr(learner.optimizer.param_groups[0]["lr"], float(kl.detach()), agent)
        for group in learner.optimizer.param_groups:
            group["lr"] = lr
    with torch.no_grad():
        out = {"clip_fraction": ((ratio - 1).abs() > eps).float().mean(),
               "kl_estimate": kl.detach(),
               "explained_variance": 1 - (target - value).var() / target.var(),
               "grad_norm": torch.nn.utils.clip_grad_norm_(learner.params,
                                                           agent.max_grad_norm)}
    learner.optimizer.step()
    return out


def _cpu_ms(fn) -> float:
    """Milliseconds of this thread's CPU time for one call of ``fn`` (what the other
    processes of a loaded machine inflate little, unlike wall time)."""
    start = time.thread_time_ns()
    fn()
    return (time.thread_time_ns() - start) / 1e6


def paired_times(project, plain, steps: int) -> tuple[list[float], list[float]]:
    """``steps`` CPU times of each, alternating one step of each (so that a change of
    the machine's load falls on both alike)."""
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(steps):
        times[0].append(_cpu_ms(project))
        times[1].append(_cpu_ms(plain))
    return times


def run(cfg: UpdateStepConfig) -> dict:
    from neural_homeostat.training import factories
    from neural_homeostat.training import update
    minibatch_step = update.minibatch_step
    # An older checkout (PYTHONPATH=<checkout>, for an A/B comparison) reads the agent
    # in every step; this one reads it once per update, as ppo_update does.
    read_once = getattr(update, "StepOptions", None)

    torch.set_num_threads(int(cfg.threads))
    agent = _agent(cfg)
    torch.manual_seed(cfg.seed)
    learner = factories.make_learner(agent, cfg.obs_dim, cfg.action_dim,
                                     torch.device("cpu"))
    generator = torch.Generator().manual_seed(cfg.seed)
    options = read_once.of(agent) if read_once else agent
    rows = []
    for n in cfg.sizes:
        data = synthetic_batch(learner, n, cfg.obs_dim, generator)
        index = torch.randperm(n, generator=generator)
        project = lambda: minibatch_step(data, index, learner, options)  # noqa: E731
        plain = lambda: plain_step(learner, data, index, agent)  # noqa: E731
        paired_times(project, plain, 5)  # warm-up
        ours, theirs = paired_times(project, plain, cfg.steps * cfg.repeats)
        p, q = statistics.median(ours), statistics.median(theirs)
        quartiles = [statistics.quantiles(x, n=4) for x in (ours, theirs)]
        rows.append({"samples": n, "project_ms": p, "plain_ms": q, "ratio": p / q,
                     "project_quartiles_ms": [quartiles[0][0], quartiles[0][2]],
                     "plain_quartiles_ms": [quartiles[1][0], quartiles[1][2]]})
    return {"experiment": cfg.experiment, "threads": cfg.threads, "steps": cfg.steps,
            "repeats": cfg.repeats, "machine": platform.processor() or platform.machine(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch": torch.__version__, "rows": rows}


def format_table(res: dict) -> str:
    lines = [f"one PPO minibatch step, experiment={res['experiment']}, "
             f"{res['threads']} thread(s), median of {res['repeats'] * res['steps']} "
             "steps each, alternating, in thread CPU time",
             f"{'samples':>8} {'project ms':>11} {'plain ms':>9} {'ratio':>6}"]
    for r in res["rows"]:
        lines.append(f"{r['samples']:>8} {r['project_ms']:>11.2f} {r['plain_ms']:>9.2f} "
                     f"{r['ratio']:>6.2f}")
    return "\n".join(lines)


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(UpdateStepConfig, argv)
    res = run(cfg)
    print(format_table(res))
    if cfg.out:
        with open(cfg.out, "w") as f:
            json.dump(res, f, indent=2)
        print(f"wrote {cfg.out}")


if __name__ == "__main__":
    sys.exit(run_main(main, sys.argv[1:]))
