"""MuJoCo Warp physics for N copies of one task, on one device (the GPU backend).

The task's own compiled ``MjModel`` goes to the device once (``mujoco_warp.put_model``)
with ``num_envs`` worlds. The state is exposed as torch tensors that share memory with
warp's arrays (``wp.to_torch``): writing into :attr:`WarpPhysics.ctrl` or
:attr:`WarpPhysics.qpos` writes the simulation itself, and nothing is copied between
host and device on the way. On a CUDA device one control step (``substeps`` calls of
``mujoco_warp.step``) is captured once as a CUDA graph and replayed.

MuJoCo Warp computes in float32 with its own constraint solver: one control step
agrees with ``mujoco.mj_step`` to about 1e-7 (tested to 1e-4), after which chaotic
contact dynamics make trajectories drift apart as any two solvers' do; the backend is
therefore tested statistically beyond a step (see ``tests/envs/test_warp_physics.py``).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Optional

import mujoco
import numpy as np
import torch

INSTALL_HINT = 'pip install -e ".[gpu]"'
"""How a user gets MuJoCo Warp and warp-lang at the versions this project pins."""


class WarpUnavailableError(ImportError):
    """MuJoCo Warp (or warp-lang) is not installed; the message names the fix."""


def require_warp() -> tuple[ModuleType, ModuleType]:
    """Imports ``warp`` and ``mujoco_warp``, or raises one clear error naming the fix."""
    try:
        wp = importlib.import_module("warp")
        wp.config.quiet = True  # before mujoco_warp initialises warp on import
        mjw = importlib.import_module("mujoco_warp")
    except ImportError as err:
        raise WarpUnavailableError(
            f"env.backend=warp needs MuJoCo Warp ({err.name} is not installed): "
            f"{INSTALL_HINT}") from None
    return wp, mjw


class WarpUnsupportedError(ValueError):
    """The model uses a feature that MuJoCo Warp would simulate differently."""


def check_supported(model: mujoco.MjModel) -> dict[int, float]:
    """The pair margin of each heightfield whose contacts the warp backend makes
    MuJoCo's (:mod:`~neural_homeostat.envs.warp_hfield`), by geom id; raises
    :class:`WarpUnsupportedError` for a model that MuJoCo Warp would simulate with a
    different physics (a heightfield whose contacts that module cannot correct).

    MuJoCo Warp 4.1 misplaces heightfield contacts that have a margin (the thermal
    task's hill: -0.0105 m where MuJoCo has 0.0195 m for the walker at rest);
    needs warp installed (:func:`require_warp`)."""
    from neural_homeostat.envs import warp_hfield

    try:
        return warp_hfield.hfield_margins(model)
    except warp_hfield.HFieldUnsupportedError as err:
        raise WarpUnsupportedError(f"{err}; use env.backend=batched for it") from None


def warp_device(device: str | torch.device) -> str:
    """The warp device name of a torch device ("cuda" -> "cuda:0", "cpu" -> "cpu")."""
    device = torch.device(device)
    if device.type == "cuda":
        return f"cuda:{device.index or 0}"
    if device.type == "cpu":
        return "cpu"
    raise ValueError(f"MuJoCo Warp runs on cpu or cuda, not {device.type!r}")


class WarpPhysics:
    """``num_envs`` worlds of one compiled model, stepped together on ``device``.

    Args:
      model: the task's compiled model (``env.physics.model.ptr``).
      data: a state of that model that every world starts from.
      num_envs: number of worlds.
      substeps: ``mujoco_warp.step`` calls per control step (the task's 5).
      device: ``"cuda"``, ``"cuda:1"`` or ``"cpu"`` (warp's CPU device: correct but slow,
        for tests).
      nconmax: contacts allocated per world (the walker's 9 geoms against the floor
        and walls need at most a few dozen).
      njmax: constraint rows allocated per world (pyramidal contacts take 4 rows each,
        the 8 joint limits one; MuJoCo Warp's own default, sized from the start state,
        overflows once the walker lands).
      graph: capture the control step as a CUDA graph (None: on CUDA devices).

    A heightfield with a contact margin (the thermal task's hill) gets MuJoCo's
    contacts through :mod:`~neural_homeostat.envs.warp_hfield`'s correction, which
    MuJoCo Warp 4.1 needs (its own are ``1.5 m`` too close).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, num_envs: int,
                 substeps: int, device: str | torch.device = "cuda",
                 nconmax: Optional[int] = 32, njmax: Optional[int] = 160,
                 graph: Optional[bool] = None) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self._wp, self._mjw = require_warp()
        wp, mjw = self._wp, self._mjw
        margins = check_supported(model)
        self.device = warp_device(device)
        self.torch_device = torch.device("cpu" if self.device == "cpu" else self.device)
        self.num_envs = int(num_envs)
        self.substeps = int(substeps)
        self.mj_model = model
        self.hfield_margins = margins
        """Pair margin per heightfield geom whose contacts are made MuJoCo's, metres."""
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(model)
            if any(m > 0 for m in margins.values()):  # a zero margin needs no correction
                from neural_homeostat.envs import warp_hfield
                self.model.callback.contactfilter = warp_hfield.HFieldContacts(
                    margins, model.ngeom, self.device)
            self.data = mjw.put_data(model, data, nworld=self.num_envs, nconmax=nconmax,
                                     njmax=njmax)
        d = self.data
        self.qpos = wp.to_torch(d.qpos)
        """Generalised positions, (num_envs, nq), float32, shared with the simulation."""
        self.qvel = wp.to_torch(d.qvel)
        """Generalised velocities, (num_envs, nv)."""
        self.ctrl = wp.to_torch(d.ctrl)
        """Actuator controls, (num_envs, nu): write the action here before :meth:`step`."""
        self._xpos = wp.to_torch(d.xpos)
        self._xquat = wp.to_torch(d.xquat)
        self._stale = False  # a reset moved worlds since the kinematics were computed
        self._warmstart = wp.to_torch(d.qacc_warmstart)
        self._time = wp.to_torch(d.time)
        self._reset_mask = wp.zeros(self.num_envs, dtype=bool, device=self.device)
        self._reset_mask_t = wp.to_torch(self._reset_mask)
        self._graph = None
        use_graph = (self.device.startswith("cuda") if graph is None else graph)
        if use_graph:
            self._capture()

    # ------------------------------------------------------------------ stepping
    def _substeps(self) -> None:
        for _ in range(self.substeps):
            self._mjw.step(self.model, self.data)

    def _capture(self) -> None:
        wp = self._wp
        with wp.ScopedDevice(self.device):
            self._substeps()  # compiles every kernel before the capture
            with wp.ScopedCapture() as capture:
                self._substeps()
        self._graph = capture.graph

    @property
    def xpos(self) -> torch.Tensor:
        """Body positions in the world frame, (num_envs, nbody, 3), in metres (of the
        present poses after a reset, which recomputes them here when read)."""
        self._fresh_kinematics()
        return self._xpos

    @property
    def xquat(self) -> torch.Tensor:
        """Body orientations, (num_envs, nbody, 4) unit quaternions (w, x, y, z)
        (MuJoCo Warp 4.1 keeps no rotation matrices of bodies)."""
        self._fresh_kinematics()
        return self._xquat

    def _fresh_kinematics(self) -> None:
        if self._stale:
            self.forward()

    def step(self) -> None:
        """Advances every world by one control step with the controls in :attr:`ctrl`."""
        self._stale = False  # the step's own forward pass starts from the new poses
        wp = self._wp
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            with wp.ScopedDevice(self.device):
                self._substeps()

    def forward(self) -> None:
        """Recomputes positions-dependent quantities (xpos, xquat, ...) of every world."""
        with self._wp.ScopedDevice(self.device):
            self._mjw.forward(self.model, self.data)
        self._stale = False

    # ------------------------------------------------------------------ state
    def reset_worlds(self, mask: torch.Tensor, qpos: torch.Tensor,
                     qvel: torch.Tensor) -> None:
        """Starts the worlds where ``mask`` holds afresh at ``qpos``/``qvel`` (rows of
        those worlds are read), with zero time, controls and solver warm start.

        The same kernels run whatever the mask holds (an empty one included), and
        nothing is read back to the host, so the env may call this every step. The
        kinematics (:attr:`xpos`, :attr:`xquat`) are recomputed when next read; the
        next :meth:`step` computes its own from the new poses (MuJoCo's step starts
        with a forward pass), so it does not need them."""
        mask = mask.to(device=self.torch_device, dtype=torch.bool)
        self._reset_mask_t.copy_(mask)
        with self._wp.ScopedDevice(self.device):
            self._mjw.reset_data(self.model, self.data, self._reset_mask)
        rows = mask[:, None]
        self.qpos.copy_(torch.where(rows, qpos.to(self.qpos), self.qpos))
        self.qvel.copy_(torch.where(rows, qvel.to(self.qvel), self.qvel))
        self._stale = True

    def set_state(self, qpos: torch.Tensor | np.ndarray,
                  qvel: torch.Tensor | np.ndarray) -> None:
        """Overwrites every world's positions and velocities (rows per world)."""
        everyone = torch.ones(self.num_envs, dtype=torch.bool, device=self.torch_device)
        self.reset_worlds(everyone, torch.as_tensor(qpos), torch.as_tensor(qvel))

    def diverged(self, limit: float = 1e4) -> torch.Tensor:
        """Worlds whose state is non-finite or whose speed exceeds ``limit``, (num_envs,)."""
        state = torch.cat([self.qpos, self.qvel], dim=1)
        return ~torch.isfinite(state).all(dim=1) | (self.qvel.abs() > limit).any(dim=1)
