"""Viewer-free rollout: run a policy in a task headless, save its trace and a video.

    python -m neural_homeostat.rollout task=trp policy=random steps=2000
    python -m neural_homeostat.rollout task=thermal steps=4000 video=run.mp4

Prints a one-line summary and writes ``trace.npz`` (open it with ``numpy.load``):
``interoception`` (T, k), ``torso_xy`` (T, 2), ``eaten`` (T, n_kinds), ``action``
(T, A), ``reward`` (T,), ``food_xy`` (n_food, 2) at the start, ``food_kind``,
``kinds``, and for the thermal task ``temperature_celsius`` (T,). Row t is the state
after control step t.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np

from neural_homeostat.cli import UsageError, parse_args, run_main


@dataclasses.dataclass
class RolloutConfig:
    """Run one episode of a task headless and record it."""

    task: str = "trp"
    """Task name: trp or thermal."""
    policy: str = "random"
    """random (uniform in [-1, 1]), zero, pretrained (the agent that ships with the
    package for the task), or checkpoint (needs checkpoint=PATH)."""
    checkpoint: Optional[str] = None
    """A checkpoint file or run directory, for policy=checkpoint."""
    steps: int = 2000
    """Maximum number of control steps (the episode may end earlier by death)."""
    seed: int = 0
    """Seed of the environment and of the random policy."""
    reward: str = "shaped"
    """Reward definition (only changes the recorded reward)."""
    options: Dict[str, Any] = dataclasses.field(default_factory=dict)
    """Task config overrides, e.g. options.climate=sunny or options.n_blue=14."""
    out: str = "trace.npz"
    """Where the trace is written (.npz)."""
    video: Optional[str] = None
    """Write an MP4 or GIF of the rollout to this path (MUJOCO_GL=egl headless)."""
    camera: str = "walker/follow"
    """Camera to film with (walker/follow, walker/egocentric or overview)."""
    video_every: int = 2
    """Render one frame every this many control steps (the video plays at 20 /
    video_every frames per second, in real time). Rendering is most of a video
    rollout's cost (docs/experiments.md, "Rollouts and videos"): 5 or 10 makes it that many times cheaper."""
    width: int = 480
    """Video frame width, in pixels."""
    height: int = 360
    """Video frame height, in pixels."""
    progress: bool = True
    """Show a progress bar."""


def make_policy(cfg: RolloutConfig, env) -> Callable[[dict], np.ndarray]:
    """A function from the composer observation dict to an action in [-1, 1]."""
    spec = env.action_spec()
    if cfg.policy == "random":
        rs = np.random.RandomState(cfg.seed + 1)
        return lambda obs: rs.uniform(spec.minimum, spec.maximum)
    if cfg.policy == "zero":
        return lambda obs: np.zeros(spec.shape)
    if cfg.policy == "checkpoint":
        if not cfg.checkpoint:
            raise UsageError("policy=checkpoint needs checkpoint=PATH")
        from neural_homeostat.experiments.driving.agent import load_agent
        agent = load_agent(cfg.checkpoint, task=cfg.task)
        return agent.composer_policy(seed=cfg.seed)
    if cfg.policy == "pretrained":
        from neural_homeostat import pretrained
        return pretrained.load(cfg.task).composer_policy(seed=cfg.seed)
    raise UsageError(f"unknown policy {cfg.policy!r}; choose random, zero, pretrained or "
                     "checkpoint")


def rollout(cfg: RolloutConfig) -> dict[str, np.ndarray]:
    """Runs the rollout described by ``cfg`` and returns the trace arrays."""
    import neural_homeostat as nh

    for key in ("steps", "video_every", "width", "height"):
        if getattr(cfg, key) < 1:
            raise UsageError(f"{key} must be >= 1, got {getattr(cfg, key)}")
    env = nh.load(cfg.task, reward=cfg.reward, seed=cfg.seed, **cfg.options)
    task = env.task
    policy = make_policy(cfg, env)
    if cfg.video:
        os.makedirs(os.path.dirname(os.path.abspath(cfg.video)), exist_ok=True)
    writer = _video_writer(cfg) if cfg.video else None
    ts = env.reset()
    rows: dict[str, list] = {k: [] for k in ("interoception", "torso_xy", "eaten",
                                             "action", "reward")}
    thermal = hasattr(task, "core_temperature_celsius")
    if thermal:
        rows["temperature_celsius"] = []
    start_food = task.food_xy
    from tqdm import tqdm
    bar = tqdm(total=cfg.steps, disable=not cfg.progress, desc=f"rollout {cfg.task}",
               unit="step", leave=False)
    try:
        for t in range(cfg.steps):
            action = policy(ts.observation)
            ts = env.step(action)
            rows["interoception"].append(task.interoception.copy())
            rows["torso_xy"].append(task.torso_xy(env.physics))
            rows["eaten"].append(task.last_eaten.copy())
            rows["action"].append(np.asarray(action, dtype=np.float64))
            rows["reward"].append(ts.reward or 0.0)
            if thermal:
                rows["temperature_celsius"].append(task.core_temperature_celsius)
            if writer is not None and t % max(1, cfg.video_every) == 0:
                began = time.perf_counter()
                writer.append_data(env.physics.render(
                    height=cfg.height, width=cfg.width, camera_id=cfg.camera))
                if t == 0:
                    tell(video_cost_line(cfg, time.perf_counter() - began))
            bar.update(1)
            if ts.last():
                break
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    trace = {k: np.asarray(v) for k, v in rows.items()}
    trace.update(food_xy=start_food, food_kind=task.food_kind,
                 kinds=np.asarray(task.config.food_kinds),
                 interoception_names=np.asarray(task.config.interoception_names),
                 termination=np.asarray(task.termination_cause or "none"))
    return trace


def video_frames(cfg: RolloutConfig) -> int:
    """Frames a video of ``cfg`` holds at most (one every ``video_every`` steps)."""
    return math.ceil(cfg.steps / max(1, cfg.video_every))


def video_cost_line(cfg: RolloutConfig, first_frame_s: float) -> str:
    """What the video will cost, from the time its first frame took to render."""
    frames = video_frames(cfg)
    total = frames * first_frame_s
    return (f"video: {frames:,} frames at {cfg.width}x{cfg.height} (one every "
            f"{max(1, cfg.video_every)} steps); the first took {first_frame_s * 1e3:.0f} "
            f"ms, so rendering costs about {total / 60:.1f} min; video_every= renders "
            "fewer frames (the cost is per frame: software rendering without a GPU "
            "spends most of it whatever the size)")


def tell(line: str) -> None:
    """A line on stderr, beside the progress bar."""
    from tqdm import tqdm
    tqdm.write(line, file=sys.stderr)


def _video_writer(cfg: RolloutConfig):
    import imageio

    ext = os.path.splitext(cfg.video)[1].lower()
    if ext not in (".mp4", ".gif"):
        raise UsageError(f"video must end in .mp4 or .gif, got {cfg.video!r}")
    fps = 20.0 / max(1, cfg.video_every)
    if ext == ".gif":
        return imageio.get_writer(cfg.video, mode="I", duration=1.0 / fps)
    return imageio.get_writer(cfg.video, fps=fps, macro_block_size=8)


def summary_line(cfg: RolloutConfig, trace: dict[str, np.ndarray]) -> str:
    steps = len(trace["reward"])
    eaten = trace["eaten"].sum(axis=0) if steps else np.zeros(len(trace["kinds"]))
    meals = ", ".join(f"{k} {int(n)}" for k, n in zip(trace["kinds"], eaten))
    intero = ", ".join(f"{n} {v:+.3f}" for n, v in
                       zip(trace["interoception_names"], trace["interoception"][-1]))
    end = str(trace["termination"])
    line = (f"{cfg.task} policy={cfg.policy} seed={cfg.seed}: survived {steps} steps "
            f"({'ended by ' + end if end != 'none' else 'alive'}), eaten: {meals}; "
            f"final interoception: {intero}")
    if "temperature_celsius" in trace:
        line += f"; core temperature {trace['temperature_celsius'][-1]:.2f} C"
    return line


def main(argv: Sequence[str]) -> None:
    cfg = parse_args(RolloutConfig, argv)
    trace = rollout(cfg)
    os.makedirs(os.path.dirname(os.path.abspath(cfg.out)), exist_ok=True)
    np.savez_compressed(cfg.out, **trace)
    print(summary_line(cfg, trace))
    print(f"trace: {cfg.out}" + (f"; video: {cfg.video}" if cfg.video else ""))


if __name__ == "__main__":
    sys.exit(run_main(main))
