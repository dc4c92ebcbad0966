"""Faults of the robot as scenario data: a payload added in flight, odometry noise and bias.

The faults of the camera live in ``camera`` (``CameraSetup``), those of the
target's path in ``target`` (``path: waypoints``) and the laser's range noise
in ``range_sensor.range_noise_std_m``; this module holds the robot's, under the
scenario's ``robot_faults``:

- ``payload``: ``{body: camera_link | platform, mass_kg, time_s}``: from
  ``time_s`` the body's mass parameter in the plant's context is its default
  mass plus ``mass_kg`` (:func:`apply_payload`; its spatial inertia per unit
  mass, hence its centre of mass, is unchanged). Multibody plant only.
- ``odometry``: bias and seeded noise of the q and v the station exports to
  the controller (``mmvs_drake.robot.odometry``).
- ``outage``: a sensor that goes stale, ``{camera | odometry | laser: {start_s, end_s,
  mode}}``: it repeats its last output (``freeze``) or gives NaN (``nan``)
  (``mmvs_drake.scenarios.outage``).

Everything is off by default.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Context

from mmvs_drake.checks import require_in, require_nonnegative, require_positive
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import check_payload, robot_limits
from mmvs_drake.robot.odometry import OdometryParams
from mmvs_drake.scenarios.outage import Outage


@dataclass
class Payload:
    """A mass added to a body of the robot at a given time.

    Attributes
    ----------
    body : "camera_link" or "platform".
    mass_kg : the added mass (kg, > 0).
    time_s : when it is added (s, >= 0; at 0 the robot starts with it).
    """

    body: str = "camera_link"
    mass_kg: float = 1.0
    time_s: float = 0.0

    def validate(self, prefix: str = "robot_faults.payload", robot: Robot | None = None) -> None:
        """Raise ``ValueError`` naming the first invalid field; with ``robot``, also a body
        it does not have or a mass above the body's rating."""
        require_positive(f"{prefix}.mass_kg", self.mass_kg)
        require_nonnegative(f"{prefix}.time_s", self.time_s)
        if robot is None:
            return
        require_in(f"{prefix}.body", self.body, sorted(robot_limits(robot).payload_rating_kg))
        try:  # A payload above the body's rating is refused before the run.
            check_payload(self.mass_kg, self.body, robot)
        except ValueError as err:
            raise ValueError(f"{prefix}.mass_kg: {err}") from None


@dataclass
class SensorOutages:
    """Outages of the robot's sensors (:class:`~mmvs_drake.scenarios.outage.Outage`; none
    by default).

    Attributes
    ----------
    camera : its ``features_px``, ``valid`` and ``frame_index``.
    odometry : its ``q`` and ``v``.
    laser : its ``range_distance_m`` and ``range_incidence_rad``.
    """

    camera: Optional[Outage] = None
    odometry: Optional[Outage] = None
    laser: Optional[Outage] = None

    def validate(self, prefix: str = "robot_faults.outage") -> None:
        for name in ("camera", "odometry", "laser"):
            outage = getattr(self, name)
            if outage is not None:
                outage.validate(f"{prefix}.{name}")


@dataclass
class RobotFaults:
    """The robot's faults (none by default).

    Attributes
    ----------
    payload : a :class:`Payload`, or ``null`` (None): none.
    odometry : bias and noise of the reported q and v (``OdometryParams``),
        seeded by the scenario's ``seed``.
    outage : stale sensors (:class:`SensorOutages`).
    """

    payload: Optional[Payload] = None
    odometry: OdometryParams = field(default_factory=OdometryParams)
    outage: SensorOutages = field(default_factory=SensorOutages)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "robot_faults", robot: Robot | None = None) -> None:
        """Raise ``ValueError`` naming the first invalid field (sizes and ratings:
        ``robot``'s, when given)."""
        if self.payload is not None:
            self.payload.validate(f"{prefix}.payload", robot)
        self.odometry.validate(f"{prefix}.odometry", robot)
        self.outage.validate(f"{prefix}.outage")


def check_plant(faults: RobotFaults, plant_kind: str, prefix: str = "robot_faults") -> None:
    """Refuse a payload for any plant but the multibody one (the reduced plant has no masses)."""
    if faults.payload is not None and plant_kind != "multibody":
        raise ValueError(
            f"{prefix}.payload needs robot.plant = multibody (the {plant_kind} plant has no "
            "body masses to change), got robot.plant = " + repr(plant_kind)
        )


def payload_mass_kg(
    plant: MultibodyPlant, instance: ModelInstanceIndex, payload: Payload
) -> float:
    """The body's mass (kg) with the payload: its default mass plus ``payload.mass_kg``."""
    return plant.GetBodyByName(payload.body, instance).default_mass() + payload.mass_kg


def apply_payload(
    plant: MultibodyPlant, instance: ModelInstanceIndex, plant_context: Context, payload: Payload
) -> bool:
    """Set the body's mass in ``plant_context`` if the payload is due (t >= ``time_s``).

    Returns whether the payload is on. Idempotent: the mass is set from the
    body's default, never accumulated.
    """
    if plant_context.get_time() < payload.time_s - 1e-12:
        return False
    body = plant.GetBodyByName(payload.body, instance)
    mass = payload_mass_kg(plant, instance, payload)
    if not np.isclose(body.get_mass(plant_context), mass, rtol=0, atol=1e-12):
        body.SetMass(plant_context, mass)
    return True
