"""Heightfield contacts on MuJoCo Warp where MuJoCo puts them (the thermal task's hill).

MuJoCo and MuJoCo Warp both collide a geom with a heightfield prism by prism (two
triangular prisms per grid cell), with a convex collider that inflates the shapes by
the pair's contact margin ``m``. Both find a contact while the real gap ``g`` between
the geom and the surface is below ``m``, but they inflate differently:

- MuJoCo (``mjc_ConvexHField``) inflates the prism and the geom by ``m / 2`` each,
  and reports ``dist = m + d``, where ``d`` (< 0) is the penetration of the inflated
  shapes: the real gap ``g``. The contact point is halfway across the gap.
- MuJoCo Warp 4.1.0 and 4.2.0 (``ccd_hfield_kernel_builder`` in
  ``mujoco_warp/_src/collision_convex.py``) raise the prism's top by the whole ``m``
  *and* inflate the geom by ``m / 2``, and report ``d`` itself: ``g - 1.5 m``, a contact
  ``1.5 m`` closer than MuJoCo's (-0.0105 m where MuJoCo has 0.0195 m for the walker
  at rest with the reference's 0.02 m), at a point ``m / 4`` further from the surface
  (``results/diagnostics/2026-12-20_warp-hfield/``).

This module changes neither the model MuJoCo compiles nor the one MuJoCo Warp gets.
After each collision pass, MuJoCo Warp's ``contactfilter`` callback runs
:class:`HFieldContacts`, which gives the heightfield's contacts MuJoCo's values:
``dist = d + 1.5 m``, ``includemargin = m`` and the point moved ``m / 4`` back along
the normal, towards the surface; a contact whose real gap is ``m`` or more (Warp's
inflated shapes touch up to ``1.5 m``) is taken out of the constraint solver, as MuJoCo
never makes it. What remains different is MuJoCo Warp's own choice of
at most 4 contacts per geom pair (MuJoCo keeps one per prism), and, on a slope of angle
``a``, a prism raised along z where MuJoCo inflates along the surface normal: the
distance is then ``m (1 - cos a)`` short (0.4 mm at 0.2 rad, the hill's steepest is
less). ``tests/envs/test_warp_hfield.py`` compares the contacts on the hill with
MuJoCo's.

Imported only by :class:`~neural_homeostat.envs.warp_physics.WarpPhysics`, after
``warp`` is known to be installed.
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp


class HFieldUnsupportedError(ValueError):
    """The heightfield's contacts cannot be made MuJoCo's here (the message says why)."""


CONVEX_PARTNERS = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE))
"""Geom types whose heightfield contacts are corrected (and tested): the walker's.
MuJoCo Warp's collider shrinks these to a point or a segment and inflates that by their
radius and ``m / 2``, which the correction's ``1.5 m`` relies on; other types are
refused."""


def _can_collide(model: mujoco.MjModel, a: int, b: int) -> bool:
    """MuJoCo's contype/conaffinity rule (the world's own geoms never collide)."""
    if model.geom_bodyid[a] == model.geom_bodyid[b]:
        return False
    return bool((model.geom_contype[a] & model.geom_conaffinity[b])
                or (model.geom_contype[b] & model.geom_conaffinity[a]))


def hfield_margins(model: mujoco.MjModel) -> dict[int, float]:
    """The pair margin (metres) of every heightfield geom that has contacts, by geom id.

    Raises :class:`HFieldUnsupportedError` where one number cannot stand for the
    heightfield's pairs: partners with different margins, a gap, an explicit
    ``<pair>`` with the heightfield, or a partner that is not a sphere or a capsule;
    and for a model that enables sleeping (MuJoCo Warp's second collision pass would
    meet the correction twice)."""
    hfields = np.flatnonzero(model.geom_type == int(mujoco.mjtGeom.mjGEOM_HFIELD))
    margins = {}
    for h in hfields:
        partners = [g for g in range(model.ngeom) if g != h and _can_collide(model, h, g)]
        if not partners:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(h)) or f"geom {h}"
        if model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
            # with sleeping on, MuJoCo Warp runs a second collision pass that appends
            # contacts, and the callback would correct the first pass's twice
            raise HFieldUnsupportedError(
                f"the heightfield {name!r} has contacts and the model enables sleeping; "
                "the warp backend corrects heightfield contacts without sleeping only")
        pair = {float(model.geom_margin[h] + model.geom_margin[g]) for g in partners}
        if len(pair) > 1:
            raise HFieldUnsupportedError(
                f"the heightfield {name!r} has contacts with margins {sorted(pair)} m; "
                "the warp backend needs one margin for all of them")
        if model.geom_gap[h] != 0 or any(model.geom_gap[g] != 0 for g in partners):
            raise HFieldUnsupportedError(
                f"the heightfield {name!r} has contacts with a gap; the warp backend "
                "needs gap 0 there")
        if model.npair and np.isin(model.pair_geom1, h).any() | np.isin(
                model.pair_geom2, h).any():
            raise HFieldUnsupportedError(
                f"the heightfield {name!r} has explicit <pair> contacts; the warp "
                "backend needs its contacts from contype/conaffinity")
        others = sorted({mujoco.mjtGeom(model.geom_type[g]).name for g in partners
                         if int(model.geom_type[g]) not in CONVEX_PARTNERS})
        if others:
            raise HFieldUnsupportedError(
                f"the heightfield {name!r} collides with {', '.join(others)} geoms; the "
                "warp backend corrects its contacts with spheres and capsules only")
        margins[int(h)] = pair.pop()
    return margins


CONSTRAINT_FLAG = wp.constant(1)
"""MuJoCo Warp's ``ContactType.CONSTRAINT`` bit of a contact's ``type``: the contact
enters the constraint solver."""


@wp.kernel
def _restore_contacts(nacon: wp.array(dtype=int), geom: wp.array(dtype=wp.vec2i),
                      margin: wp.array(dtype=float), frame: wp.array(dtype=wp.mat33),
                      dist: wp.array(dtype=float), pos: wp.array(dtype=wp.vec3),
                      includemargin: wp.array(dtype=float), kind: wp.array(dtype=int)):
    i = wp.tid()
    if i >= nacon[0]:
        return
    pair = geom[i]
    m = wp.max(margin[pair[0]], margin[pair[1]])
    if m <= 0.0:
        return
    # the normal points from geom 1 to geom 2; the point moves towards the heightfield
    side = wp.where(margin[pair[0]] > 0.0, 1.0, -1.0)
    normal = wp.vec3(frame[i][0, 0], frame[i][0, 1], frame[i][0, 2])
    dist[i] = dist[i] + 1.5 * m
    pos[i] = pos[i] - (0.25 * m * side) * normal
    includemargin[i] = m
    # Warp's inflated shapes also touch where the real gap is in [m, 1.5 m), where
    # MuJoCo finds no contact: such a contact leaves the constraint solver.
    if dist[i] >= m and (kind[i] & CONSTRAINT_FLAG) != 0:
        kind[i] = kind[i] - CONSTRAINT_FLAG


class HFieldContacts:
    """MuJoCo Warp's ``contactfilter`` callback that gives the heightfields' contacts
    MuJoCo's distance, margin and point (see the module docstring).

    Args:
      margins: pair margin per heightfield geom id (:func:`hfield_margins`).
      ngeom: the model's geom count.
      device: the warp device the model lives on.
    """

    def __init__(self, margins: dict[int, float], ngeom: int, device: str) -> None:
        table = np.zeros(ngeom, dtype=np.float32)
        for h, m in margins.items():
            table[h] = m
        self.margins = dict(margins)
        self._margin = wp.array(table, dtype=float, device=device)

    def __call__(self, m, d) -> None:
        c = d.contact
        wp.launch(_restore_contacts, dim=d.naconmax,
                  inputs=[d.nacon, c.geom, self._margin, c.frame],
                  outputs=[c.dist, c.pos, c.includemargin, c.type])


__all__ = ["HFieldContacts", "HFieldUnsupportedError", "hfield_margins"]
