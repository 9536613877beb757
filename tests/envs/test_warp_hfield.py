"""The thermal task's hill on MuJoCo Warp (warp's CPU device): its contacts are where
MuJoCo puts them (:mod:`neural_homeostat.envs.warp_hfield`), state by state, for the
torso and the feet on a slope, in a dip, on a crest and on a cell's edge."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

import neural_homeostat
from neural_homeostat.envs import warp_physics

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp is not installed: "
                    + warp_physics.INSTALL_HINT)

from neural_homeostat.envs import warp_hfield  # noqa: E402

TOLERANCE = 1e-3
"""The deepest contact's distance and point agree to this, in metres (measured
2026-12-20: within 0.12 mm in every state)."""
SPREAD = 1e-2
"""MuJoCo Warp's other contacts of a pair (at most 3, spread around the deepest on its
own choice of prisms) lie within this of one of MuJoCo's points, in metres (measured:
within 5.5 mm, on the torso of radius 0.25 m)."""
FLIPPED = np.array([0.0, 1.0, 0.0, 0.0])
"""Upside down: the torso is the walker's lowest geom."""


def _spots(arena) -> dict[str, np.ndarray]:
    """Places on the hill inside the walls: the steepest slope, the lowest dip, the
    highest crest, and the middle of a grid line between two of those."""
    half = arena.free_half_size - 1.0
    axis = np.linspace(-half, half, 41)
    xy = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
    h = arena.ground_height(xy)
    eps = 1e-3
    slope = np.hypot(arena.ground_height(xy + [eps, 0]) - h,
                     arena.ground_height(xy + [0, eps]) - h) / eps
    step = arena.terrain_size / (arena.heights.shape[0] - 1)
    edge = xy[np.argmax(slope)].copy()
    edge[0] = (np.round((edge[0] + arena.terrain_size / 2) / step) * step
               - arena.terrain_size / 2)  # onto a grid line
    return {"slope": xy[np.argmax(slope)], "dip": xy[np.argmin(h)],
            "crest": xy[np.argmax(h)], "edge": edge}


def _states(env) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per spot: the walker settled on its feet for 1 s of zero torque (MuJoCo), and
    the walker upside down with its torso 1 cm above the ground (inside the 2 cm
    margin)."""
    physics, arena = env.physics, env.task.arena
    model = physics.model.ptr
    data = mujoco.MjData(model)
    nv = model.nv
    states = {}
    for name, xy in _spots(arena).items():
        mujoco.mj_resetData(model, data)
        data.qpos[:] = physics.data.qpos
        data.qpos[:2] = xy
        data.qpos[2] = arena.ground_height(xy) + 0.75
        data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        data.qpos[7:] = 0.0
        data.qvel[:] = 0.0
        mujoco.mj_step(model, data, 100)
        states[f"feet on the {name}"] = (data.qpos.copy(), np.zeros(nv))
        flipped = data.qpos.copy()  # where the feet settled, which may have slid
        flipped[2] = arena.ground_height(flipped[None, :2])[0] + 0.25 + 0.01
        flipped[3:7] = FLIPPED
        states[f"torso on the {name}"] = (flipped, np.zeros(nv))
    return states


def _mujoco_contacts(model, qpos) -> dict[tuple[int, int], np.ndarray]:
    """MuJoCo's contacts at ``qpos``: (geom1, geom2) -> rows of (dist, x, y, z)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    out: dict[tuple[int, int], list] = {}
    for c in data.contact[:data.ncon]:
        out.setdefault((int(c.geom1), int(c.geom2)), []).append([c.dist, *c.pos])
    return {k: np.array(v) for k, v in out.items()}


def _warp_contacts(physics, world: int) -> dict[tuple[int, int], np.ndarray]:
    """MuJoCo Warp's contacts that enter the constraint solver, as _mujoco_contacts."""
    c = physics.data.contact
    n = min(int(physics.data.nacon.numpy()[0]), physics.data.naconmax)
    geom, worlds = c.geom.numpy()[:n], c.worldid.numpy()[:n]
    solved = (c.type.numpy()[:n] & warp_hfield.CONSTRAINT_FLAG) != 0
    rows = np.concatenate([c.dist.numpy()[:n, None], c.pos.numpy()[:n]], axis=1)
    out: dict[tuple[int, int], list] = {}
    for g, w, row, keep in zip(geom, worlds, rows, solved):
        if w == world and keep:
            out.setdefault((int(g[0]), int(g[1])), []).append(row)
    return {k: np.array(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def hill():
    env = neural_homeostat.load("thermal", seed=0)
    env.reset()
    states = _states(env)
    model = env.physics.model.ptr
    physics = warp_physics.WarpPhysics(model, env.physics.data.ptr,
                                       num_envs=len(states), substeps=5, device="cpu",
                                       nconmax=64, njmax=400)
    # Positions, then kinematics and the collision pass (with the correcting callback)
    # only: the contacts need no more, and warp compiles fewer kernels.
    physics.qpos.copy_(torch.as_tensor(np.stack([q for q, _ in states.values()])))
    wp, mjw = warp_physics.require_warp()
    with wp.ScopedDevice(physics.device):
        mjw.kinematics(physics.model, physics.data)
        mjw.collision(physics.model, physics.data)
    return env, states, physics


def test_the_hill_is_corrected_and_the_cpu_model_is_left_as_compiled(hill):
    env, _, physics = hill
    model = env.physics.model.ptr
    ground = env.physics.bind(env.task.arena.ground_geoms[0]).element_id
    assert physics.hfield_margins == {ground: pytest.approx(0.02)}
    assert physics.mj_model is model
    assert model.geom_margin[ground] == pytest.approx(0.01)  # what MuJoCo compiled
    assert model.geom_pos[ground][2] == 0.0


def test_heightfield_contacts_are_mujocos_within_a_millimetre(hill):
    env, states, physics = hill
    model = env.physics.model.ptr
    ground = env.physics.bind(env.task.arena.ground_geoms[0]).element_id
    torso = env.physics.bind(env.task.walker.root_body).element_id
    touched = set()
    for world, (name, (qpos, _)) in enumerate(states.items()):
        ref = {k: v for k, v in _mujoco_contacts(model, qpos).items() if ground in k}
        got = {k: v for k, v in _warp_contacts(physics, world).items() if ground in k}
        assert ref, name
        assert set(got) == set(ref), name  # the same geoms touch the hill
        for pair, rows in ref.items():
            warp_rows = got[pair]
            # the deepest contact of each pair is MuJoCo's deepest
            np.testing.assert_allclose(warp_rows[np.argmin(warp_rows[:, 0])],
                                       rows[np.argmin(rows[:, 0])], atol=TOLERANCE,
                                       err_msg=f"{name} {pair}")
            # and every other lies among MuJoCo's: a distance in the range of
            # MuJoCo's for the pair, below the margin, at a point near one of MuJoCo's
            # (Warp keeps at most 4 per pair, MuJoCo one per prism)
            margin = model.geom_margin[pair[0]] + model.geom_margin[pair[1]]
            for row in warp_rows:
                assert rows[:, 0].min() - TOLERANCE < row[0] < rows[:, 0].max() + TOLERANCE
                assert row[0] < margin, (name, pair)
                assert np.linalg.norm(rows[:, 1:] - row[1:], axis=1).min() < SPREAD
            assert len(warp_rows) <= len(rows), (name, pair)
            bodies = {int(model.geom_bodyid[g]) for g in pair}
            touched.add("torso" if torso in bodies else "foot")
    assert touched == {"torso", "foot"}


def test_the_constraint_flag_is_mujoco_warps():
    from mujoco_warp._src.types import ContactType
    assert warp_hfield.CONSTRAINT_FLAG == int(ContactType.CONSTRAINT)


def test_the_margins_of_a_heightfields_partners_must_agree():
    env = neural_homeostat.load("thermal", seed=0)
    env.reset()
    model = env.physics.model.ptr
    torso = env.physics.bind(env.task.walker.root_body).element_id
    geom = int(np.flatnonzero(model.geom_bodyid == torso)[0])
    saved = model.geom_margin[geom]
    model.geom_margin[geom] = 0.03
    try:
        with pytest.raises(warp_physics.WarpUnsupportedError, match="one margin"):
            warp_physics.check_supported(model)
    finally:
        model.geom_margin[geom] = saved
    assert warp_physics.check_supported(model)


def test_a_model_that_sleeps_is_refused_not_corrected_twice():
    env = neural_homeostat.load("thermal", seed=0)
    env.reset()
    model = env.physics.model.ptr
    saved = model.opt.enableflags
    model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    try:
        with pytest.raises(warp_physics.WarpUnsupportedError, match="sleeping"):
            warp_physics.check_supported(model)
    finally:
        model.opt.enableflags = saved
    assert warp_physics.check_supported(model)
