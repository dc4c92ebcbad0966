"""The parameters of the robot's two plants: the variants of a scenario's ``robot.plant``.

A robot's description gives each complete (``plants.multibody``, ``plants.reduced`` of
``models/robots/<name>.yaml``); a scenario names one by its tag (``!Multibody``,
``!Reduced``, or the plain names ``multibody``, ``reduced``) and changes what it names.
The laws that use them are in :mod:`mmvs_drake.robot.multibody_plant` and
:mod:`mmvs_drake.robot.reduced_plant`. Plain data: this module imports no robot.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

import numpy as np
import yaml
from pydrake.multibody.plant import MultibodyPlantConfig

from mmvs_drake.checks import (
    require_at_most,
    require_in,
    require_nonnegative,
    require_nonnegative_diagonal,
    require_positive,
    require_positive_diagonal,
    require_size,
)
from mmvs_drake.robot.martins import validate_chi
from mmvs_drake.robot.omni import validate_omni_chi
from mmvs_drake.robot.package import resolve_url


def _positive_entries(name: str, values: list[float], size: int | None) -> None:
    """Given (non-empty) gains: ``size`` entries (if known), all finite and > 0."""
    if values:
        require_positive_diagonal(name, values, size if size is not None else len(values))


def _nonnegative_entries(name: str, values: list[float], size: int | None) -> None:
    if values:
        require_nonnegative_diagonal(name, values, size if size is not None else len(values))


@dataclass
class ServoParams:
    """Gains and limits of the robot's own PI velocity servos.

    Per channel, with ``e = v_ref − v``::

        effort = sat(kp·(β·v_ref − v) + ki·∫e dt)

    a PI with set-point weight β (the ISA form found in commercial drives):
    the integral acts on the error, the proportional term on ``β·v_ref − v``.

    Design rule (the values are the robot's, ``servo`` of its description
    ``models/robots/<name>.yaml``, where each is derived). For a channel of
    inertia m and viscous friction b the loop is ``m s² + (kp + b) s + ki``
    with the zero of ``β kp s + ki``. The gains put a double pole at
    ``s = −a`` (``kp = 2 a m − b``, ``ki = a² m``) and β = 0.5 puts the zero on
    it, so the step response is first order, ``1 − e^{−a t}``: no overshoot,
    2 % settling ≈ 4/a. The platform's channels use the whole robot's mass and
    yaw inertia; the joints' use their inertias at the arm's optimal posture
    θd, reflected rotor inertia included, and a faster a than the platform's.
    In other postures the inertia, hence the speed, changes, as on the real
    arm; while a joint moves against a changing gravity torque the PI lags by
    ``(dτ_g/dt)/ki``.

    Measured step responses of the paper's robot (``pioneer_cyton``, from rest
    at θd, Coulomb friction included): u 0.3 m/s: no overshoot, 2 % settling
    0.72 s; ω 0.5 rad/s: none, 0.51 s; θ̇1 0.5 rad/s: none, 3 % settling
    0.09 s; θ̇2 ±0.3 rad/s: ≤ 1.3 %, 0.09 s; θ̇3 ±0.3 rad/s: none, 0.10 s.

    Limits are the robot's, from :func:`~mmvs_drake.robot.limits.robot_limits`
    (not parameters): stall efforts and the motors' torque–speed envelope
    (:func:`effort_envelope`), and the joints' position limits, towards which
    :func:`~mmvs_drake.robot.limits.joint_rate_clamp` brings each joint rate
    reference to 0 with ``joint_limit_gain``.

    A robot's description gives every field (``plants.multibody.servo``); a scenario
    changes what it names.

    Attributes
    ----------
    kp_platform : list[float]
        Proportional gains of the platform's loops, one per platform velocity
        ``[u, ω]`` or ``[u, v_y, ω]``: N/(m/s), N·m/(rad/s).
    ki_platform : list[float]  Integral gains of the platform's loops, N/m, N·m/rad.
    kp_joints : list[float]  Proportional gains of the joint-rate loops, N·m/(rad/s).
    ki_joints : list[float]  Integral gains of the joint-rate loops, N·m/rad.
    setpoint_weight : float  β in [0, 1] (1: a plain PI); the robot's 0.5 puts
        the PI's zero on the double pole.
    joint_limit_gain : float
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`: a joint at
        distance d (rad) from a position limit moves towards it at most k·d.
        With the joint loops' 1/a lag the approach is critically damped when
        k ≤ a/4 (the paper's robot: 10/s at a = 40 rad/s; at
        |θ̇_ref| ≤ 1 rad/s the clamp acts only within 0.1 rad).
    overload_hold_s : float
        A joint servo saturated without making way (its PI asks for more than
        the envelope gives, and the joint moves in the direction of its effort at
        less than a tenth of its no-load speed) for longer than this (s) is
        overloaded.
    """

    kp_platform: list[float] = field(default_factory=list)
    ki_platform: list[float] = field(default_factory=list)
    kp_joints: list[float] = field(default_factory=list)
    ki_joints: list[float] = field(default_factory=list)
    setpoint_weight: float | None = None
    joint_limit_gain: float | None = None
    overload_hold_s: float | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(
        self,
        prefix: str = "servo",
        num_platform_v: int | None = None,
        num_arm_joints: int | None = None,
    ) -> None:
        """Raise ``ValueError`` naming the field (e.g. ``servo.kp_platform must be …``).

        The sizes are checked against the robot's when they are given.
        """
        p, n = num_platform_v, num_arm_joints
        _positive_entries(f"{prefix}.kp_platform", self.kp_platform, p)
        _nonnegative_entries(f"{prefix}.ki_platform", self.ki_platform, p)
        _positive_entries(f"{prefix}.kp_joints", self.kp_joints, n)
        _nonnegative_entries(f"{prefix}.ki_joints", self.ki_joints, n)
        if self.joint_limit_gain is not None:
            require_positive(f"{prefix}.joint_limit_gain", self.joint_limit_gain)
        if self.overload_hold_s is not None:
            require_positive(f"{prefix}.overload_hold_s", self.overload_hold_s)
        if self.setpoint_weight is not None:
            require_nonnegative(f"{prefix}.setpoint_weight", self.setpoint_weight)
            require_at_most(f"{prefix}.setpoint_weight", self.setpoint_weight, 1.0)

    def kp(self) -> np.ndarray:
        """Proportional gains (num_v,) in the order of v (of a complete servo)."""
        return np.array([*self.kp_platform, *self.kp_joints], dtype=float)

    def ki(self) -> np.ndarray:
        """Integral gains (num_v,) in the order of v (of a complete servo)."""
        return np.array([*self.ki_platform, *self.ki_joints], dtype=float)


@dataclass
class TireParams:
    """The tire / floor model of the platform (see the module docstring).

    A robot's description gives every field (``plants.multibody.tires``). An
    omnidirectional platform has no lateral tire force and its resistance is
    the description's ``omni_resistance``; of this model it uses only the
    smoothing speeds ``coulomb_speed_u`` (u and v_y) and ``coulomb_speed_w``.

    Attributes
    ----------
    c_lat : float
        Lateral viscous coefficient, N/(m/s): ``F_lat = −c_lat·v_lat``; the
        explicit step needs ``c_lat·h/m < 2`` and :class:`MultibodyRobotDrive`
        refuses more than 1 (the paper's robot: 5000, slip ≈ 1.3 mm/s at
        u = 0.5 m/s, ω = 1 rad/s, ``c_lat·h/m ≈ 0.38`` at h = 1 ms).
    rolling_viscous_u : float  Viscous rolling resistance b_u, N/(m/s).
    rolling_coulomb_u_N : float  Coulomb rolling resistance F_c, N.
    scrub_viscous_w : float  Viscous yaw (skid-steer scrub) resistance b_ω, N·m/(rad/s).
    scrub_coulomb_w_Nm : float  Coulomb yaw scrub resistance τ_c, N·m.
    coulomb_speed_u : float  Smoothing speed ε_u of ``tanh(u/ε_u)``, m/s.
    coulomb_speed_w : float  Smoothing rate ε_ω of ``tanh(ω/ε_ω)``, rad/s.
    """

    c_lat: float | None = None
    rolling_viscous_u: float | None = None
    rolling_coulomb_u_N: float | None = None
    scrub_viscous_w: float | None = None
    scrub_coulomb_w_Nm: float | None = None
    coulomb_speed_u: float | None = None
    coulomb_speed_w: float | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "tires") -> None:
        """Raise ``ValueError`` naming the field (the given ones)."""
        checks = {
            "c_lat": require_nonnegative,  # > 0 for a differential platform (resolved)
            "rolling_viscous_u": require_nonnegative,
            "rolling_coulomb_u_N": require_nonnegative,
            "scrub_viscous_w": require_nonnegative,
            "scrub_coulomb_w_Nm": require_nonnegative,
            "coulomb_speed_u": require_positive,
            "coulomb_speed_w": require_positive,
        }
        for name, check in checks.items():
            if getattr(self, name) is not None:
                check(f"{prefix}.{name}", getattr(self, name))


#: Names accepted by ``MultibodyPlantConfig.discrete_contact_approximation``.
CONTACT_APPROXIMATIONS = ("tamsi", "sap", "similar", "lagged")


def default_plant_config() -> MultibodyPlantConfig:
    """Drake's ``MultibodyPlantConfig`` for the robot: 1 ms steps, TAMSI, point contact.

    - ``discrete_contact_approximation="tamsi"``: 3–4× faster than SAP here.
    - ``contact_model="point"``: no geometry has hydroelastic properties, so
      Drake's default ``hydroelastic_with_fallback`` falls back to point
      contact anyway, after a hydroelastic query that costs about 10 µs a step.
    - ``use_sampled_output_ports`` stays Drake's default (True): the plant
      steps with an unrestricted update, before the servos' discrete update,
      whose integrators then see the new sample. False (a discrete step in the
      servos' phase) is about 10 % faster on Experiment II, since Drake's
      Simulator then no longer asks every system for its witness functions
      after each step, but it moves two cases of the fault catalogue
      (``reported-noise-5px``, ``reported-tight-fast-arc``) past their bounds;
      it is not used until those are understood.
    """
    return MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="tamsi", contact_model="point"
    )


@dataclass
class MultibodyRobotParams:
    """The multibody plant (the ``!Multibody`` variant): plant step, servos, tires, gears.

    Attributes
    ----------
    plant_config : MultibodyPlantConfig
        Drake's plant configuration, applied with ``ApplyMultibodyPlantConfig``.
        ``time_step`` (s) is the step of the discrete plant and of the servos;
        ``discrete_contact_approximation`` is Drake's discrete solver, "tamsi",
        "sap", "similar" or "lagged" (the only contact is a platform–obstacle
        collision: docs/performance.md compares their costs).
    servo : ServoParams
        The PI velocity servos.
    tires : TireParams
        The tire / floor model.
    joint_reflected_inertia_kgm2 : list[float]
        Gear-reflected rotor inertia ρ²·I_rotor of each arm joint, kg·m²
        (Drake JointActuator rotor inertia with gear ratio 1).
    joint_stop_stiffness_ratio, joint_stop_damping_ratio : float
        The arm's mechanical end stops at the model's position limits
        (:func:`~mmvs_drake.robot.multibody_plant.joint_stop_torques`; Drake's TAMSI
        solver does not hold joint limits), relative to the step h and the smallest
        reflected rotor inertia I: stiffness ``k = ratio_k·I/h²``, damping
        ``c = ratio_c·I/h``. Applied explicitly they need ``ratio_k + 2 ratio_c < 4``
        (docs/paper.md#the-multibody-plant).
    """

    plant_config: MultibodyPlantConfig = field(default_factory=default_plant_config)
    servo: ServoParams = field(default_factory=ServoParams)
    tires: TireParams = field(default_factory=TireParams)
    joint_reflected_inertia_kgm2: list[float] = field(default_factory=list)
    joint_stop_stiffness_ratio: float = 2.0
    joint_stop_damping_ratio: float = 0.5

    def __post_init__(self) -> None:
        self.validate()

    def validate(
        self,
        prefix: str = "multibody",
        num_platform_v: int | None = None,
        num_arm_joints: int | None = None,
    ) -> None:
        """Raise ``ValueError`` naming the field (e.g. ``multibody.servo.kp_platform``).

        The sizes of the given lists are checked against the robot's when they are given.
        """
        require_positive(f"{prefix}.plant_config.time_step", self.plant_config.time_step)
        self.servo.validate(f"{prefix}.servo", num_platform_v, num_arm_joints)
        self.tires.validate(f"{prefix}.tires")
        _positive_entries(
            f"{prefix}.joint_reflected_inertia_kgm2",
            self.joint_reflected_inertia_kgm2,
            num_arm_joints,
        )
        require_positive(f"{prefix}.joint_stop_stiffness_ratio", self.joint_stop_stiffness_ratio)
        require_nonnegative(f"{prefix}.joint_stop_damping_ratio", self.joint_stop_damping_ratio)
        total = self.joint_stop_stiffness_ratio + 2.0 * self.joint_stop_damping_ratio
        if total >= 4.0:
            raise ValueError(
                f"{prefix}.joint_stop_stiffness_ratio + 2·joint_stop_damping_ratio must be < 4 "
                f"(explicit stability), got {total!r}"
            )
        require_in(
            f"{prefix}.plant_config.discrete_contact_approximation",
            self.plant_config.discrete_contact_approximation,
            CONTACT_APPROXIMATIONS,
        )

    def require_complete(self, prefix: str, num_platform_v: int, num_arm_joints: int) -> None:
        """Raise ``ValueError`` naming the first field a robot's description leaves out, or
        of the wrong size (``servo``, ``tires`` and the reflected inertias must all be given)."""
        for part in ("servo", "tires"):
            for name, value in vars(getattr(self, part)).items():
                if value is None or (isinstance(value, list) and not value):
                    raise ValueError(f"{prefix}.{part}.{name} must be given")
        if not self.joint_reflected_inertia_kgm2:
            raise ValueError(f"{prefix}.joint_reflected_inertia_kgm2 must be given")
        self.validate(prefix, num_platform_v, num_arm_joints)

    @property
    def time_step_s(self) -> float:
        """The plant's (and servos') step, s: ``plant_config.time_step``."""
        return float(self.plant_config.time_step)

    def joint_stop_gains(self) -> tuple[float, float]:
        """End-stop stiffness (N·m/rad) and damping (N·m·s/rad) at this step."""
        inertia = min(self.joint_reflected_inertia_kgm2)
        h = self.time_step_s
        return (
            self.joint_stop_stiffness_ratio * inertia / h**2,
            self.joint_stop_damping_ratio * inertia / h,
        )


#: The platform's parameters of the reduced plant: Martins' 6 (differential) or the
#: omnidirectional model's 11 (:mod:`mmvs_drake.robot.omni`).
CHI_SIZES = {"differential": 6, "omnidirectional": 11}


@dataclass
class ReducedPlantParams:
    """The reduced plant (the ``!Reduced`` variant): the velocity-input model's parameters.

    Attributes
    ----------
    chi : list[float] | str
        The platform's parameters: Martins' θ1 … θ6 (differential,
        :mod:`mmvs_drake.robot.martins`) or the omnidirectional model's 11
        (:mod:`mmvs_drake.robot.omni`); or the YAML file that holds Martins' χ
        (``chi: [θ1, …, θ6]`` and any metadata keys), as ``mmvs identify`` writes it: a
        ``package://mmvs_drake_models/<file>`` URL or a path, absolute or relative to the
        current directory.
    joint_time_constants_s : list[float]
        Time constants τ_i (s) of the first-order joint velocity servos
        ``τ_i θ̈_i + θ̇_i = θ̇_ref,i``, one per arm joint.
    joint_limit_gain : float
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`: 2.5 = 1/(4τ) at
        τ = 0.1 s, a critically damped approach to a position limit for τ up to 0.1 s.
    """

    chi: Union[list[float], str] = field(default_factory=list)
    joint_time_constants_s: list[float] = field(default_factory=list)
    joint_limit_gain: float = 2.5

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "reduced", num_arm_joints: int | None = None) -> None:
        """Raise ``ValueError`` (or ``FileNotFoundError`` for a χ file) naming the field.

        The size of ``joint_time_constants_s`` is checked against ``num_arm_joints`` when
        it is given.
        """
        if self.joint_time_constants_s:
            size = num_arm_joints or len(self.joint_time_constants_s)
            tau = require_size(
                f"{prefix}.joint_time_constants_s", self.joint_time_constants_s, size
            )
            if np.any(tau <= 0):
                raise ValueError(
                    f"{prefix}.joint_time_constants_s must all be > 0 (s), got {list(tau)}"
                )
        require_positive(f"{prefix}.joint_limit_gain", self.joint_limit_gain)
        if isinstance(self.chi, str) and self.chi:
            load_chi_file(self.chi, name=f"{prefix}.chi")

    def require_complete(self, prefix: str, platform_kind: str, num_arm_joints: int) -> None:
        """Raise ``ValueError`` naming the first field left out or of the wrong size."""
        if not self.joint_time_constants_s:
            raise ValueError(f"{prefix}.joint_time_constants_s must be given")
        self.validate(prefix, num_arm_joints)
        self.chi_vector(prefix, platform_kind)

    def chi_vector(self, prefix: str, platform_kind: str) -> np.ndarray:
        """χ of a ``platform_kind`` platform: the values of ``chi``, or of its file.

        Raises
        ------
        ValueError
            None given, or of the wrong size for the platform (named by ``prefix``).
        """
        size = CHI_SIZES[platform_kind]
        if isinstance(self.chi, str):
            if not self.chi:
                raise ValueError(f"{prefix}.chi must be given (the values or a χ file)")
            if size != 6:
                raise ValueError(
                    f"{prefix}.chi: a χ file holds Martins' 6 parameters; an "
                    f"{platform_kind} platform takes the {size} values of its model"
                )
            return load_chi_file(self.chi, name=f"{prefix}.chi")
        if not self.chi:
            raise ValueError(f"{prefix}.chi must be given (the values or a χ file)")
        if size == 11:
            return validate_omni_chi(f"{prefix}.chi", self.chi)
        return validate_chi(f"{prefix}.chi", self.chi)

    def time_constants(self) -> np.ndarray:
        """The joint servos' time constants (n,), s."""
        return np.asarray(self.joint_time_constants_s, dtype=float)


def load_chi_file(path: str | Path, name: str = "chi") -> np.ndarray:
    """Read χ (6,) from a YAML file holding a mapping with key ``chi``.

    ``path`` is a ``package://mmvs_drake_models/<file>`` URL (resolved with
    :func:`mmvs_drake.robot.package.package_map`, as Drake's parser resolves the
    models) or a path, absolute or relative to the current directory.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (the message names ``name`` and the path).
    ValueError
        If the file is not a mapping with a valid ``chi`` entry, or a
        ``package://`` URL names another package.
    """
    if str(path).startswith("package://"):
        try:
            p = resolve_url(str(path))
        except (FileNotFoundError, ValueError) as error:
            raise type(error)(f"{name}: {error}") from None
    else:
        p = Path(path).expanduser()
        if not p.is_file():
            raise FileNotFoundError(
                f"{name}: no such file {str(path)!r} (resolved to {p.resolve()})"
            )
    with p.open(encoding="utf-8") as stream:
        data = yaml.safe_load(stream)
    if not isinstance(data, dict) or "chi" not in data:
        raise ValueError(f"{name}: {str(path)!r} must be a YAML mapping with a key 'chi'")
    return validate_chi(f"{name} {str(path)!r}: chi", data["chi"])
