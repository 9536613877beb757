"""One homeostatic task as a ``gymnasium.Env``: the composer environment, stepped as is.

The observation is the task's flat vector (proprioception, exteroception, interoception;
69 values for TRP, 49 for the thermal task) as float32; the action is the task's own,
in [-1, 1] (8 motors, and ``u_ev`` for the thermal task). One ``step`` is one control
step (0.05 s). Death (an interoceptive variable leaving [-1, 1], or diverged physics)
ends the episode with ``terminated=True``; a time limit (the task's ``time_limit`` in
seconds, or ``gymnasium.make(..., max_episode_steps=N)``) with ``truncated=True``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from dm_control import composer
from gymnasium import spaces

from neural_homeostat.homeostasis.rewards import RewardConfig
from neural_homeostat.registry import load
from neural_homeostat.seeds import MAX_SEED, check_seed  # noqa: F401  (the one rule)

RENDER_MODES = ("rgb_array",)
"""Render modes of :class:`HomeostatEnv`."""


def observation_space(observation_spec: dict[str, Any]) -> spaces.Box:
    """The Box of the flat observation: exteroception in [0, 1], the rest unbounded
    (velocities have no bound, and the interoception that ends an episode lies
    outside [-1, 1])."""
    n_proprio = observation_spec["walker/proprioception"].shape[0]
    n_extero = observation_spec["exteroception"].shape[0]
    size = observation_spec["observation"].shape[0]
    low = np.full(size, -np.inf, dtype=np.float32)
    high = np.full(size, np.inf, dtype=np.float32)
    low[n_proprio:n_proprio + n_extero] = 0.0
    high[n_proprio:n_proprio + n_extero] = 1.0
    return spaces.Box(low, high, dtype=np.float32)


def action_space(action_spec: Any) -> spaces.Box:
    """The Box of a task's action spec (``dm_env.specs.BoundedArray``), as float32."""
    return spaces.Box(action_spec.minimum.astype(np.float32),
                      action_spec.maximum.astype(np.float32), dtype=np.float32)


class HomeostatEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """A homeostatic task (``neural_homeostat.load(task, ...)``) behind gymnasium's API.

    Args:
      task: a registry name, ``"trp"`` or ``"thermal"``.
      reward: a reward name (``shaped``, ``homeo``, ``biased``, ``cartpole``, ``food``)
        with the paper's scales, or a :class:`RewardConfig`.
      render_mode: ``"rgb_array"`` or None.
      camera: the camera ``render`` films with: ``walker/follow``,
        ``walker/egocentric`` or ``overview``.
      width, height: size of a rendered frame, in pixels.
      **overrides: fields of the task's config, as for ``neural_homeostat.load``
        (``seed`` seeds the random state until ``reset(seed=...)``, and the thermal
        terrain; ``time_limit`` is in seconds).

    ``reset(seed=s)`` gives the episode ``neural_homeostat.load(task, seed=s).reset()``
    gives; ``reset()`` continues the random stream. ``info`` holds ``interoception``
    (the true internal state, float64, in the order of ``interoception_names``),
    ``eaten`` (balls eaten in the last step per food kind, in the order of
    ``food_kinds``), ``eaten_total`` (the same since the reset) and
    ``termination_cause`` (None while alive, else ``"viability"`` or ``"physics"``).

    Death is reported as ``terminated`` whatever the reward's ``death_is_terminal``:
    the paper's learner treats a death under ``shaped``, ``homeo`` and ``biased`` as a
    reset it bootstraps through, which a learner reproduces by treating
    ``terminated`` as a truncation for those rewards (``self.reward_config``).
    Actions reach the task as in the composer env: it clips them to [-1, 1] before
    the motors and the control cost read them, and refuses NaN and infinities.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(self, task: str = "trp", reward: str | RewardConfig = "shaped",
                 render_mode: str | None = None, camera: str = "walker/follow",
                 width: int = 480, height: int = 360, **overrides: Any) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, "
                             f"got {render_mode!r}")
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be >= 1 pixel, got {width}x{height}")
        self._env = load(task, reward=reward, **overrides)
        self._task = self._env.task
        self.task_name = task
        self.render_mode = render_mode
        self.camera = camera
        self.width, self.height = int(width), int(height)
        if render_mode is not None:
            cameras = [self._env.physics.model.id2name(i, "camera")
                       for i in range(self._env.physics.model.ncam)]
            if camera not in cameras:
                raise ValueError(f"unknown camera {camera!r}; choose one of {cameras}")
        self.metadata = {**self.metadata,
                         "render_fps": int(round(1.0 / self._task.control_timestep))}
        self.action_space = action_space(self._env.action_spec())
        self.observation_space = observation_space(self._env.observation_spec())
        self._ended = True
        self._closed = False

    # ------------------------------------------------------------------ structure
    @property
    def composer_env(self) -> composer.Environment:
        """The ``dm_control.composer.Environment`` this env steps."""
        return self._env

    @property
    def task(self) -> composer.Task:
        """The composer task (e.g. its ``set_interoception`` for experiments)."""
        return self._task

    @property
    def reward_config(self) -> RewardConfig:
        return self._task.reward_config

    @property
    def interoception_names(self) -> tuple[str, ...]:
        return tuple(self._task.config.interoception_names)

    @property
    def food_kinds(self) -> tuple[str, ...]:
        return tuple(self._task.config.food_kinds)

    # ------------------------------------------------------------------- episodes
    def _info(self) -> dict[str, Any]:
        task = self._task
        return {"interoception": np.array(task.interoception, dtype=np.float64),
                "eaten": np.array(task.last_eaten, dtype=np.int64),
                "eaten_total": np.array(task.eaten_total, dtype=np.int64),
                "termination_cause": task.termination_cause}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode; ``seed`` (in [0, 2**32)) reseeds the task's random state.

        Raises:
          ValueError: a bad seed, or ``options`` (this env takes none).
        """
        if seed is not None:
            seed = check_seed(seed)
        if options:
            raise ValueError(f"HomeostatEnv.reset takes no options, "
                             f"got {sorted(options)}")
        super().reset(seed=seed)
        if seed is not None:
            self._env.random_state.seed(seed)
        ts = self._env.reset()
        self._ended = False
        return np.array(ts.observation["observation"], dtype=np.float32), self._info()

    def step(self, action: np.ndarray
             ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One control step (0.05 s).

        Raises:
          gymnasium.error.ResetNeeded: the episode has ended (or never began).
          ValueError: an action of the wrong shape, or holding NaN or infinite values.
        """
        if self._ended:
            raise gymnasium.error.ResetNeeded(
                "the episode has ended (or not begun): call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, "
                             f"got {action.shape}")
        ts = self._env.step(action)
        terminated = bool(ts.last() and self._task.termination_cause is not None)
        truncated = bool(ts.last() and not terminated)
        self._ended = terminated or truncated
        obs = np.array(ts.observation["observation"], dtype=np.float32)
        return obs, float(ts.reward or 0.0), terminated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        """A ``(height, width, 3)`` uint8 frame from ``camera`` (``render_mode`` set)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() needs render_mode='rgb_array' at creation")
            return None
        return self._env.physics.render(height=self.height, width=self.width,
                                        camera_id=self.camera)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._env.close()
