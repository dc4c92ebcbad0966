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


def pi_servo_gains(inertia: float, damping: float, a: float) -> tuple[float, float, float]:
    """``(kp, ki, a')`` of a PI velocity servo by the design rule (docs/paper.md#servo-design).

    For a channel of inertia m > 0 (kg, kg·m²) and viscous damping b ≥ 0 (N·s/m,
    N·m·s/rad), the closed loop ``m s² + (kp + b) s + ki`` gets a double pole at
    ``−a'`` with ``a' = max(a, b/m)``::

        kp = 2 a' m − b,    ki = a'² m

    so ``kp ≥ a' m > 0`` for every positive m, b and a: a damping above ``2 a m`` (which
    would ask for a negative kp at the pole a) moves the pole to ``b/m``, where the
    plant's own damping is half the loop's. ``a`` in rad/s.
    """
    if not (inertia > 0 and damping >= 0 and a > 0):
        raise ValueError(
            f"servo design needs inertia > 0, damping >= 0, a > 0; got {inertia!r}, "
            f"{damping!r}, {a!r}"
        )
    pole = max(float(a), float(damping) / float(inertia))
    return 2.0 * pole * inertia - damping, pole**2 * inertia, pole


@dataclass
class ServoParams:
    """Gains of the robot's own PI velocity servos (its description's
    ``plants.multibody.servo``).

    Per channel, with ``e = v_ref − v``::

        effort = sat(kp·(β·v_ref − v) + ki·∫e dt)

    a PI with set-point weight β, the ISA form of commercial drives. The effort bounds
    and position limits are the robot's (:func:`~mmvs_drake.robot.limits.robot_limits`).
    An empty or None field is not given (``MultibodyRobotParams.require_complete``
    refuses it). Gain design and step responses: docs/paper.md#servo-design.

    Attributes
    ----------
    kp_platform : list[float]
        Proportional gains of the platform's loops, one per platform velocity
        ``[u, ω]`` or ``[u, v_y, ω]``: N/(m/s), N·m/(rad/s).
    ki_platform : list[float]  Integral gains of the platform's loops, N/m, N·m/rad.
    kp_joints : list[float]  Proportional gains of the joint-rate loops (n), N·m/(rad/s).
    ki_joints : list[float]  Integral gains of the joint-rate loops (n), N·m/rad.
    setpoint_weight : float  β in [0, 1] (1: a plain PI).
    joint_limit_gain : float
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`: a joint at
        distance d (rad) from a position limit moves towards it at most at k·d.
    overload_hold_s : float
        A joint servo saturated without making way (its PI asks for more than the
        envelope gives, and the joint moves along its effort at less than a tenth of its
        no-load speed) for longer than this (s) is overloaded.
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
    """The tire / floor model of the platform (its description's ``plants.multibody.tires``).

    Forces at P's origin: ``F_lat = −c_lat·v_lat`` along P's +y (v_lat the side slip),
    ``−(b_u u + F_c tanh(u/ε_u))`` along +x (rolling) and ``−(b_ω ω + τ_c tanh(ω/ε_ω))``
    about +z (skid-steer scrub). An omnidirectional platform has no lateral force and
    its resistance is the description's ``omni_resistance``; it uses only
    ``coulomb_speed_u`` (u and v_y) and ``coulomb_speed_w`` of this model. A None field
    is not given. Design and the explicit step's limit: docs/paper.md#tire-model.

    Attributes
    ----------
    c_lat : float
        Lateral viscous coefficient, N/(m/s);
        :class:`~mmvs_drake.robot.multibody_plant.MultibodyRobotDrive` refuses
        ``c_lat·h/m > 1`` (h the plant's step, m the robot's mass).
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
            "c_lat": require_nonnegative,  # > 0 on a differential platform (RobotConfig)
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

    TAMSI is the cheapest solver here, and point contact is what Drake's default
    falls back to anyway (no geometry has hydroelastic properties). Sampled output
    ports stay on (Drake's default): the plant steps by an unrestricted update before
    the servos' discrete update, whose integrators then see the new sample; off, two
    fault-catalogue cases move past their bounds (docs/performance.md).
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
        Drake's plant configuration (``ApplyMultibodyPlantConfig``): ``time_step`` (s)
        is the step of the discrete plant and of the servos;
        ``discrete_contact_approximation`` one of :data:`CONTACT_APPROXIMATIONS` (the
        only contact is a platform–obstacle collision).
    servo : ServoParams
        The PI velocity servos.
    tires : TireParams
        The tire / floor model.
    joint_reflected_inertia_kgm2 : list[float]
        Gear-reflected rotor inertia ρ²·I_rotor of each arm joint (n), kg·m² (Drake's
        JointActuator rotor inertia, at gear ratio 1; docs/paper.md#reflected-inertia).
    joint_stop_stiffness_ratio, joint_stop_damping_ratio : float
        The arm's end stops at the model's position limits (Drake's TAMSI solver does
        not hold joint limits), relative to the step h and the smallest reflected rotor
        inertia I: stiffness ``k = ratio_k·I/h²`` (N·m/rad), damping ``c = ratio_c·I/h``
        (N·m·s/rad). The explicit step needs ``ratio_k + 2 ratio_c < 4``
        (docs/paper.md#end-stops).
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
        """Raise ``ValueError`` naming the first field left out (``servo``, ``tires`` and the
        reflected inertias must all be given) or of the wrong size."""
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
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`; 2.5 approaches a
        position limit without overshoot for τ up to 0.1 s (docs/paper.md#reduced-plant).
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
        """The joint servos' time constants τ (n,), s."""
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
