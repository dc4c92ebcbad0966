"""The multibody robot: a discrete MultibodyPlant driven by the robot's own velocity servos.

Input: the velocity reference ``v_ref`` (num_v; m/s, rad/s) a commercial mobile
manipulator accepts, ``[u, ω, θ̇1 … θ̇n]`` or, omnidirectional, ``[u, v_y, ω, θ̇1 … θ̇n]``
(u, v_y of P's origin along P's +x, +y). Per channel a PI servo with set-point weight β
gives the effort (N along P's axes; N·m about its +z and at the joints)::

    effort = clip(kp·(β·v_ref − v) + ki·∫(v_ref − v) dt, lower(v), upper(v))

within the motors' torque–speed envelope (:func:`effort_envelope`), with anti-windup, the
joint references clamped towards the position limits and spring–damper end stops at them
(Drake's TAMSI solver does not hold joint limits). A tire model replaces wheel contact:
``F_lat = −c_lat·v_lat`` across P (differential) and ``−(b·v + c·tanh(v/ε))`` per platform
channel. The parameters are the robot's ``plants.multibody``, the limits its
:func:`~mmvs_drake.robot.limits.robot_limits`.

Coordinates: ``q = [x, y, ψ, θ1 … θn]``, ``v_plant = [ẋ, ẏ, ψ̇, θ̇1 … θ̇n]`` (ẋ, ẏ of P's
origin in W; :func:`~mmvs_drake.robot.models.add_mobile_manipulator`). The outputs ``q``
and ``v = Robot.platform_velocity(q, v_plant)`` are ideal odometry and encoders. The laws
(:mod:`mmvs_drake.robot.servo_law`) run in C++ at every plant step. Design, the explicit
step's stability, measured responses: docs/paper.md#the-multibody-plant.
"""

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pydrake.symbolic as sym
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import (
    ApplyMultibodyPlantConfig,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    State,
)
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    Multiplexer,
    SymbolicVectorSystem,
)

from mmvs_drake.checks import (
    require_size,
)
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import RobotLimits, robot_limits
from mmvs_drake.robot.models import (
    add_mobile_manipulator,
    arm_actuators,
    check_robot_positions,
    filter_self_collisions,
)
from mmvs_drake.robot.plant_params import MultibodyRobotParams, ServoParams, TireParams
from mmvs_drake.robot.servo_law import (
    ServoLawConstants,
    odometry_expressions,
    odometry_size,
    servo_expressions,
)

# --------------------------------------------------------------------------------------
# Functional core (plain numpy)
# --------------------------------------------------------------------------------------


def lateral_velocities(q: np.ndarray, v_plant: np.ndarray) -> np.ndarray:
    """Side slip ``v_lat = −ẋ sin ψ + ẏ cos ψ`` (N, m/s along P's +y) of samples ``q``
    (N×num_q) and ``v_plant`` (N×num_q)."""
    q = np.atleast_2d(q)
    v_plant = np.atleast_2d(v_plant)
    return -v_plant[:, 0] * np.sin(q[:, 2]) + v_plant[:, 1] * np.cos(q[:, 2])


def effort_envelope(
    v: np.ndarray, stall: np.ndarray, no_load: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The motors' torque–speed envelope: ``(lower, upper)`` effort bounds (num_v,) at speed v.

    Per channel, with τ_s the stall effort and v_nl the no-load speed (N and m/s for u
    and v_y, N·m and rad/s for the others)::

        upper = τ_s·clip(1 − v/v_nl, −1, 1),   lower = −τ_s·clip(1 + v/v_nl, −1, 1)

    A voltage-limited DC drive with a current limit: no steady speed exceeds v_nl
    (docs/paper.md#effort-envelope).
    """
    ratio = np.asarray(v, dtype=float) / no_load
    upper = stall * np.clip(1.0 - ratio, -1.0, 1.0)
    lower = -stall * np.clip(1.0 + ratio, -1.0, 1.0)
    return lower, upper


@dataclass(frozen=True)
class PlatformResistance:
    """Resistance of the platform per channel of its velocity ``v_p``:
    ``−(viscous·v + coulomb·tanh(v/speed))`` (N or N·m).

    Differential: ``[u, ω]`` from the tire model (rolling and scrub);
    omnidirectional: ``[u, v_y, ω]`` from the description's ``omni_resistance``,
    smoothed at the tire model's ``coulomb_speed_u`` (u, v_y) and ``coulomb_speed_w``.
    """

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    speed: tuple[float, ...]

    @staticmethod
    def of(robot: Robot, tires: TireParams) -> "PlatformResistance":
        """The resistance of ``robot``'s platform with the tire model ``tires``."""
        if robot.holonomic:
            omni = robot.description.omni_resistance
            return PlatformResistance(
                viscous=tuple(float(b) for b in omni.viscous),
                coulomb=tuple(float(c) for c in omni.coulomb),
                speed=(tires.coulomb_speed_u, tires.coulomb_speed_u, tires.coulomb_speed_w),
            )
        return PlatformResistance(
            viscous=(tires.rolling_viscous_u, tires.scrub_viscous_w),
            coulomb=(tires.rolling_coulomb_u_N, tires.scrub_coulomb_w_Nm),
            speed=(tires.coulomb_speed_u, tires.coulomb_speed_w),
        )

    def efforts(self, v_p: np.ndarray) -> np.ndarray:
        """Resistance efforts (p,) at the platform velocity ``v_p`` (p,)."""
        v_p = np.asarray(v_p, dtype=float)
        return -(
            np.asarray(self.viscous) * v_p
            + np.asarray(self.coulomb) * np.tanh(v_p / np.asarray(self.speed))
        )


class DriveLaw:
    """The servo and tire laws' numbers for one robot: gains, limits, tires, step.

    :meth:`constants` hands them to :func:`~mmvs_drake.robot.servo_law.servo_expressions`.
    The limits are ``limits`` (default: :func:`robot_limits` of ``robot``); ``servo`` and
    ``tires`` are complete.
    """

    def __init__(
        self,
        servo: ServoParams,
        tires: TireParams,
        dt: float,
        limits: RobotLimits | None = None,
        joint_stop: tuple[float, float] = (0.0, 0.0),
        *,
        robot: Robot,
    ):
        self.robot = robot
        self.servo = servo
        self.servo.validate("servo", robot.num_platform_v, robot.num_arm_joints)
        self.tires = tires
        self.dt = float(dt)
        self.limits = limits if limits is not None else robot_limits(self.robot)
        self.joint_stop = (float(joint_stop[0]), float(joint_stop[1]))
        self.omni = PlatformResistance.of(self.robot, self.tires) if self.robot.holonomic else None

    def constants(self) -> ServoLawConstants:
        """The numbers of the law, for :func:`~mmvs_drake.robot.servo_law.servo_expressions`."""
        lim, tires, robot = self.limits, self.tires, self.robot
        resistance = PlatformResistance.of(robot, tires)
        return ServoLawConstants(
            num_arm_joints=robot.num_arm_joints,
            holonomic=robot.holonomic,
            kp=tuple(float(k) for k in self.servo.kp()),
            ki=tuple(float(k) for k in self.servo.ki()),
            beta=float(self.servo.setpoint_weight),
            stall=tuple(float(k) for k in lim.effort),
            no_load=tuple(float(k) for k in lim.no_load_speed),
            joint_lower=tuple(float(k) for k in lim.joint_lower_rad),
            joint_upper=tuple(float(k) for k in lim.joint_upper_rad),
            clamp_gain=float(self.servo.joint_limit_gain),
            stop_stiffness=self.joint_stop[0],
            stop_damping=self.joint_stop[1],
            dt=self.dt,
            c_lat=0.0 if robot.holonomic else float(tires.c_lat),
            resist_viscous=resistance.viscous,
            resist_coulomb=resistance.coulomb,
            resist_speed=resistance.speed,
            overload_hold_s=float(self.servo.overload_hold_s),
        )


# --------------------------------------------------------------------------------------
# The Drake block
# --------------------------------------------------------------------------------------


def robot_velocity_rows(
    plant: MultibodyPlant, instance: ModelInstanceIndex, robot: Robot
) -> np.ndarray:
    """Indices (3 + n,) of the robot's ``[ẋ, ẏ, ψ̇, θ̇1 … θ̇n]`` in the plant's velocities."""
    joints = [plant.GetJointByName("platform_planar", instance)]
    joints += [plant.GetJointByName(name, instance) for name in robot.arm_joints]
    rows = [j.velocity_start() + k for j in joints for k in range(j.num_velocities())]
    return np.asarray(rows, dtype=int)


#: Period (s) of the drive's Python monitor: the overload warning and the check
#: that v_ref is finite. The servos themselves run at the plant's step, in C++.
MONITOR_PERIOD_S = 0.01


class DriveMonitor(LeafSystem):
    """Watches the drive at ``MONITOR_PERIOD_S``: refuses a non-finite v_ref, warns of overload.

    Ports
    -----
    input ``v_ref`` (num_v): the drive's references.
    input ``overloaded`` (1): the servo block's overload flag.
    input ``stall_timers`` (n): how long each joint servo has been stalled (s).

    State: whether the overload warning was given (1, 0 or 1): it is given once per run.

    The check is an unrestricted update, in the plant's phase of the step, so that it
    reads the servo block's outputs as the plant's step has just evaluated them (cached);
    its inputs change only in the discrete phase (the servo block's state, the
    controller's output).
    """

    def __init__(self, limits: RobotLimits, hold_s: float, robot: Robot):
        super().__init__()
        self._robot = robot
        self._limits = limits
        self._hold_s = float(hold_s)
        self._v_ref = self.DeclareVectorInputPort("v_ref", self._robot.num_v)
        self._overloaded = self.DeclareVectorInputPort("overloaded", 1)
        self._timers = self.DeclareVectorInputPort("stall_timers", self._robot.num_arm_joints)
        self._warned = self.DeclareDiscreteState(1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(MONITOR_PERIOD_S, 0.0, self._check)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._check)

    def _check(self, context: Context, state: State) -> None:
        v_ref = self._v_ref.Eval(context)
        if not np.isfinite(v_ref).all():
            raise ValueError(f"MultibodyRobotDrive: input v_ref must be finite, got {list(v_ref)}")
        if (
            context.get_discrete_state(0).GetAtIndex(0) == 0.0
            and self._overloaded.Eval(context)[0]
        ):
            state.get_mutable_discrete_state(self._warned).set_value([1.0])
            self._warn(context)

    def _warn(self, context: Context) -> None:
        body = self._robot.description.camera_body
        rating = self._limits.payload_rating_kg[body]
        joint = int(np.argmax(self._timers.Eval(context)))
        kind = self._limits.joint_types[joint] if self._limits.joint_types else "revolute"
        effort = ("stall force", "N") if kind == "prismatic" else ("stall torque", "N·m")
        warnings.warn(
            f"robot overloaded: the servo of joint {self._robot.arm_joints[joint]} has been "
            f"saturated holding against its load for more than {self._hold_s:g} s "
            f"({effort[0]} {self._limits.joint_effort_Nm[joint]:g} {effort[1]}; a joint "
            "jammed against contact or a limit stalls too); "
            f"the {body}'s payload rating is {rating:g} kg",
            RuntimeWarning,
            stacklevel=2,
        )


class MultibodyRobotDrive(Diagram):
    """The robot's servos and tires: v_ref and the plant's state in, generalized force out.

    A Diagram of ``odometry`` and ``servos``, two ``SymbolicVectorSystem`` of
    :mod:`mmvs_drake.robot.servo_law` (C++), and a Python :class:`DriveMonitor`. Sizes
    are the robot's (n arm joints).

    Ports
    -----
    input ``v_ref`` (num_v): the robot's v references (m/s, rad/s), e.g.
    ``[u_ref, ω_ref, θ̇1_ref … θ̇n_ref]``.
    input ``robot_state`` (2 num_q): the robot instance's plant state ``[q, v_plant]``.
    output ``generalized_force`` (num_q): the applied generalized force of the
    plant (servo efforts mapped through the heading, tire forces, end stops).
    output ``q`` (num_q): odometry and encoders ``[x, y, ψ, θ1 … θn]``.
    output ``v`` (num_v): ``Robot.platform_velocity`` of the plant's state.
    output ``servo_effort`` (num_v): the saturated efforts (N, N·m).
    output ``overloaded`` (1): 1.0 while a joint servo has been stalled (saturated,
    holding against a load it cannot carry) for more than ``servo.overload_hold_s``,
    else 0.0; the first time, a warning names the joint and the camera body's rating.

    State (of ``servos``, discrete, updated every ``time_step_s``): the servo
    integrators ``∫(v_ref − v) dt`` (num_v, m and rad) with conditional-integration
    anti-windup, then how long each joint servo has been stalled (n, s).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        instance: ModelInstanceIndex,
        params: MultibodyRobotParams,
        robot: Robot,
    ):
        super().__init__()
        self._robot = robot
        self._dt = float(params.time_step_s)
        self._tires = params.tires
        self._kp = params.servo.kp()
        self._ki = params.servo.ki()
        self._robot_limits = robot_limits(self._robot)
        self._beta = float(params.servo.setpoint_weight)
        self._mass_kg = sum(
            plant.get_body(b).default_mass() for b in plant.GetBodyIndices(instance)
        )
        if not self._robot.holonomic:
            _check_lateral_stiffness(params, self._mass_kg)
        rows = robot_velocity_rows(plant, instance, self._robot)
        num_plant_v = self._robot.num_q
        if plant.num_velocities() != num_plant_v or not np.all(rows == np.arange(num_plant_v)):
            raise ValueError("the robot's plant must hold the robot's velocities alone, in order")
        law = DriveLaw(
            params.servo,
            params.tires,
            self._dt,
            joint_stop=params.joint_stop_gains(),
            robot=self._robot,
        )
        self._resistance = PlatformResistance.of(self._robot, self._tires)
        builder = DiagramBuilder()
        self._servos = _add_drive_blocks(builder, law, params.servo.overload_hold_s)
        builder.BuildInto(self)

    @property
    def robot(self) -> Robot:
        """The robot this drive is sized for."""
        return self._robot

    @property
    def mass_kg(self) -> float:
        """Total mass of the robot instance, kg."""
        return self._mass_kg

    def steady_integrators(self, v: np.ndarray, holding_torques: np.ndarray) -> np.ndarray:
        """Integrator values (num_v,) whose efforts hold the robot at ``v`` with v_ref = v.

        ``holding_torques`` (n, N·m) balance gravity on the joints; the platform channels
        balance the platform's resistance. A channel with ki = 0 gets 0.
        """
        v = np.asarray(v, dtype=float)
        p = self._robot.num_platform_v
        resistance = self._resistance.efforts(v[:p])
        effort = np.array([*(-resistance), *np.asarray(holding_torques, dtype=float)])
        lower, upper = effort_envelope(
            v, self._robot_limits.effort, self._robot_limits.no_load_speed
        )
        effort = np.clip(effort, lower, upper)
        needed = effort - self._kp * (self._beta - 1.0) * v
        safe_ki = np.where(self._ki > 0, self._ki, 1.0)
        return np.where(self._ki > 0, needed / safe_ki, 0.0)

    def set_integrators(self, context: Context, integrals: np.ndarray) -> None:
        """Set the servo integrators (num_v, m and rad) in this system's or a root
        context; the stall timers to 0."""
        z = require_size("MultibodyRobotDrive integrators", integrals, self._robot.num_v)
        servo_context = self._servos.GetMyMutableContextFromRoot(context)
        servo_context.SetDiscreteState(np.concatenate([z, np.zeros(self._robot.num_arm_joints)]))


def _check_lateral_stiffness(params: MultibodyRobotParams, mass_kg: float) -> None:
    """Refuse a tire model too stiff for the explicit step (``c_lat·h/m > 1``)."""
    ratio = params.tires.c_lat * params.time_step_s / mass_kg
    if ratio > 1.0:
        raise ValueError(
            f"multibody.tires.c_lat = {params.tires.c_lat!r} is too stiff for "
            f"time_step_s = {params.time_step_s!r}: c_lat·h/m = {ratio:.3g} must be <= 1 "
            f"(m = {mass_kg:.3g} kg)"
        )


def _add_drive_blocks(
    builder: DiagramBuilder, law: DriveLaw, hold_s: float
) -> SymbolicVectorSystem:
    """Add the drive's blocks and ports (:class:`MultibodyRobotDrive`); return ``servos``."""
    k = law.constants()
    robot = law.robot
    nq, nv, n = robot.num_q, robot.num_v, robot.num_arm_joints
    num_odometry = odometry_size(k)
    x = sym.MakeVectorVariable(2 * nq, "x")
    odometry = builder.AddNamedSystem(
        "odometry", SymbolicVectorSystem(input=x, output=odometry_expressions(k, x))
    )
    v_ref = sym.MakeVectorVariable(nv, "v_ref")
    odo = sym.MakeVectorVariable(num_odometry, "odometry")
    state = sym.MakeVectorVariable(nv + n, "z")
    force, next_state, effort, overloaded = servo_expressions(
        k, v_ref, odo, state[:nv], state[nv:]
    )
    servos = builder.AddNamedSystem(
        "servos",
        SymbolicVectorSystem(
            input=np.concatenate([v_ref, odo]),
            state=state,
            dynamics=next_state,
            output=np.concatenate([force, effort, [overloaded], state[nv:]]),
            time_period=law.dt,
        ),
    )
    inputs = builder.AddNamedSystem("servo_inputs", Multiplexer([nv, num_odometry]))
    outputs = builder.AddNamedSystem("servo_outputs", Demultiplexer([nq, nv, 1, n]))
    split = builder.AddNamedSystem(
        "odometry_outputs", Demultiplexer([nq, nv, num_odometry - nq - nv])
    )
    monitor = builder.AddNamedSystem("monitor", DriveMonitor(law.limits, hold_s, robot))
    builder.Connect(odometry.get_output_port(), inputs.get_input_port(1))
    builder.Connect(odometry.get_output_port(), split.get_input_port())
    builder.Connect(inputs.get_output_port(), servos.get_input_port())
    builder.Connect(servos.get_output_port(), outputs.get_input_port())
    builder.Connect(outputs.get_output_port(2), monitor.GetInputPort("overloaded"))
    builder.Connect(outputs.get_output_port(3), monitor.GetInputPort("stall_timers"))
    builder.ExportInput(inputs.get_input_port(0), "v_ref")
    builder.ConnectInput("v_ref", monitor.GetInputPort("v_ref"))
    builder.ExportInput(odometry.get_input_port(), "robot_state")
    for port, name in enumerate(("generalized_force", "servo_effort", "overloaded")):
        builder.ExportOutput(outputs.get_output_port(port), name)
    builder.ExportOutput(split.get_output_port(0), "q")
    builder.ExportOutput(split.get_output_port(1), "v")
    return servos


@dataclass
class MultibodyRobot:
    """The systems of the multibody robot inside a builder (:func:`add_multibody_robot`):
    its plant and model instance, its drive, its parameters and its robot."""

    plant: MultibodyPlant
    instance: ModelInstanceIndex
    drive: MultibodyRobotDrive
    params: MultibodyRobotParams
    robot: Robot

    def set_state(
        self, context: Context, q: np.ndarray, v: np.ndarray, preload_servos: bool = True
    ) -> None:
        """Set the robot's state from ``q`` (num_q) and the robot's ``v`` (num_v).

        ``context`` is the plant's own or any root context containing it. The plant
        velocities are ``N(q) v`` (``Robot.platform_map``: no side slip). With
        ``preload_servos`` the servo integrators hold the robot at (q, v) against
        gravity and the platform's resistance, as a robot already standing when an
        experiment starts; otherwise they are zeroed.
        """
        q = require_size("multibody robot q0", q, self.robot.num_q)
        v = require_size("multibody robot v0", v, self.robot.num_v)
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        self.plant.SetPositions(plant_context, self.instance, q)
        self.plant.SetVelocities(plant_context, self.instance, self.robot.platform_map(q) @ v)
        if preload_servos:
            gravity = self.plant.CalcGravityGeneralizedForces(plant_context)
            rows = robot_velocity_rows(self.plant, self.instance, self.robot)
            holding = -gravity[rows[3:]]
            z = self.drive.steady_integrators(v, holding)
        else:
            z = np.zeros(self.robot.num_v)
        self.drive.set_integrators(context, z)


def _apply_plant_config(config: MultibodyPlantConfig, plant: MultibodyPlant) -> None:
    """``ApplyMultibodyPlantConfig``, without Drake's deprecation notice for "tamsi".

    TAMSI is the robots' solver, the fastest on this plant (docs/performance.md), so
    its notice is not printed on every run.
    """
    drake_logger = logging.getLogger("drake")
    level = drake_logger.level
    if config.discrete_contact_approximation == "tamsi":
        drake_logger.setLevel(logging.ERROR)
    try:
        ApplyMultibodyPlantConfig(config, plant)
    finally:
        drake_logger.setLevel(level)


def _set_reflected_inertias(plant, instance, robot: Robot, inertias) -> None:
    """Give each arm joint's actuator (the model's ``<effort>``) its gear-reflected rotor
    inertia (kg·m²; kg for a prismatic joint), at gear ratio 1."""
    for actuator, inertia in zip(arm_actuators(plant, instance, robot), inertias, strict=True):
        actuator.set_default_rotor_inertia(float(inertia))
        actuator.set_default_gear_ratio(1.0)


def add_multibody_robot(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    params: MultibodyRobotParams,
    robot: Robot,
    add_scene: Callable[[MultibodyPlant], object] | None = None,
) -> MultibodyRobot:
    """Adds the discrete plant of ``robot`` and its drive to ``builder``; geometry to
    ``scene_graph``.

    ``scene_graph`` must already be in ``builder``; ``params`` are complete (the robot's
    ``plants.multibody``, or a loaded scenario's ``robot.plant``). ``add_scene(plant)``, if given,
    adds static scene models (floor, obstacles: welded, no degrees of freedom)
    before ``Finalize``, so that they collide with the platform. The drive's
    ports ``v_ref``, ``q``, ``v`` are the robot's ports.

    Raises
    ------
    ValueError
        If a parameter has the wrong size for the robot, ``add_scene`` added
        degrees of freedom, or the tire model is too stiff for the step.
    """
    params.require_complete("robot.plant", robot.num_platform_v, robot.num_arm_joints)
    plant = builder.AddSystem(MultibodyPlant(params.time_step_s))
    plant.set_name("robot_plant")
    _apply_plant_config(params.plant_config, plant)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_mobile_manipulator(plant, robot)
    _set_reflected_inertias(plant, instance, robot, params.joint_reflected_inertia_kgm2)
    if add_scene is not None:
        add_scene(plant)
    plant.Finalize()
    check_robot_positions(plant, instance, robot)
    filter_self_collisions(plant, scene_graph, instance, robot)
    if plant.num_positions() != robot.num_q or plant.num_velocities() != robot.num_q:
        raise ValueError(
            "add_scene must add only welded (static) models to the robot's plant; "
            f"the plant has {plant.num_positions()} positions, expected {robot.num_q}"
        )
    builder.Connect(
        plant.get_geometry_pose_output_port(),
        scene_graph.get_source_pose_port(plant.get_source_id()),
    )
    builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())

    drive = builder.AddSystem(MultibodyRobotDrive(plant, instance, params, robot))
    drive.set_name("robot_drive")
    builder.Connect(plant.get_state_output_port(instance), drive.GetInputPort("robot_state"))
    builder.Connect(
        drive.GetOutputPort("generalized_force"), plant.get_applied_generalized_force_input_port()
    )
    zeros = builder.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuated_dofs())))
    zeros.set_name("robot_actuation_zero")
    builder.Connect(zeros.get_output_port(), plant.get_actuation_input_port())
    return MultibodyRobot(plant=plant, instance=instance, drive=drive, params=params, robot=robot)
