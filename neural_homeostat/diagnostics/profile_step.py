"""Where one batched step of the fast collector spends its CPU time, per component.

    python -m neural_homeostat.diagnostics.profile_step                       # trp and thermal, 10 envs
    python -m neural_homeostat.diagnostics.profile_step --tasks trp --steps 3000 --json out.json

Builds the collector as training does (the paper's Beta actor, ``shaped`` reward) over a
batched env with ONE physics thread, so that every component runs in this thread, and
collects one batch of ``--steps`` steps after a warm-up batch. Components are timed by
wrapping the functions that do them (the env's physics, transition, observation and
resets; the policy network, the distribution, sampling and log-prob), in this thread's
CPU time (``time.thread_time_ns``), each exclusive of the components it calls; what is
left of the step is the collector's own loop (writes into the batch, conversions,
bookkeeping, the batch's assembly). CPU time is what the other processes of a loaded
machine do not inflate (much); wall time is printed beside it.

The wrappers look functions up by name and skip those a version of the collector does
not have, so the same script measures an older checkout (``PYTHONPATH=<checkout>``)
for an A/B comparison. Each wrapper costs about a microsecond per call, in every
version alike.
"""

from __future__ import annotations

import argparse
import functools
import json
import time

import torch

#: (label, where, attribute) of the timed functions. ``where`` is ``env`` (the batched
#: env instance), ``collector``, ``net`` (the policy network instance) or ``beta``
#: (the IndependentBeta class).
TARGETS = (
    ("physics (mj_step)", "env", "_step_physics"),
    ("env observation", "env", "observation_arrays"),
    ("env observation", "env", "_observation"),
    ("env resets", "env", "reset_slots"),
    ("env transition (rest of step_arrays)", "env", "step_arrays"),
    ("policy network", "net", "forward"),
    ("policy network", "collector", "_forward"),
    ("distribution object", "beta", "__init__"),
    ("sampling", "beta", "sample"),
    ("sampling + log-prob", "collector", "_sample_with_log_prob"),
    ("log-prob", "beta", "log_prob"),
    ("log-prob", "collector", "_log_prob"),
    ("policy rest (_act)", "collector", "_act"),
)


class Timer:
    """Exclusive thread-CPU time per label of nested wrapped calls."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[int]] = []  # [start, time of children]
        self.restore: list[tuple] = []

    def wrap(self, owner, attr: str, label: str) -> None:
        original = getattr(owner, attr)
        timer = self

        @functools.wraps(original)
        def timed(*args, **kwargs):
            frame = [time.thread_time_ns(), 0]
            timer._stack.append(frame)
            try:
                return original(*args, **kwargs)
            finally:
                elapsed = time.thread_time_ns() - frame[0]
                timer._stack.pop()
                timer.ns[label] = timer.ns.get(label, 0) + elapsed - frame[1]
                timer.calls[label] = timer.calls.get(label, 0) + 1
                if timer._stack:
                    timer._stack[-1][1] += elapsed

        # What to put back: the owner's own attribute, or nothing (an instance whose
        # method comes from its class loses the attribute it is given here).
        own = isinstance(owner, type) or attr in vars(owner)
        setattr(owner, attr, timed)
        self.restore.append((owner, attr, original if own else None))

    def unwrap(self) -> None:
        for owner, attr, original in reversed(self.restore):
            if original is None:
                delattr(owner, attr)
            else:
                setattr(owner, attr, original)
        self.restore.clear()


def profile(task: str, num_envs: int, steps: int, warmup: int, seed: int = 0) -> dict:
    """Per-step microseconds of every component for ``task`` (one physics thread)."""
    from neural_homeostat.agents import beta, make_actor
    from neural_homeostat.envs.factory import make_env
    from neural_homeostat.homeostasis.rewards import RewardConfig
    from neural_homeostat.training.collector import BatchCollector

    env = make_env(task, RewardConfig.named("shaped"), num_envs=num_envs, seed=seed,
                   physics_threads=1)
    torch.manual_seed(seed)
    actor = make_actor(env.observation_spec["observation"].shape[-1],
                       env.action_spec.shape[-1])
    torch.set_num_threads(1)
    with torch.no_grad():
        warm = BatchCollector(env, actor, num_envs * warmup)
        warm.next()
        collector = BatchCollector(env, actor, num_envs * steps)
        owners = {"env": warm._base, "collector": collector, "net": collector._net,
                  "beta": beta.IndependentBeta}
        timer = Timer()
        for label, where, attr in TARGETS:
            owner = owners[where]
            if hasattr(owner, attr):
                timer.wrap(owner, attr, label)
        cpu0, wall0 = time.thread_time_ns(), time.perf_counter_ns()
        collector.next()
        cpu, wall = time.thread_time_ns() - cpu0, time.perf_counter_ns() - wall0
        timer.unwrap()
    env.close()
    per = {label: ns / steps / 1e3 for label, ns in timer.ns.items()}
    per["collector loop (writes, conversions, bookkeeping)"] = (
        cpu - sum(timer.ns.values())) / steps / 1e3
    non_physics = cpu / steps / 1e3 - per.get("physics (mj_step)", 0.0)
    return {"task": task, "num_envs": num_envs, "steps": steps, "us": per,
            "cpu_us_per_step": cpu / steps / 1e3, "wall_us_per_step": wall / steps / 1e3,
            "non_physics_us_per_step": non_physics}


ORDER = ("physics (mj_step)", "env transition (rest of step_arrays)", "env observation",
         "env resets", "policy network", "distribution object", "sampling", "log-prob",
         "sampling + log-prob",
         "policy rest (_act)", "collector loop (writes, conversions, bookkeeping)")


def format_profile(res: dict) -> str:
    lines = [f"{res['task']}: {res['num_envs']} envs, {res['steps']} steps, one thread; "
             "microseconds of CPU per batched step"]
    for label in ORDER:
        if label in res["us"]:
            lines.append(f"  {label:<52}{res['us'][label]:>9.1f}")
    lines.append(f"  {'total CPU (wall)':<52}{res['cpu_us_per_step']:>9.1f}"
                 f"  ({res['wall_us_per_step']:.1f})")
    lines.append(f"  {'everything but physics':<52}{res['non_physics_us_per_step']:>9.1f}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=["trp", "thermal"])
    parser.add_argument("--envs", type=int, default=10)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=100)
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    results = [profile(t, args.envs, args.steps, args.warmup) for t in args.tasks]
    for res in results:
        print(format_profile(res))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
