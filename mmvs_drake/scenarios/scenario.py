"""Scenarios are data: typed dataclasses loaded from YAML files.

A :class:`Scenario` holds every value a run needs: the initial
configuration, the desired and initial features, every block's parameters,
the target's path, the obstacle, and Drake's own config types where Drake
has one (``SimulatorConfig``, ``MultibodyPlantConfig`` in
``robot.multibody.plant_config``, ``CameraConfig`` in ``camera.config``).
The experiments of the paper are the files ``experiment1.yaml`` and
``experiment2.yaml`` next to this module.

:func:`load_scenario` layers typed YAML as manipulation's ``LoadScenario``
does: each file, then each ``--set KEY=VALUE`` override, is loaded with
``pydrake.common.yaml.yaml_load_typed`` over the result of the previous
layer, so a layer changes only what it names (unknown keys fail there,
naming the key; an override's error names the override). Values that the
loop derives (the once-per-frame rates, the offsets of the staged blocks,
the controller's focal length: :data:`DERIVED_FIELDS`) are refused in any
layer. :func:`resolve_scenario` fills them in from the camera and the
:class:`~mmvs_drake.control.timing.LoopTiming`, places the target and sets
χ̂(0).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from mmvs_drake.checks import require_in, require_positive, require_size
from mmvs_drake.control.adaptive_compensator import AdaptiveParams
from mmvs_drake.control.kinematic_controller import KinematicControllerParams
from mmvs_drake.control.obstacle_avoidance import ObstacleAvoidanceParams
from mmvs_drake.control.timing import LoopTiming
from mmvs_drake.control.visual_servo import VisualServoParams
from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.plants import RobotConfig
from mmvs_drake.scenarios.faults import RobotFaults, check_plant
from mmvs_drake.scenarios.placement import solve_target_placement
from mmvs_drake.scenarios.target_motion import TargetParams, marker_positions, target_state
from mmvs_drake.scenarios.yaml_check import YamlSyntaxError, parse_layer, schema_problem
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.camera_config import CameraSetup, camera_params
from mmvs_drake.vision.estimator import AlphaBetaParams
from mmvs_drake.vision.projection import project, visible
from mmvs_drake.vision.reconstruction import ReconstructionParams

SCENARIO_DIR = Path(__file__).resolve().parent
CAMERA_TYPES = ("geometric", "rendered")

#: Fields the loop derives; a scenario layer that sets one is refused, naming where
#: the value comes from.
DERIVED_FIELDS = {
    "estimator.rate_hz": "camera.config.fps (the estimator runs once per frame)",
    "estimator.offset_s": "the loop timing (LoopTiming, docs/architecture.md)",
    "kinematic.rate_hz": "camera.config.fps (the controller runs once per frame)",
    "kinematic.offset_s": "the loop timing (LoopTiming, docs/architecture.md)",
    "kinematic.focal_px": "camera.config.focal",
    "avoidance.rate_hz": "camera.config.fps (the range sensor runs once per frame)",
    "avoidance.offset_s": "the loop timing (LoopTiming, docs/architecture.md)",
    "adaptive.offset_s": "the loop timing (LoopTiming, docs/architecture.md)",
}


#: The fields sized by the robot (per entry of q or v, per arm joint, per platform
#: parameter). A scenario file gives them for the robot it names; run on another robot
#: (``load_scenario(..., robot=NAME)``, ``mmvs run --robot NAME``) they are dropped
#: from the file and that robot's own are used (docs/robots.md#scenarios-and-robots).
ROBOT_SIZED_KEYS = (
    "q0",
    *(f"kinematic.{k}" for k in ("W", "D", "L_D", "theta_d", "k_v")),
    *(f"adaptive.{k}" for k in AdaptiveParams.ROBOT_SIZED),
    "robot.multibody.servo",
    "robot.multibody.tires",
    "robot.multibody.joint_reflected_inertia_kgm2",
    "robot.reduced.chi",
    "robot.reduced.chi_file",
    "robot.reduced.joint_time_constants_s",
)


@dataclass
class ObstacleScene:
    """A vertical cylindrical obstacle on the floor (``mmvs_drake.robot.models.add_obstacle``).

    Attributes
    ----------
    enabled : whether the obstacle is in the scene.
    center_xy : position (m) of its axis in W.
    radius_m, height_m : its size (m); keep it below the camera's line of sight.
    """

    enabled: bool = False
    center_xy: list[float] = field(default_factory=lambda: [2.0, 0.0])
    radius_m: float = 0.2
    height_m: float = 0.35

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "obstacle_scene") -> None:
        require_size(f"{prefix}.center_xy", self.center_xy, 2)
        require_positive(f"{prefix}.radius_m", self.radius_m)
        require_positive(f"{prefix}.height_m", self.height_m)


@dataclass
class Scenario:
    """Everything one run needs.

    Attributes
    ----------
    name, description : for humans and file names.
    duration_s : simulated time (s).
    seed : seed of every random source of the run (camera noise).
    q0 : initial configuration [x, y, ψ, θ1 … θn] (m, rad); v(0) = 0. Empty: the
        robot's home pose at the origin (``home_arm_angles`` of its description).
    xi0_px : the paper's initial features [u1, v1, v2] (px). When given (3
        entries) the target's initial x, y and mast height are solved so that
        the noise-free features at t = 0 equal them; empty: the target is
        placed as ``target`` says.
    initial_chi_error : relative error of χ̂(0) against the plant's reference
        χ (the identified one for the multibody plant, the exact one for the
        reduced plant): χ̂(0) = (1 + e)·χ. The paper: 0.25. ``null`` keeps
        ``adaptive.chi_hat0`` as given.
    camera_type : "geometric" (projection of the markers' centres) or
        "rendered" (RgbdSensor + marker detector).
    simulator_config : Drake's ``SimulatorConfig``, applied with
        ``ApplySimulatorConfig``. Its integrator only matters for the reduced
        plant, the one continuous system (see ``docs/architecture.md``).
    robot, camera, reconstruction, estimator, kinematic, avoidance, adaptive,
    target, obstacle_scene : the blocks' parameters (see each class).
    robot_faults : a payload and odometry faults (``faults.py``; none by default).
    loggers : the signals to log (names of :data:`mmvs_drake.experiments.diagram.SIGNALS`);
        ``null``: all of them. ``mmvs run`` needs those its metrics, figures and
        replay read, and refuses a list without them before it simulates
        (``experiments.run.check_logged_signals``).
    """

    name: str = "custom"
    description: str = ""
    duration_s: float = 40.0
    seed: int = 0
    q0: list[float] = field(default_factory=list)
    xi0_px: list[float] = field(default_factory=list)
    initial_chi_error: Optional[float] = 0.25
    camera_type: str = "geometric"
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraSetup = field(default_factory=CameraSetup)
    reconstruction: ReconstructionParams = field(default_factory=ReconstructionParams)
    estimator: AlphaBetaParams = field(default_factory=AlphaBetaParams)
    kinematic: KinematicControllerParams = field(default_factory=KinematicControllerParams)
    avoidance: ObstacleAvoidanceParams = field(default_factory=ObstacleAvoidanceParams)
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    target: TargetParams = field(default_factory=TargetParams)
    obstacle_scene: ObstacleScene = field(default_factory=ObstacleScene)
    robot_faults: RobotFaults = field(default_factory=RobotFaults)
    loggers: Optional[list[str]] = None

    def validate(self) -> None:
        """Validate every field, naming the first bad one by its dotted path."""
        require_positive("duration_s", self.duration_s)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        robot = load_robot(self.robot.name)
        if len(self.q0):
            require_size(f"q0 (robot {robot.name!r})", self.q0, robot.num_q)
        if len(self.xi0_px) not in (0, 3):
            raise ValueError(f"xi0_px must be empty or have 3 entries, got {len(self.xi0_px)}")
        require_size("xi0_px", self.xi0_px, len(self.xi0_px))
        if self.initial_chi_error is not None and not (
            np.isfinite(self.initial_chi_error) and self.initial_chi_error > -1
        ):
            raise ValueError(f"initial_chi_error must be > -1, got {self.initial_chi_error!r}")
        require_in("camera_type", self.camera_type, CAMERA_TYPES)
        require_positive("simulator_config.max_step_size", self.simulator_config.max_step_size)
        for name in (
            "robot",
            "camera",
            "reconstruction",
            "estimator",
            "avoidance",
            "target",
            "obstacle_scene",
        ):
            getattr(self, name).validate(prefix=name)
        self.robot_faults.validate("robot_faults", robot)
        self.kinematic.validate("kinematic", robot)
        self.adaptive.validate("adaptive", robot)
        check_plant(self.robot_faults, self.robot.plant)
        loop_timing(self)

    @property
    def camera_params(self) -> CameraParams:
        """The camera blocks' parameters (intrinsics and rate from ``camera.config``)."""
        return camera_params(self.camera)


def loop_timing(scenario: Scenario) -> LoopTiming:
    """The loop's :class:`~mmvs_drake.control.timing.LoopTiming`: the camera's period and
    capture offset (``camera.config``), staged by the multibody plant's step
    (``robot.multibody.plant_config.time_step``), whichever plant runs."""
    config = scenario.camera.config
    step = scenario.robot.multibody.plant_config.time_step
    try:
        return LoopTiming.from_rates(config.fps, step, config.capture_offset)
    except ValueError as err:
        raise ValueError(
            f"camera.config.fps ({config.fps:g}) and robot.multibody.plant_config.time_step "
            f"({step:g}): {err}"
        ) from None


def scenario_path(name_or_path: str) -> Path:
    """The YAML file of a scenario given by name (``experiment1``) or by path."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise FileNotFoundError(f"scenario file not found: {candidate}")
        return candidate
    path = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
        raise FileNotFoundError(f"unknown scenario {name_or_path!r}; known scenarios: {known}")
    return path


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped with the toolkit."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


#: One part of a dotted key: a field name, the last one optionally with a list index ``[i]``.
_KEY_PART = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_INDEXED_PART = re.compile(r"^(?P<name>[A-Za-z_][A-Za-z0-9_]*)\[(?P<index>[0-9]+)\]$")


def parse_override(text: str) -> tuple[str, str]:
    """Splits ``KEY=VALUE`` (VALUE in YAML syntax: 0.3, true, [1, 2]) into (key, raw value).

    KEY is a dotted field path (``target.speed_mps``) whose last part may carry a list
    index (``q0[2]``: entry 2, from 0, of the list ``q0``).
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    good = all(_KEY_PART.match(part) for part in parts[:-1]) and bool(
        _KEY_PART.match(parts[-1]) or _INDEXED_PART.match(parts[-1])
    )
    if not sep or not key or not good:
        raise ValueError(
            f"--set expects KEY=VALUE with a dotted KEY (its last part may be indexed, "
            f"q0[2]), got {text!r}"
        )
    return key, raw.strip()


def split_index(key: str) -> tuple[str, int | None]:
    """``("q0", 2)`` of ``"q0[2]"``, ``("target.speed_mps", None)`` of an unindexed key."""
    head, _, last = key.rpartition(".")
    match = _INDEXED_PART.match(last)
    if match is None:
        return key, None
    name = f"{head}.{match['name']}" if head else match["name"]
    return name, int(match["index"])


def _indexed_list_yaml(text: str, key: str, index: int, raw: str, current: Scenario) -> str:
    """The list at ``key`` of ``current`` with entry ``index`` replaced by the YAML ``raw``,
    as YAML flow text (``--set q0[2]=0.1`` sets all of ``q0``, changed in one entry)."""
    node = current
    for part in key.split("."):
        if not hasattr(node, part):
            raise ValueError(f"--set {text}: {key} is not a field of the scenario")
        node = getattr(node, part)
    if not isinstance(node, list):
        raise ValueError(
            f"--set {text}: {key} is not a list (it is {type(node).__name__}); "
            "only a list takes an index"
        )
    if not len(node) and key in ROBOT_SIZED_KEYS:
        node = _robot_value(current, key)  # the robot's own, which the scenario left out
    if index >= len(node):
        raise ValueError(
            f"--set {text}: index {index} is out of range: {key} has {len(node)} entries"
        )
    values = list(node)
    values[index] = yaml.safe_load(raw) if raw else None
    return yaml.safe_dump(values, default_flow_style=True, width=10**6).strip()


def _robot_value(current: Scenario, key: str) -> list:
    """The value the robot gives a robot-sized list the scenario leaves empty (as
    :func:`resolve_scenario` fills it): q0 at the home pose, the controller's gains and θd,
    the compensator's; [] where the robot gives none."""
    robot = load_robot(current.robot.name)
    if key == "q0":
        return [float(x) for x in robot.home_q()]
    head, _, name = key.partition(".")
    if head == "kinematic":
        return list(getattr(current.kinematic.for_robot(robot), name))
    if head == "adaptive":
        return list(getattr(current.adaptive.for_robot(robot), name))
    return []


def override_yaml(text: str, current: Scenario | None = None) -> str:
    """The YAML document of one ``--set KEY=VALUE``: the value nested under the key's path.

    An indexed key (``q0[2]=0.1``) needs ``current``, the scenario the layer goes over:
    the layer holds its whole list with that entry replaced.

    Raises
    ------
    ValueError
        A VALUE that is not YAML, named with the column of its problem; an index on a
        field that is not a list, or out of its range.
    """
    key, raw = parse_override(text)
    try:
        parse_layer(raw)
    except YamlSyntaxError as err:
        at = f" at column {err.column}" if err.column is not None else ""
        raise ValueError(f"--set {text}: the value is not valid YAML{at}: {err.problem}") from None
    key, index = split_index(key)
    if index is not None:
        if current is None:
            raise ValueError(f"--set {text}: an indexed key needs the scenario it changes")
        raw = _indexed_list_yaml(text, key, index, raw, current)
    lines = [f"{'  ' * depth}{part}:" for depth, part in enumerate(key.split("."))]
    lines[-1] += f" {raw}" if raw else " null"
    return "\n".join(lines) + "\n"


def _dotted_keys(node, prefix: str = "") -> list[str]:
    """Every dotted key path of a parsed YAML mapping (``camera.config.fps``, …)."""
    if not isinstance(node, dict):
        return []
    keys = []
    for key, value in node.items():
        if key == "_tag":
            continue
        path = f"{prefix}{key}"
        keys += [path, *_dotted_keys(value, f"{path}.")]
    return keys


def _check_layer(source: str, text: str) -> dict:
    """The parsed layer ``text``; refuses text that is not YAML (``source:LINE:COLUMN: …``),
    an empty file, a layer that is not a mapping or sets a derived field."""
    try:
        data = parse_layer(text)
    except YamlSyntaxError as err:
        raise ValueError(f"{source}:{err}") from None
    if data is None:
        raise ValueError(
            f"{source}: the scenario is empty; a scenario is a mapping of fields "
            "(e.g. duration_s: 10.0)"
        )
    if not isinstance(data, dict):
        raise ValueError(f"{source}: a scenario must be a mapping of fields, got {data!r}")
    for key in _dotted_keys(data):
        if key in DERIVED_FIELDS:
            raise ValueError(
                f"{source}: {key} cannot be set: it is derived from {DERIVED_FIELDS[key]}"
            )
    return data


#: What Drake's yaml_load_typed raises for data that does not fit the schema.
_LOAD_ERRORS = (RuntimeError, ValueError, TypeError, AttributeError, AssertionError, KeyError)


def _load_layer(source: str, text: str, defaults: Scenario) -> Scenario:
    """``defaults`` with the layer ``text`` loaded over it, validated; errors name ``source``
    and the dotted field (:func:`~mmvs_drake.scenarios.yaml_check.schema_problem`)."""
    data = _check_layer(source, text)
    try:
        scenario = yaml_load_typed(
            schema=Scenario, data=text, defaults=defaults, retain_map_defaults=True
        )
    except _LOAD_ERRORS as err:
        problem = schema_problem(Scenario, data) or " ".join(str(err).split())
        raise ValueError(f"{source}: {problem}") from None
    try:
        scenario.validate()
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None
    return scenario


def _file_robot(text: str) -> str | None:
    """The robot a scenario layer names (``robot: {name: …}``), or None."""
    data = parse_layer(text)
    robot = data.get("robot") if isinstance(data, dict) else None
    name = robot.get("name") if isinstance(robot, dict) else None
    return name if isinstance(name, str) else None


def _robot_layer(robot: str) -> str:
    """The layer that names the robot: ``robot: {name: …}`` (a name or a description path)."""
    return yaml.safe_dump({"robot": {"name": robot}})


def _without_robot_sized(text: str) -> str:
    """The layer ``text`` without the :data:`ROBOT_SIZED_KEYS` (as YAML)."""
    data = parse_layer(text)
    if not isinstance(data, dict):
        return text
    for key in ROBOT_SIZED_KEYS:
        *parents, last = key.split(".")
        node = data
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    if isinstance(data.get("robot"), dict):
        data["robot"].pop("name", None)
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def load_scenario(
    name_or_path: str | Sequence[str],
    overrides: Sequence[str] = (),
    robot: str | None = None,
) -> Scenario:
    """Loads, layers and validates a scenario.

    Parameters
    ----------
    name_or_path : a shipped scenario's name or the path of a YAML file, or a
        list of them: each is loaded over the previous one.
    overrides : ``"dotted.key=value"`` strings, each loaded as one more layer,
        e.g. ``"kinematic.use_obstacle_avoidance=false"``; a list's entry by its index,
        ``"q0[2]=0.1"`` (the other entries as the previous layers left them).
    robot : run the scenario on this robot (``mmvs run --robot NAME``). A file that
        names another robot (or none, meaning :data:`DEFAULT_ROBOT`) has its
        :data:`ROBOT_SIZED_KEYS` dropped: they are for its robot, and this robot's
        own values are used. Overrides are applied as given; an override
        ``robot.name=NAME`` is the same as ``robot=NAME``.

    Raises
    ------
    FileNotFoundError
        Unknown scenario name or missing file, or unknown robot.
    ValueError
        Unknown key, wrong type or bad value, named by its dotted path and by
        the file or ``--set`` text that gave it.
    """
    names = [name_or_path] if isinstance(name_or_path, str) else list(name_or_path)
    overrides = list(overrides)
    for text in list(overrides):  # --set robot.name=X is --robot X
        key, _, value = text.partition("=")
        if key.strip() == "robot.name" and value.strip():
            robot = str(yaml.safe_load(value))
            overrides.remove(text)
    if robot is not None:
        load_robot(robot)  # an unknown robot is named before any file is read
    scenario = Scenario()
    for name in names:
        path = scenario_path(name)
        text = path.read_text()
        source = str(path)
        if robot is not None:
            _check_layer(source, text)
            if (_file_robot(text) or DEFAULT_ROBOT) != load_robot(robot).name:
                text = _without_robot_sized(text)
        scenario = _load_layer(source, text, scenario)
        if robot is not None:  # one more layer naming only the robot (the file's rest kept)
            scenario = _load_layer(f"--robot {robot}", _robot_layer(robot), scenario)
    if robot is not None and not names:
        scenario = _load_layer(f"--robot {robot}", _robot_layer(robot), scenario)
    for text in overrides:
        scenario = _load_layer(f"--set {text}", override_yaml(text, scenario), scenario)
    return scenario


def scenario_yaml(scenario: Scenario) -> str:
    """A loaded (not resolved) scenario as YAML: what differs from the defaults, so
    that ``load_scenario`` of it gives it back (``yaml_dump_typed``)."""
    return yaml_dump_typed(scenario, defaults=Scenario())


def reference_chi(scenario: Scenario) -> np.ndarray:
    """The platform's χ the scenario treats as true: the reduced plant's own
    (``robot.reduced.chi_file``/``chi``), or else the robot's (its identified
    ``chi_file`` for a differential drive, its ``chi_nominal`` for an omnidirectional
    base), as the reduced plant takes it (``ReducedPlantParams.chi_vector``)."""
    return scenario.robot.reduced.chi_vector("robot.reduced", scenario.robot.name)


def _with_loop_timing(s: Scenario) -> Scenario:
    """The derived rates, offsets and focal length of the blocks (:data:`DERIVED_FIELDS`)."""
    timing, camera = loop_timing(s), s.camera_params
    rate = timing.rate_hz
    replace = dataclasses.replace
    return replace(
        s,
        estimator=replace(
            s.estimator, rate_hz=rate, offset_s=timing.offset_s("alpha_beta_estimator")
        ),
        avoidance=replace(
            s.avoidance, rate_hz=rate, offset_s=timing.offset_s("obstacle_avoidance")
        ),
        kinematic=replace(
            s.kinematic,
            rate_hz=rate,
            offset_s=timing.offset_s("kinematic_controller"),
            focal_px=camera.focal_px,
        ),
        adaptive=replace(s.adaptive, offset_s=timing.compensator_offset_s(s.adaptive.rate_hz)),
    )


def resolve_scenario(scenario: Scenario, kinematics: RobotKinematics | None = None) -> Scenario:
    """The scenario with its derived values filled in.

    - the blocks' rates, offsets and focal length from the camera and the
      :class:`~mmvs_drake.control.timing.LoopTiming` (:data:`DERIVED_FIELDS`);
    - the target placed so that ξ(0) = ``xi0_px`` (when given);
    - χ̂(0) = (1 + ``initial_chi_error``)·χ for the platform parameters;
    - every robot-sized value the scenario leaves empty from its robot: q0 (the home
      pose), the kinematic controller's W, D, L_D, k_v, θd and the compensator's gains
      (:meth:`KinematicControllerParams.for_robot`, :meth:`AdaptiveParams.for_robot`).
    """
    robot = load_robot(scenario.robot.name)
    if kinematics is None or kinematics.robot.name != robot.name:
        kinematics = RobotKinematics(robot)
    s = _with_loop_timing(scenario)
    s = dataclasses.replace(
        s,
        q0=list(s.q0) if len(s.q0) else [float(x) for x in robot.home_q()],
        kinematic=s.kinematic.for_robot(robot),
        adaptive=s.adaptive.for_robot(robot),
    )
    if len(s.xi0_px) == 3:
        target = solve_target_placement(
            s.q0, s.xi0_px, s.target, s.camera_params.focal_px, kinematics=kinematics
        )
        s = dataclasses.replace(s, target=target)
    if s.initial_chi_error is not None:
        chi0 = np.array(s.adaptive.chi_hat0, dtype=float)
        platform = reference_chi(s)
        chi0[: platform.size] = (1.0 + s.initial_chi_error) * platform
        s = dataclasses.replace(s, adaptive=dataclasses.replace(s.adaptive, chi_hat0=list(chi0)))
    return s


def visual_servo_params(resolved: Scenario) -> VisualServoParams:
    """The controller's parameters of a resolved scenario (:func:`resolve_scenario`)."""
    s = resolved
    return VisualServoParams(s.reconstruction, s.estimator, s.kinematic, s.avoidance, s.adaptive)


def initial_view_problems(
    resolved: Scenario, kinematics: RobotKinematics | None = None
) -> list[str]:
    """Which markers of the target the camera does not see at t = 0, and why.

    Computed without noise from the initial configuration ``q0`` and the
    target's pose at t = 0 (of a resolved scenario, :func:`resolve_scenario`),
    as the camera decides it (:func:`mmvs_drake.vision.projection.visible`).

    Returns
    -------
    One sentence per marker out of view, e.g. ``"marker 1 of the target is not
    in view at t = 0 (at u = 412 px, v = -80 px; the image spans ±320 × ±240 px)"``.
    """
    kin = kinematics or RobotKinematics(resolved.robot.name)
    camera = resolved.camera_params
    pose, _ = target_state(0.0, resolved.target)
    p_WM = marker_positions(pose, resolved.target.mast_height_m)
    X_CW = kin.X_WC(np.asarray(resolved.q0, dtype=float)).inverse()
    p_CM = np.array([X_CW.multiply(p) for p in p_WM])
    seen = visible(p_CM, camera.focal_px, camera.width_px, camera.height_px, camera.min_depth_m)
    problems = []
    for k in np.flatnonzero(~seen):
        depth = float(p_CM[k, 2])
        if not depth > 0:
            why = f"it is behind the camera, at depth {depth:.2f} m"
        elif not depth > camera.min_depth_m:
            why = (
                f"at depth {depth:.3f} m, nearer than camera.min_depth_m = {camera.min_depth_m:g}"
            )
        else:
            u, v = project(p_CM[k : k + 1], camera.focal_px)[0]
            why = (
                f"at u = {u:.0f} px, v = {v:.0f} px; the image spans "
                f"±{camera.width_px / 2:g} × ±{camera.height_px / 2:g} px"
            )
        problems.append(f"marker {k + 1} of the target is not in view at t = 0 ({why})")
    return problems
