"""What a controller of the station is: the contract every controller implements.

A controller reads the station's sensors (:data:`SENSOR_PORTS`), never its ground truth
(:data:`TRUTH_PORTS`), and drives the robot by one output, ``v_ref``: the velocity
references of the robot's own servos, ``[u, ω, θ̇1 … θ̇n]`` (``[u, v_y, ω, …]`` on an
omnidirectional base; m/s, rad/s). docs/controllers.md shows how to write one::

    @dataclass
    class MyConfig:                  # the scenario's ``controller`` section (typed YAML)
        gain: float = 0.5

    class MyController(Controller):
        Config = MyConfig
        description = "a proportional IBVS"
        signals = {"xi_tilde": "xi_tilde_px"}   # logged signal -> output port

        def make_system(self) -> System:        # inputs named after station outputs
            return MyLeafSystem(self.config, self.station)

``mmvs run SCENARIO --controller my_module:MyController`` runs it with the toolkit's
metrics, figures, fault catalogue and campaigns (:mod:`mmvs_drake.control.registry`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import DiagramBuilder, System

from mmvs_drake.control.timing import LoopTiming
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.limits import RobotLimits
from mmvs_drake.robot.range_sensor import RangeSensorParams
from mmvs_drake.vision.camera import CameraParams

#: The station's outputs a controller may read: what a real robot's sensors give.
SENSOR_PORTS = {
    "q": "[x, y, ψ, θ1 … θn] from the odometry (m, rad)",
    "v": "the robot's velocities as its encoders measure them (m/s, rad/s)",
    "features_px": "[u1, v1, u2, v2] of the markers (px from the principal point), NaN unseen",
    "valid": "1.0 / 0.0 per marker",
    "frame_index": "index of the frame on features_px (−1 before the first)",
    "X_WC_frame": "the camera's pose in W at the frame's capture (RigidTransform)",
    "range_distance_m": "the laser's nearest distance d (m)",
    "range_incidence_rad": "its incidence α (rad, positive to the platform's right)",
    "color_image": "the rendered camera's image (ImageRgba8U; rendered camera only)",
    "tag_corners_px": "the tags' corners [u, v] × 4 per marker (px, ideal camera; tags only)",
}
#: The station's ground truth (for metrics and logs): never a controller's input.
TRUTH_PORTS = (
    "q_true",
    "v_true",
    "X_WC",
    "features_true_px",
    "tag_poses_true",
    "target_p_WM",
    "target_v_W",
    "target_positions",
    "query_object",
)


@dataclass(frozen=True)
class StationInfo:
    """What a controller may know of the station it drives: the robot, its camera and
    laser as their data sheets give them, the loop's timing, and the task. No ground truth.

    Attributes
    ----------
    robot : the robot (sizes, names, description).
    kinematics : its kinematics (``X_WC(q)``, ``camera_jacobian(q)`` as [linear; angular]
        in W, the arm's manipulability).
    limits : its limits (velocity, acceleration, joints).
    timing : the loop's timing: the frame period and when each stage updates
        (:class:`~mmvs_drake.control.timing.LoopTiming`; a controller's command stage is
        ``timing.offset_s("kinematic_controller")``).
    camera : the camera's intrinsics, rate and noise figure (:class:`CameraParams`).
    range_sensor : the laser's field of view, range and rate.
    xi_d_px : the task's desired features ``[u1, v1, v2]`` (px).
    marker_separation_m : Δh of the target's markers (m), known to the controller.
    chi_reference : the robot's reference platform χ: its identified one, or the reduced
        plant's own when that runs (what the experiments' initial_chi_error is relative to).
    target_max_accel_mps2 : the largest acceleration of the target's model (m/s²), the
        manoeuvre a tracker is designed for (the task says what the target may do, not
        where it is; :func:`~mmvs_drake.scenarios.target_motion.max_acceleration_mps2`).
    seed : the run's seed, for a controller's own random choices.
    markers : the target's markers, as a lab knows its target: the paper's spheres
        (:class:`~mmvs_drake.vision.markers.SphereMarkers`) or tags, with their ids and
        size (None: the spheres).
    """

    robot: Robot
    kinematics: RobotKinematics
    limits: RobotLimits
    timing: LoopTiming
    camera: CameraParams
    range_sensor: RangeSensorParams
    xi_d_px: np.ndarray
    marker_separation_m: float
    chi_reference: np.ndarray
    target_max_accel_mps2: float
    seed: int = 0
    markers: object = None


@dataclass
class NoConfig:
    """The config of a controller that has no parameters."""


class Controller:
    """Base class of a controller of the station (see the module docstring).

    Class attributes
    ----------------
    Config : the dataclass of its parameters, loaded from the scenario's ``controller``
        section by ``yaml_load_typed`` (a wrong key or value fails at load, named).
    description : one line for ``mmvs list``.
    signals : the signals it offers for logging beyond ``v_ref``: signal name → the name
        of an output port of its system (e.g. ``{"v_c": "v_c", "chi_hat": "chi_hat"}``).
        The figures and metrics that read a signal it does not offer are skipped. The
        toolkit's figures know ``v_c`` (the kinematic command, num_v), ``chi_hat`` (a
        parameter estimate), ``xi`` (the features it used, [u1, v1, v2] px),
        ``stopped`` (1.0 in a safe stop), ``target_v_hat`` (its estimate of the target's
        velocity in W, 3), ``arm_manipulability`` (1).
    derived : config fields the controller sets from the station (dotted paths in its
        Config → where the value comes from); a scenario that sets one is refused.
    variants : named presets, each a config layer (``{"adaptive": {"mode": "fixed"}}``),
        chosen as ``NAME+VARIANT`` (``paper+fixed``).

    An instance holds ``config`` (its Config, complete) and ``station`` (a
    :class:`StationInfo`); :meth:`make_system` builds its System.
    """

    Config: ClassVar[type] = NoConfig
    description: ClassVar[str] = ""
    signals: ClassVar[Mapping[str, str]] = {}
    derived: ClassVar[Mapping[str, str]] = {}
    variants: ClassVar[Mapping[str, Mapping]] = {}

    def __init__(self, config, station: StationInfo):
        if not isinstance(config, self.Config):
            kind = type(config).__name__
            raise TypeError(f"{type(self).__name__} takes a {self.Config.__name__}, got {kind}")
        self.config = config
        self.station = station

    @classmethod
    def validate_config(cls, config, robot: Robot | None, prefix: str = "controller") -> None:
        """Raise ``ValueError`` naming the field of ``config`` that is wrong, or (with
        ``robot``) does not fit ``robot``; called after each layer a scenario loads (Drake's
        YAML loader sets fields without calling ``__post_init__``). The default runs the
        config's ``validate()``, else its ``__post_init__``."""
        check = getattr(config, "validate", None) or getattr(config, "__post_init__", None)
        if check is not None:
            check()

    @classmethod
    def label(cls, name: str, config) -> str:
        """How runs name this controller with this config (metrics, tables): ``name``."""
        return name

    def make_system(self) -> System:
        """The controller's System: input ports named after the station's outputs it reads
        (a subset of :data:`SENSOR_PORTS`), an output ``v_ref`` (num_v), and the outputs
        :attr:`signals` names."""
        raise NotImplementedError(f"{type(self).__name__} must implement make_system()")

    def add_to(self, builder: DiagramBuilder, station: System) -> System:
        """Adds :meth:`make_system` to ``builder`` as the subsystem ``controller`` and wires
        it to ``station`` by port name: each of its inputs from the station's output of the
        same name, the station's ``v_ref`` from its ``v_ref``.

        Raises
        ------
        ValueError
            An input that is ground truth or no sensor of the station, a missing ``v_ref``
            output, or a :attr:`signals` entry that names no output.
        """
        system = self.make_system()
        system.set_name("controller")
        check_ports(type(self).__name__, system, station, self.station.robot, self.signals)
        builder.AddSystem(system)
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            builder.Connect(station.GetOutputPort(port.get_name()), port)
        builder.Connect(system.GetOutputPort("v_ref"), station.GetInputPort("v_ref"))
        return system


def check_ports(
    name: str, system: System, station: System, robot: Robot, signals: Mapping[str, str]
) -> None:
    """Raise ``ValueError`` unless ``system`` is a controller of ``station`` (see
    :meth:`Controller.add_to`)."""
    known = ", ".join(p for p in SENSOR_PORTS if station.HasOutputPort(p))
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i).get_name()
        if port in TRUTH_PORTS:
            raise ValueError(
                f"controller {name} reads {port!r}, the station's ground truth; a controller "
                f"reads the sensors only: {known}"
            )
        if port not in SENSOR_PORTS or not station.HasOutputPort(port):
            raise ValueError(
                f"controller {name} has an input {port!r} that is no sensor of the station; "
                f"its sensors are {known}"
            )
    if not system.HasOutputPort("v_ref"):
        raise ValueError(f"controller {name} has no output port 'v_ref'")
    size = system.GetOutputPort("v_ref").size()
    if size != robot.num_v:
        raise ValueError(
            f"controller {name}: v_ref has {size} entries, robot {robot.name!r} takes "
            f"{robot.num_v} ({', '.join(robot.velocity_names)})"
        )
    for signal, port in signals.items():
        if not system.HasOutputPort(port):
            raise ValueError(
                f"controller {name}: its signal {signal!r} names no output port {port!r}"
            )


def config_fields(config) -> list[str]:
    """The dotted paths of every field of a config dataclass (nested dataclasses walked)."""
    paths = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        paths.append(f.name)
        if dataclasses.is_dataclass(value):
            paths += [f"{f.name}.{sub}" for sub in config_fields(value)]
    return paths
