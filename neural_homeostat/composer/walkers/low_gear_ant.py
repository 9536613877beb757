"""The low-gear quadruped "Ant": 8 hinge motors, ctrlrange [-1, 1], gear 30 (SPEC 1)."""

from __future__ import annotations

import dataclasses

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable
from dm_control.locomotion.walkers import base


@dataclasses.dataclass(frozen=True)
class AntBody:
    """Morphology of the low-gear Ant. Lengths in metres, angles in degrees.

    The defaults are the paper's ``LowGearAnt``: total mass about 0.91 kg. Joint ranges
    are given in degrees and compiled in radians (composer models use radians).
    """

    torso_radius: float = 0.25
    leg_radius: float = 0.08
    hip_length: float = 0.2 * np.sqrt(2.0)
    thigh_length: float = 0.2 * np.sqrt(2.0)
    shin_length: float = 0.4 * np.sqrt(2.0)
    density: float = 5.0
    friction: tuple[float, float, float] = (1.0, 0.5, 0.5)
    armature: float = 1.0
    damping: float = 1.0
    hip_range: tuple[float, float] = (-30.0, 30.0)
    ankle_range: tuple[float, float] = (30.0, 70.0)
    gear: float = 30.0
    ctrl_range: tuple[float, float] = (-1.0, 1.0)
    initial_height: float = 0.75


# Legs in the Ant's order: 1 front-left, 2 front-right, 3 back, 4 right-back.
# Each leg points along (sx, sy) diagonally; legs 2 and 3 bend the other way.
_LEGS = ((1, 1.0, 1.0, 1.0), (2, -1.0, 1.0, -1.0), (3, -1.0, -1.0, -1.0),
         (4, 1.0, -1.0, 1.0))
# Actuated joints in the order of the action vector (as in the reference Ant).
_ACTUATOR_ORDER = ("hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2",
                   "hip_3", "ankle_3")


class LowGearAnt(base.Walker):
    """A four-legged walker with 8 torque motors and a spherical torso."""

    def _build(self, name: str = "walker", body: AntBody = AntBody()) -> None:
        self._body_params = body
        root = mjcf.RootElement(model=name)
        root.default.joint.set_attributes(
            armature=body.armature, damping=body.damping, limited=True)
        root.default.geom.set_attributes(
            conaffinity=0, condim=3, density=body.density, friction=body.friction,
            margin=0.01, rgba=(0.8, 0.6, 0.4, 1.0))
        root.default.motor.set_attributes(ctrllimited=True, ctrlrange=body.ctrl_range,
                                          gear=(body.gear,))
        self._mjcf_root = root
        self._torso = root.worldbody.add("body", name="torso")
        self._torso.add("geom", name="torso_geom", type="sphere",
                        size=(body.torso_radius,))
        self._torso.add("camera", name="egocentric", pos=(0.25, 0, 0.1),
                        xyaxes=(0, -1, 0, 0.2, 0, 1), fovy=90)
        self._torso.add("camera", name="follow", mode="trackcom", pos=(0, -4, 2.5),
                        xyaxes=(1, 0, 0, 0, 0.55, 0.85))
        joints = {}
        for leg, sx, sy, bend in _LEGS:
            unit = np.array([sx, sy, 0.0]) / np.sqrt(2.0)
            hip_end = unit * body.hip_length
            thigh_end = unit * body.thigh_length
            upper = self._torso.add("body", name=f"leg_{leg}")
            upper.add("geom", name=f"hip_geom_{leg}", type="capsule",
                      fromto=np.concatenate([np.zeros(3), hip_end]),
                      size=(body.leg_radius,))
            thigh = upper.add("body", name=f"thigh_{leg}", pos=hip_end)
            joints[f"hip_{leg}"] = thigh.add(
                "joint", name=f"hip_{leg}", type="hinge", axis=(0, 0, 1),
                range=np.deg2rad(body.hip_range))
            thigh.add("geom", name=f"thigh_geom_{leg}", type="capsule",
                      fromto=np.concatenate([np.zeros(3), thigh_end]),
                      size=(body.leg_radius,))
            shin = thigh.add("body", name=f"shin_{leg}", pos=thigh_end)
            # The ankle axis is horizontal and perpendicular to the leg.
            axis = (-sy * bend, sx * bend, 0.0)
            lo, hi = body.ankle_range
            ankle_range = (lo, hi) if bend > 0 else (-hi, -lo)
            joints[f"ankle_{leg}"] = shin.add(
                "joint", name=f"ankle_{leg}", type="hinge", axis=axis,
                range=np.deg2rad(ankle_range))
            shin.add("geom", name=f"shin_geom_{leg}", type="capsule",
                     fromto=np.concatenate([np.zeros(3), unit * body.shin_length]),
                     size=(body.leg_radius,))
        self._joints = list(joints.values())  # tree order, as in qpos
        self._actuators = [root.actuator.add("motor", name=n, joint=joints[n])
                           for n in _ACTUATOR_ORDER]

    @property
    def body(self) -> AntBody:
        """The morphology this walker was built with."""
        return self._body_params

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @composer.cached_property
    def root_body(self):
        return self._torso

    @composer.cached_property
    def actuators(self):
        return tuple(self._actuators)

    @composer.cached_property
    def observable_joints(self):
        """The 8 hinges in tree order (hip_1, ankle_1, ..., ankle_4), as in qpos."""
        return tuple(self._joints)

    @composer.cached_property
    def root_joint(self):
        """The free joint composer adds when the walker is attached to an arena."""
        return mjcf.get_frame_freejoint(self._mjcf_root)

    def initial_qpos(self) -> np.ndarray:
        """Upright pose: torso at the initial height, all joints at 0, ``(15,)``."""
        qpos = np.zeros(15)
        qpos[2] = self._body_params.initial_height
        qpos[3] = 1.0
        return qpos

    def _build_observables(self) -> "LowGearAntObservables":
        return LowGearAntObservables(self)


class LowGearAntObservables(composer.Observables):
    """Proprioception in the paper's order: free-joint qpos[2:], joint angles, velocities."""

    @composer.observable
    def proprioception(self):
        walker = self._entity

        def read(physics) -> np.ndarray:
            free = physics.bind(walker.root_joint)
            hinges = physics.bind(walker.observable_joints)
            return np.concatenate([free.qpos[2:], hinges.qpos, free.qvel, hinges.qvel])

        return observable.Generic(read)
