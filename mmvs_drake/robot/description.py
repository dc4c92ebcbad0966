"""Robots are data: one YAML description per robot, ``models/robots/<name>.yaml``.

A :class:`RobotDescription` holds everything of a mobile manipulator that its model file
(URDF or SDF) does not: which body the planar joint carries and how the platform moves
(``platform_kind``), the arm's joints, the camera frame, the platform's limits, the
parameters of each of its plants (``plants``: the multibody plant's servos and tires, the
reduced plant's identified χ). The arm's joint limits (position, velocity, effort) are
the model file's. The file's ``scenario`` section is the robot's first layer of every
scenario run on it: its robot-sized settings of the controllers (docs/robots.md).

:class:`Robot` is a loaded, validated description with the sizes every block is built
from::

    q = [x, y, ψ, θ1 … θn]                         num_q = 3 + n
    v = [u, ω, θ̇1 … θ̇n]         (differential)     num_v = 2 + n
    v = [u, v_y, ω, θ̇1 … θ̇n]    (omnidirectional)  num_v = 3 + n

with u, v_y the platform's forward and lateral speeds in its own frame P and ω its yaw
rate. Every block takes its :class:`Robot` explicitly.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed

from mmvs_drake.checks import require_in, require_positive, require_positive_diagonal, require_size
from mmvs_drake.robot.omni import body_velocity, holonomic_map
from mmvs_drake.robot.package import MODELS_DIR, PACKAGE_URL_PREFIX
from mmvs_drake.robot.plant_params import MultibodyRobotParams, ReducedPlantParams
from mmvs_drake.yaml_check import YamlSyntaxError, compose_mapping, node_text, pop_key

#: The robot a scenario runs when it names none: the paper's (Pioneer 3AT + Cyton).
DEFAULT_ROBOT = "pioneer_cyton"
#: Folder of the robot descriptions, in the models package.
ROBOTS_DIR = MODELS_DIR / "robots"
#: The platform kinds: a unicycle (differential or skid-steer drive) or a holonomic base.
PLATFORM_KINDS = ("differential", "omnidirectional")
#: Names of the platform's velocities, by kind.
PLATFORM_VELOCITY_NAMES = {"differential": ("u", "ω"), "omnidirectional": ("u", "v_y", "ω")}


@dataclass
class OmniResistance:
    """Resistance of an omnidirectional base per channel [u, v_y, ω]: viscous
    (N·s/m, N·s/m, N·m·s/rad) and Coulomb (N, N, N·m)."""

    viscous: list[float] = field(default_factory=list)
    coulomb: list[float] = field(default_factory=list)


@dataclass
class LaserDescription:
    """The range sensor (laser) of the obstacle avoidance: its origin in the platform
    frame P, ``offset_x_m`` forward of P's origin and ``height_m`` above the floor (m)."""

    offset_x_m: float = 0.0
    height_m: float = 0.0


@dataclass
class CameraMount:
    """A camera frame added in code to a published model that has none where it is wanted.

    ``parent``: the body (or frame) the camera is fixed to; ``X_PC``: the camera frame C in
    the parent's frame P, Drake's transform YAML (``{translation: [x, y, z], rotation: !Rpy
    {deg: [r, p, y]}}``; Drake's camera convention for C: +z optical axis, +x right, +y
    down). The frame is named by the description's ``camera_frame``.
    """

    parent: str = ""
    X_PC: Transform = field(default_factory=Transform)


#: How the robot's own links collide (``self_collision_filter``): ``all_pairs`` filters
#: every pair of the robot's geometries (the servos, not contact, keep the arm off
#: itself, as on the robots simulated here), ``adjacent`` only Drake's own filter
#: (a body and its parent, and bodies welded together).
SELF_COLLISION_FILTERS = ("all_pairs", "adjacent")


@dataclass
class RobotPlants:
    """The robot's parameters of each plant, complete: a scenario's ``robot.plant`` starts
    from the one it names (``!Multibody`` or ``!Reduced``) and changes what it names."""

    multibody: MultibodyRobotParams = field(default_factory=MultibodyRobotParams)
    reduced: ReducedPlantParams = field(default_factory=ReducedPlantParams)


@dataclass
class RobotDescription:
    """One robot, as ``models/robots/<name>.yaml`` gives it (``docs/robots.md``).

    Attributes
    ----------
    name : the robot's name (``mmvs run --robot NAME``); the file's stem.
    description : one line for ``mmvs list``.
    model : the model file (URDF or SDF): a ``package://mmvs_drake_models/...`` URL, or a
        path relative to the description's folder (or absolute).
    platform_body : the body the planar joint world → platform carries.
    platform_kind : ``"differential"`` or ``"omnidirectional"``.
    arm_joints : the arm's joints, base to tip (n ≥ 1): revolute or continuous (θ in rad,
        effort N·m) or prismatic (θ in m, effort N); a continuous joint has no position
        limit.
    locked_joints : joints of the model welded at the given position (rad or m) at load:
        every joint of the model other than ``arm_joints`` must be fixed or locked.
    camera_frame : the camera's frame (Drake's camera convention: +z optical axis).
    camera_mount : adds ``camera_frame`` to the model (:class:`CameraMount`) when given.
    camera_body : the body that carries a payload at the camera.
    self_collision_filter : :data:`SELF_COLLISION_FILTERS` (default ``all_pairs``).
    vendor_files_sha256 : SHA-256 of a published model's files, by path relative to the
        models folder (``mmvs check`` and the tests verify them).
    platform_velocity_limits : ``|u|, (|v_y|,) |ω|`` (m/s, rad/s).
    platform_effort_limits : stall efforts ``F_u, (F_y,) τ_ω`` (N, N·m).
    no_load_speed_ratio : each drive channel's no-load speed / its velocity limit.
    payload_rating_kg : rated payload (kg) of ``camera_body`` and ``platform_body``.
    footprint_half_extents_m : half-length and half-width (m) of the platform's
        footprint rectangle about P (the obstacle clearance metric, the plots).
    laser : the range sensor's origin in P (:class:`LaserDescription`).
    acceleration_limits : bounds of the velocity references' rates (num_v; m/s², rad/s²).
    home_arm_angles : the arm's rest pose (rad): q0's arm part unless a scenario sets q0.
    omni_resistance : the floor's resistance of an omnidirectional base.
    plants : the parameters of its multibody and reduced plants (:class:`RobotPlants`).
    """

    name: str = ""
    description: str = ""
    model: str = ""
    platform_body: str = "platform"
    platform_kind: str = "differential"
    arm_joints: list[str] = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)
    camera_frame: str = "camera"
    camera_mount: CameraMount = field(default_factory=CameraMount)
    camera_body: str = "camera_link"
    self_collision_filter: str = "all_pairs"
    vendor_files_sha256: dict[str, str] = field(default_factory=dict)
    platform_velocity_limits: list[float] = field(default_factory=list)
    platform_effort_limits: list[float] = field(default_factory=list)
    no_load_speed_ratio: float = 1.05
    payload_rating_kg: dict[str, float] = field(default_factory=dict)
    footprint_half_extents_m: list[float] = field(default_factory=list)
    laser: LaserDescription = field(default_factory=LaserDescription)
    acceleration_limits: list[float] = field(default_factory=list)
    home_arm_angles: list[float] = field(default_factory=list)
    omni_resistance: OmniResistance = field(default_factory=OmniResistance)
    plants: RobotPlants = field(default_factory=RobotPlants)

    @property
    def num_arm_joints(self) -> int:
        return len(self.arm_joints)

    @property
    def num_platform_v(self) -> int:
        return len(PLATFORM_VELOCITY_NAMES.get(self.platform_kind, ()))

    def validate(self, prefix: str) -> None:
        """Raise ``ValueError`` naming the field (``<file>: arm_joints must …``)."""
        require_in(f"{prefix}: platform_kind", self.platform_kind, PLATFORM_KINDS)
        require_in(
            f"{prefix}: self_collision_filter", self.self_collision_filter, SELF_COLLISION_FILTERS
        )
        if not self.model or (
            "://" in self.model and not self.model.startswith(PACKAGE_URL_PREFIX)
        ):
            raise ValueError(
                f"{prefix}: model must be a URL {PACKAGE_URL_PREFIX}<file> or a path to the "
                f"model file (relative to the description's folder), got {self.model!r}"
            )
        n, p = self.num_arm_joints, self.num_platform_v
        if n < 1 or len(set(self.arm_joints)) != n:
            raise ValueError(
                f"{prefix}: arm_joints must name n >= 1 distinct joints, got {self.arm_joints}"
            )
        both = sorted(set(self.arm_joints) & set(self.locked_joints))
        if both:
            raise ValueError(f"{prefix}: locked_joints must not name arm_joints, got {both}")
        for name, value in self.locked_joints.items():
            if not np.isfinite(value):
                raise ValueError(
                    f"{prefix}: locked_joints.{name} must be a finite position, got {value!r}"
                )
        if self.camera_mount.parent and self.camera_mount.X_PC.base_frame:
            raise ValueError(
                f"{prefix}: camera_mount.X_PC must not give a base_frame (it is "
                f"camera_mount.parent, {self.camera_mount.parent!r})"
            )
        for name in ("platform_velocity_limits", "platform_effort_limits"):
            require_positive_diagonal(f"{prefix}: {name}", getattr(self, name), p)
        require_positive_diagonal(
            f"{prefix}: acceleration_limits", self.acceleration_limits, p + n
        )
        if not 1.0 <= self.no_load_speed_ratio <= 1.05:
            raise ValueError(
                f"{prefix}: no_load_speed_ratio must be in [1, 1.05], "
                f"got {self.no_load_speed_ratio!r}"
            )
        self._validate_payload_and_pose(prefix)
        self._validate_plants(prefix)

    def _validate_payload_and_pose(self, prefix: str) -> None:
        bodies = sorted({self.camera_body, self.platform_body})
        if sorted(self.payload_rating_kg) != bodies or not all(
            m >= 0 for m in self.payload_rating_kg.values()
        ):
            raise ValueError(
                f"{prefix}: payload_rating_kg must give a mass >= 0 (kg) for the camera_body "
                f"{self.camera_body!r} and the platform_body {self.platform_body!r}, "
                f"got {self.payload_rating_kg!r}"
            )
        require_positive_diagonal(
            f"{prefix}: footprint_half_extents_m", self.footprint_half_extents_m, 2
        )
        require_size(f"{prefix}: home_arm_angles", self.home_arm_angles, self.num_arm_joints)
        if not (np.isfinite(self.laser.offset_x_m) and self.laser.height_m > 0):
            raise ValueError(
                f"{prefix}: laser must give a finite offset_x_m and a height_m > 0 (m), "
                f"got {self.laser}"
            )

    def _validate_plants(self, prefix: str) -> None:
        n, p = self.num_arm_joints, self.num_platform_v
        multibody = self.plants.multibody
        multibody.require_complete(f"{prefix}: plants.multibody", p, n)
        if self.platform_kind == "differential":  # the lateral tire force holds the unicycle
            require_positive(f"{prefix}: plants.multibody.tires.c_lat", multibody.tires.c_lat)
        else:
            require_positive_diagonal(
                f"{prefix}: omni_resistance.viscous", self.omni_resistance.viscous, p
            )
            require_size(f"{prefix}: omni_resistance.coulomb", self.omni_resistance.coulomb, p)
        self.plants.reduced.require_complete(f"{prefix}: plants.reduced", self.platform_kind, n)


def unicycle_velocity(q: np.ndarray, v_plant: np.ndarray) -> np.ndarray:
    """What odometry and encoders measure on a differential platform: ``v = [u, ω, θ̇…]``.

    ``u = ẋ cos ψ + ẏ sin ψ`` (forward speed of P's origin along P's +x, m/s),
    ``ω = ψ̇`` (rad/s); ``q`` (3 + n) and ``v_plant = [ẋ, ẏ, ψ̇, θ̇1..n]``
    (3 + n, ẋ, ẏ in W). Returns 2 + n entries.
    """
    c, s = math.cos(q[2]), math.sin(q[2])
    return np.array([v_plant[0] * c + v_plant[1] * s, v_plant[2], *v_plant[3:]], dtype=float)


class Robot:
    """A loaded robot description and the sizes of its vectors.

    Attributes
    ----------
    description : the validated :class:`RobotDescription`.
    path : the description's file.
    scenario_layer : the YAML text of the file's ``scenario`` section ("" if none): the
        robot's settings, laid under every scenario run on it.
    name, kind : the robot's name and ``platform_kind``.
    num_arm_joints : n.
    num_platform_v : 2 (differential) or 3 (omnidirectional).
    num_q, num_v : sizes of q (3 + n) and of v, v_c, v_ref (num_platform_v + n).
    """

    def __init__(self, description: RobotDescription, path: str = "", scenario_layer: str = ""):
        self.description = description
        self.path = path or f"models/robots/{description.name}.yaml"
        self.scenario_layer = scenario_layer
        self.name = description.name
        self.kind = description.platform_kind
        self.num_arm_joints = description.num_arm_joints
        self.num_platform_v = description.num_platform_v
        self.num_q = 3 + self.num_arm_joints
        self.num_v = self.num_platform_v + self.num_arm_joints

    @property
    def model_file(self) -> Path:
        """The model file (URDF or SDF): its ``model`` URL resolved, or its path taken
        relative to the description's folder."""
        from mmvs_drake.robot import package  # its MODELS_DIR as it is now (tests move it)

        model = self.description.model
        if model.startswith(PACKAGE_URL_PREFIX):
            return package.MODELS_DIR / model[len(PACKAGE_URL_PREFIX) :]
        path = Path(model)
        return path if path.is_absolute() else Path(self.path).parent / path

    @property
    def holonomic(self) -> bool:
        """True for an omnidirectional platform."""
        return self.kind == "omnidirectional"

    @property
    def arm_joints(self) -> tuple[str, ...]:
        return tuple(self.description.arm_joints)

    @property
    def velocity_names(self) -> tuple[str, ...]:
        """Names of the entries of v, e.g. ``("u", "ω", "θ̇1", "θ̇2", "θ̇3")``."""
        joints = tuple(f"θ̇{i + 1}" for i in range(self.num_arm_joints))
        return PLATFORM_VELOCITY_NAMES[self.kind] + joints

    @property
    def position_names(self) -> tuple[str, ...]:
        """Names of the entries of q, ``("x", "y", "ψ", "θ1", …)``."""
        return ("x", "y", "ψ", *(f"θ{i + 1}" for i in range(self.num_arm_joints)))

    def home_q(self) -> np.ndarray:
        """q at the origin of W with the arm at ``home_arm_angles``."""
        return np.concatenate([np.zeros(3), self.description.home_arm_angles])

    def platform_map(self, q: np.ndarray) -> np.ndarray:
        """N(q) (num_q × num_v) with ``v_plant = N(q) v``: the planar joint's
        ``[ẋ, ẏ, ψ̇]`` (W) and the joint rates from the robot's v.

        Differential: ``ẋ = u cos ψ, ẏ = u sin ψ, ψ̇ = ω``. Omnidirectional:
        ``ẋ = u cos ψ − v_y sin ψ, ẏ = u sin ψ + v_y cos ψ, ψ̇ = ω``.
        """
        if self.holonomic:
            return holonomic_map(q, self.num_arm_joints)
        c, s = np.cos(float(q[2])), np.sin(float(q[2]))
        n = np.zeros((self.num_q, self.num_v))
        n[0, 0], n[1, 0] = c, s
        n[2, 1] = 1.0
        n[3:, 2:] = np.eye(self.num_arm_joints)
        return n

    def platform_velocity(self, q: np.ndarray, v_plant: np.ndarray) -> np.ndarray:
        """The robot's v from the plant's velocities ``[ẋ, ẏ, ψ̇, θ̇…]`` (what odometry
        and encoders measure): the inverse of :meth:`platform_map` on its range
        (:func:`unicycle_velocity`, :func:`~mmvs_drake.robot.omni.body_velocity`)."""
        if self.holonomic:
            return body_velocity(q, v_plant)
        return unicycle_velocity(q, v_plant)

    def reference_chi(self) -> np.ndarray:
        """The platform's χ of the robot's reduced plant (``plants.reduced``): its
        identified Martins χ (differential) or its omnidirectional model's."""
        return self.description.plants.reduced.chi_vector(
            f"{self.path}: plants.reduced", self.kind
        )

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, {self.kind}, n={self.num_arm_joints})"


def robot_path(name: str) -> Path:
    """The description file of the robot ``name`` (or a path to a ``.yaml``)."""
    candidate = Path(name)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise FileNotFoundError(f"robot description not found: {candidate}")
        return candidate
    path = ROBOTS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"unknown robot {name!r}; known robots: {available_robots()}")
    return path


def available_robots() -> list[str]:
    """Names of the robots shipped with the toolkit."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


#: The robots loaded so far, by name: a robot loaded from a description path is then
#: found by its name (``robot.name`` of a scenario) in this process.
_LOADED: dict[str, Robot] = {}


def load_robot(name: str) -> Robot:
    """The robot ``name``: a shipped robot's name, the name of one loaded before, or the
    path of a description file (``my_robot.yaml``, whose ``name`` must be its stem; its
    ``model`` a ``package://mmvs_drake_models/`` URL, see docs/robots.md). Read once.

    Raises
    ------
    FileNotFoundError
        Unknown robot (the message lists the known ones).
    ValueError
        A bad field, named with the file; a description path whose robot has the name
        of another robot already loaded or shipped.
    """
    if name in _LOADED:
        return _LOADED[name]
    path = robot_path(name)
    robot = _load_description(str(path.resolve()))
    known = _LOADED.get(robot.name)
    if known is not None and known is not robot:
        raise ValueError(
            f"{path}: a robot named {robot.name!r} is already loaded from another file; "
            "give this one another name (and file stem)"
        )
    _LOADED[robot.name] = _LOADED[name] = robot
    return robot


def _split_scenario_layer(path: str) -> tuple[str, str]:
    """The description's text without its ``scenario`` section, and that section's text."""
    text = Path(path).read_text(encoding="utf-8")
    try:
        root = compose_mapping(text)
    except YamlSyntaxError as err:
        raise ValueError(f"{path}:{err}") from None
    if root is None:
        raise ValueError(f"{path}: the description is empty")
    layer = pop_key(root, "scenario")
    if layer is not None and not isinstance(layer, yaml.MappingNode):
        raise ValueError(f"{path}: scenario must be a mapping of scenario fields")
    return node_text(root), node_text(layer) if layer is not None else ""


@functools.cache
def _load_description(path: str) -> Robot:
    text, layer = _split_scenario_layer(path)
    try:
        description = yaml_load_typed(schema=RobotDescription, data=text)
    except (RuntimeError, ValueError, TypeError) as err:
        raise ValueError(f"{path}: {' '.join(str(err).split())}") from None
    stem = Path(path).stem
    if description.name != stem:
        raise ValueError(
            f"{path}: name must be the file's stem {stem!r}, got {description.name!r}"
        )
    shipped = ROBOTS_DIR / f"{stem}.yaml"
    if shipped.is_file() and shipped.resolve() != Path(path):
        raise ValueError(
            f"{path}: {stem!r} is the name of a shipped robot ({shipped}); give yours another"
        )
    try:
        description.validate(path)
    except ValueError as err:
        n, p = description.num_arm_joints, description.num_platform_v
        hint = (
            f" (v has {p + n} entries: {p} platform velocities for a {description.platform_kind}"
            f" platform and {n} arm_joints)"
            if "must have" in str(err)
            else ""
        )
        raise ValueError(f"{err}{hint}") from None
    return Robot(description, path, layer)
