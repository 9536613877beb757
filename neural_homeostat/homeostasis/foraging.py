"""Simulator-free foraging world: the food lattice, eating, respawn and range sensing.

Plain numpy, batched over a leading axis where it matters for speed; eating and the
range sensor also run on torch tensors. The composer task and the batched env call
these same functions, so both see the same world.
"""

from __future__ import annotations

import numpy as np

from neural_homeostat.homeostasis.xp import array_namespace, asarray, constant


def lattice_points(extent: float, spacing: float) -> np.ndarray:
    """Points of the even lattice ``{-extent, -extent + spacing, ..., extent}^2``.

    Args:
      extent: half-width of the lattice, in metres.
      spacing: distance between neighbouring points, in metres.

    Returns:
      An array of shape ``(n_points, 2)``, row-major over (x, y).
    """
    if not spacing > 0:
        raise ValueError(f"lattice spacing must be > 0, got {spacing}")
    if not extent >= 0:
        raise ValueError(f"lattice extent must be >= 0, got {extent}")
    n = int(np.floor(2 * extent / spacing + 1e-9)) + 1
    axis = -extent + spacing * np.arange(n)
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel()], axis=-1)


def check_capacity(n_food: int, n_points: int, spacing: float,
                   min_distance: float) -> None:
    """Raises ValueError when ``n_food`` balls cannot always find a free lattice point."""
    if n_food < 0:
        raise ValueError(f"food counts must be >= 0, got a total of {n_food}")
    # Lattice points strictly closer than min_distance to any position lie in an open
    # square of side 2 * min_distance, which holds at most ceil(2 r / s)^2 of them.
    blocked = min(n_points, int(np.ceil(2 * min_distance / spacing)) ** 2)
    if n_food + blocked > n_points:
        raise ValueError(
            f"{n_food} food balls do not fit on a lattice of {n_points} points when up "
            f"to {blocked} points near the walker ({min_distance} m) are excluded")


def sample_free_point(random_state: np.random.RandomState, points: np.ndarray,
                      occupied: np.ndarray, walker_xy: np.ndarray,
                      min_distance: float) -> int:
    """Index of a uniformly drawn lattice point that is free and far enough from the walker.

    Args:
      random_state: the episode's random state (the only source of randomness).
      points: lattice points, ``(n_points, 2)``.
      occupied: boolean mask of occupied points, ``(n_points,)``.
      walker_xy: the walker's torso position, ``(2,)``, in metres.
      min_distance: balls are never placed strictly closer than this to the walker.
    """
    dist = np.linalg.norm(points - np.asarray(walker_xy)[None, :2], axis=-1)
    candidates = np.flatnonzero(~occupied & (dist >= min_distance))
    if candidates.size == 0:
        raise RuntimeError("no free lattice point is left for a food ball")
    return int(candidates[random_state.randint(candidates.size)])


def place_all(random_state: np.random.RandomState, points: np.ndarray, n_food: int,
              walker_xy: np.ndarray, min_distance: float) -> np.ndarray:
    """Lattice indices for ``n_food`` balls, drawn one after another without overlap."""
    occupied = np.zeros(len(points), dtype=bool)
    idx = np.empty(n_food, dtype=np.int64)
    for i in range(n_food):
        idx[i] = sample_free_point(random_state, points, occupied, walker_xy,
                                   min_distance)
        occupied[idx[i]] = True
    return idx


def eaten_mask(walker_xy: np.ndarray, food_xy: np.ndarray, radius: float) -> np.ndarray:
    """True for every ball whose centre is strictly closer than ``radius`` to the torso.

    Args:
      walker_xy: ``(..., 2)`` torso positions.
      food_xy: ``(..., n_food, 2)`` ball positions (numpy or torch).
    """
    xp = array_namespace(food_xy, walker_xy)
    d = food_xy - asarray(xp, walker_xy, like=food_xy)[..., None, :2]
    return xp.einsum("...i,...i->...", d, d) < radius * radius


def occupied_points(points: np.ndarray, food_xy: np.ndarray) -> np.ndarray:
    """Mask of lattice points on which a ball (given by its xy) sits."""
    if len(food_xy) == 0:
        return np.zeros(len(points), dtype=bool)
    d = np.abs(points[:, None, :] - np.asarray(food_xy)[None, :, :2]).max(axis=-1)
    return np.any(d < 1e-6, axis=1)


def respawn(random_state: np.random.RandomState, points: np.ndarray,
            food_xy: np.ndarray, eaten: np.ndarray, walker_xy: np.ndarray,
            min_distance: float) -> np.ndarray:
    """Moves every eaten ball to a fresh lattice point, in slot order.

    A fresh point is one no uneaten ball occupies and that is at least
    ``min_distance`` from the walker. Returns the new ``(n_food, 2)`` positions.
    """
    food_xy = np.array(food_xy, dtype=np.float64, copy=True)
    eaten = np.asarray(eaten, dtype=bool)
    slots = np.flatnonzero(eaten)
    if slots.size == 0:
        return food_xy
    occupied = occupied_points(points, food_xy[~eaten])
    for s in slots:
        i = sample_free_point(random_state, points, occupied, walker_xy, min_distance)
        food_xy[s] = points[i]
        occupied[i] = True
    return food_xy


def heading(xmat: np.ndarray) -> np.ndarray:
    """Yaw of the torso's x axis projected on the floor, from flattened ``(..., 9)`` xmat."""
    xmat = np.asarray(xmat)
    return np.arctan2(xmat[..., 3], xmat[..., 0])


def quat_yaw(quat: np.ndarray) -> np.ndarray:
    """Yaw of the torso's x axis projected on the floor, from ``(..., 4)`` quaternions
    ``(w, x, y, z)`` (``qpos[3:7]``), normalised first (numpy or torch, float64): the
    batched and GPU envs' :func:`heading`, which needs the rotation matrix."""
    xp = array_namespace(quat)
    # np.linalg.norm's own arithmetic (numpy's sum is its add.reduce), without its
    # dispatch: this runs every step.
    q = quat / xp.sqrt(xp.sum(quat * quat, axis=-1, keepdims=True))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return xp.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def range_sensor(walker_xy: np.ndarray, yaw: np.ndarray, food_xy: np.ndarray,
                 food_kind: np.ndarray, n_kinds: int, n_bins: int,
                 max_range: float) -> np.ndarray:
    """The egocentric range sensor, one block of ``n_bins`` per food kind.

    For each ball within ``max_range``: ``angle = atan2(dy, dx) - yaw`` wrapped to
    ``(-pi, pi]``, ``bin = floor((angle + pi) / (2 pi / n_bins))`` (bin 0 looks straight
    back, bin ``n_bins / 2`` starts straight ahead and turns left), value
    ``1 - distance / max_range``. A bin holds its nearest ball's value; empty bins are 0.

    Args:
      walker_xy: ``(B, 2)`` torso positions, in metres.
      yaw: ``(B,)`` headings, in radians.
      food_xy: ``(B, n_food, 2)`` ball positions.
      food_kind: ``(n_food,)`` kind index of each ball slot.
      n_kinds, n_bins, max_range: layout of the sensor.

    Returns:
      ``(B, n_kinds * n_bins)`` float32 readings, kind-major.
    """
    xp = array_namespace(food_xy, walker_xy, yaw)
    walker_xy = asarray(xp, walker_xy, dtype=xp.float64)
    d = asarray(xp, food_xy, dtype=xp.float64, like=walker_xy) - walker_xy[:, None, :2]
    dist = xp.sqrt(xp.einsum("bni,bni->bn", d, d))
    angle = xp.atan2(d[..., 1], d[..., 0]) - asarray(xp, yaw, like=walker_xy)[:, None]
    angle = np.pi - xp.remainder(np.pi - angle, 2 * np.pi)  # wrap to (-pi, pi]
    width = 2 * np.pi / n_bins
    bins = xp.astype(xp.floor((angle + np.pi) / width), xp.int64) % n_bins
    value = xp.where(dist < max_range, 1.0 - dist / max_range, 0.0)
    batch, n_food = dist.shape
    if n_food == 0:
        return xp.zeros((batch, n_kinds * n_bins), dtype=xp.float32)
    kind = constant(xp, food_kind, dtype=xp.int64, like=walker_xy)
    flat = kind[None, :] * n_bins + bins  # (B, n_food): each ball's bin
    # A bin reads its nearest ball's value (the largest); the values are >= 0, so an
    # empty bin reads 0. (The maximum picks a value, so both spellings agree exactly.)
    if xp is np:  # a scatter: a fifth of the cost of the dense form on small batches
        out = np.zeros((batch, n_kinds * n_bins))
        np.maximum.at(out, (np.arange(batch)[:, None], flat), value)
        return out.astype(np.float32)
    slots = xp.arange(n_kinds * n_bins, device=walker_xy.device)  # made on the device
    out = xp.max(xp.where(flat[:, :, None] == slots, value[:, :, None], 0.0), axis=1)
    return xp.astype(out, xp.float32)
