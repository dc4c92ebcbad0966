"""Scenarios are data: typed dataclasses loaded from layers of YAML.

A :class:`Scenario` holds every value a run needs: the task (the initial and desired
features, the target's path, the obstacle, the duration), the robot and its plant, the
camera, the faults, and the controller with its own typed config. Where Drake has a
config type it is used (``SimulatorConfig``, ``MultibodyPlantConfig``,
``CameraConfig``). The experiments of the paper are the files ``experiment1.yaml`` and
``experiment2.yaml`` next to this module.

:func:`load_scenario` lays typed YAML layers one over another, as manipulation's
``LoadScenario`` does, each loaded with ``pydrake.common.yaml.yaml_load_typed`` over the
result of the previous ones, so a layer changes only what it names:

1. the robot's layer: its home pose, the parameters of its plant (its description's
   ``plants``) and its ``scenario`` section (its robot-sized controller settings);
2. each scenario file, after the file its ``base`` names (``base: experiment2``), and
   after each file its ``robots.<robot>`` section when it runs on that robot;
3. ``--controller NAME``, then each ``--set KEY=VALUE``.

The robot is the last one any layer names (``robot: {name: …}`` or ``--robot``), so a
file naming a robot and ``--robot`` mean the same. The variants are tagged, in Drake's
idiom: ``robot.plant: !Reduced {…}`` (or just ``reduced``), ``camera.model: !Rendered``,
``controller: !ibvs {…}``. A controller's section belongs to the controller it names,
or to the one chosen so far; the final controller's config is laid from its defaults and
every section that belongs to a controller of the same config type (a user's controller
does not get the paper's gains). A bad key or value fails in the layer that gave it,
naming the layer and the dotted field (docs/architecture.md#scenarios).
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

from mmvs_drake.checks import require_positive, require_size
from mmvs_drake.control.interface import Controller
from mmvs_drake.control.registry import (
    DEFAULT_CONTROLLER,
    controller_class,
    split_choice,
    variant_layer,
)
from mmvs_drake.control.safety_filter import SafetyFilterParams
from mmvs_drake.control.timing import LoopTiming
from mmvs_drake.control.visual_servo import VisualServoConfig
from mmvs_drake.robot.description import DEFAULT_ROBOT, Robot, available_robots, load_robot
from mmvs_drake.robot.plants import PLANTS, RobotConfig, plant_name, robot_plant_params
from mmvs_drake.robot.range_sensor import RangeSensorParams
from mmvs_drake.scenarios.faults import RobotFaults, check_plant
from mmvs_drake.scenarios.placement import solve_target_placement
from mmvs_drake.scenarios.plausibility import plausibility_problems
from mmvs_drake.scenarios.target_motion import TargetParams
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.camera_config import CAMERA_MODELS, CameraSetup, camera_params
from mmvs_drake.vision.markers import MARKER_KINDS
from mmvs_drake.yaml_check import (
    YamlSyntaxError,
    compose_mapping,
    get_key,
    node_text,
    parse_layer,
    pop_key,
    schema_problem,
)

SCENARIO_DIR = Path(__file__).resolve().parent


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
class ControllerChoice:
    """The scenario's controller: its name and its config (of its ``Config`` type).

    Attributes
    ----------
    name : a shipped controller's name, an installed plugin's, or ``module:attribute``
        (:mod:`mmvs_drake.control.registry`).
    config : its parameters, complete once the scenario is loaded.
    """

    name: str = DEFAULT_CONTROLLER
    config: object = field(default_factory=VisualServoConfig)

    @property
    def cls(self) -> type[Controller]:
        """The controller class :attr:`name` names."""
        return controller_class(self.name)

    @property
    def label(self) -> str:
        """How runs and tables name it (``paper+adaptive``, ``my_module:Mine``)."""
        return self.cls.label(self.name, self.config)


@dataclass
class _ScenarioFields:
    """The fields of a :class:`Scenario` that Drake's YAML loader reads (all but its
    controller, whose config type depends on the controller)."""

    name: str = "custom"
    description: str = ""
    duration_s: float = 40.0
    seed: int = 0
    q0: list[float] = field(default_factory=list)
    xi0_px: list[float] = field(default_factory=list)
    xi_d_px: list[float] = field(default_factory=lambda: [0.0, -60.0, 65.0])
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraSetup = field(default_factory=CameraSetup)
    target: TargetParams = field(default_factory=TargetParams)
    obstacle_scene: ObstacleScene = field(default_factory=ObstacleScene)
    range_sensor: RangeSensorParams = field(default_factory=RangeSensorParams)
    robot_faults: RobotFaults = field(default_factory=RobotFaults)
    safety_filter: SafetyFilterParams = field(default_factory=SafetyFilterParams)
    loggers: Optional[list[str]] = None


@dataclass
class Scenario(_ScenarioFields):
    """Everything one run needs (load it with :func:`load_scenario`).

    Attributes
    ----------
    name, description : for humans and file names.
    duration_s : simulated time (s).
    seed : seed of every random source of the run (camera noise, faults).
    q0 : initial configuration [x, y, ψ, θ1 … θn] (m, rad); v(0) = 0. The robot's layer
        sets it to its home pose (``home_arm_angles``).
    xi0_px : the paper's initial features [u1, v1, v2] (px). When given (3 entries) the
        target's initial x, y and mast height are solved so that the noise-free features
        at t = 0 equal them (:func:`place_target`); empty: placed as ``target`` says.
    xi_d_px : the desired features [u1, v1, v2] (px): the task's goal, every
        controller's and the metrics'.
    simulator_config : Drake's ``SimulatorConfig`` (``ApplySimulatorConfig``); its
        integrator matters only for the reduced plant, the one continuous system.
    robot : the robot's name and its plant (:class:`~mmvs_drake.robot.plants.RobotConfig`).
    camera : the eye-in-hand camera (:class:`~mmvs_drake.vision.camera_config.CameraSetup`).
    target, obstacle_scene : the target's path and the obstacle.
    range_sensor : the laser's field of view, range and noise.
    robot_faults : a payload, odometry faults and stale sensors (``faults.py``; none by
        default).
    safety_filter : the filter on the station's v_ref, beneath every controller
        (:class:`~mmvs_drake.control.safety_filter.SafetyFilterParams`; on by default).
    controller : the controller and its config (:class:`ControllerChoice`).
    loggers : the signals to log (names of
        :func:`~mmvs_drake.experiments.diagram.signal_ports`); ``null``: all of them.
    """

    controller: ControllerChoice = field(default_factory=ControllerChoice)

    def robot_model(self) -> Robot:
        """The robot :attr:`robot` names (loaded with the scenario)."""
        return load_robot(self.robot.name)

    @property
    def camera_params(self) -> CameraParams:
        """The camera blocks' parameters (intrinsics and rate from ``camera.config``)."""
        return camera_params(self.camera)

    def validate(self) -> None:
        """Validate every field, naming the first bad one by its dotted path."""
        require_positive("duration_s", self.duration_s)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        robot = self.robot_model()
        require_size(f"q0 (robot {robot.name!r})", self.q0, robot.num_q)
        if len(self.xi0_px) not in (0, 3):
            raise ValueError(f"xi0_px must be empty or have 3 entries, got {len(self.xi0_px)}")
        require_size("xi0_px", self.xi0_px, len(self.xi0_px))
        require_size("xi_d_px", self.xi_d_px, 3)
        require_positive("simulator_config.max_step_size", self.simulator_config.max_step_size)
        self.robot.validate(robot)
        for name in ("camera", "target", "obstacle_scene", "range_sensor", "safety_filter"):
            getattr(self, name).validate(prefix=name)
        self.robot_faults.validate("robot_faults", robot)
        check_plant(self.robot_faults, self.robot.plant_name)
        loop_timing(self)
        problems = plausibility_problems(
            robot,
            self.camera_params,
            self.xi_d_px,
            self.duration_s,
            self.target,
            self.range_sensor,
            self.robot_faults.odometry,
        )
        if problems:
            raise ValueError(problems[0])


def loop_timing(scenario: Scenario) -> LoopTiming:
    """The loop's :class:`~mmvs_drake.control.timing.LoopTiming`: the camera's period and
    capture offset (``camera.config``), staged by one step of the multibody plant (its
    own, or the robot's on the reduced plant: :meth:`RobotConfig.loop_stage_s`)."""
    config = scenario.camera.config
    step = scenario.robot.loop_stage_s(scenario.robot_model())
    try:
        return LoopTiming.from_rates(config.fps, step, config.capture_offset)
    except ValueError as err:
        raise ValueError(
            f"camera.config.fps ({config.fps:g}) and the plant step ({step:g} s): {err}"
        ) from None


def scenario_path(name_or_path: str, relative_to: Path | None = None) -> Path:
    """The YAML file of a scenario given by name (``experiment1``) or by path (relative to
    the folder ``relative_to`` when given, else to the current one)."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if relative_to is not None and not candidate.is_absolute():
            candidate = relative_to / candidate
        if not candidate.is_file():
            raise FileNotFoundError(f"scenario file not found: {candidate}")
        return candidate
    path = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(
            f"unknown scenario {name_or_path!r}; known scenarios: {available_scenarios()}"
        )
    return path


def unbased_file(names: list[str]) -> Path | None:
    """The file of the user's, the first of ``names`` or one of its bases, that names no
    ``base``, so that the chain does not reach a shipped scenario: it is laid over the
    built-in defaults alone, with no obstacle and seed 0, which a user rarely means. None
    when the chain reaches a shipped scenario."""
    path = scenario_path(names[0])
    seen = set()
    while path.parent.resolve() != SCENARIO_DIR.resolve() and path.resolve() not in seen:
        seen.add(path.resolve())
        base = pop_key(_parse(str(path), path.read_text(encoding="utf-8")), "base")
        if base is None:
            return path
        path = scenario_path(_scalar(base) or "", path.parent)
    return None


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped with the toolkit."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


# ------------------------------------------------------------------------------------------
# --set KEY=VALUE
# ------------------------------------------------------------------------------------------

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


def scenario_value(scenario: Scenario, key: str):
    """The value at the dotted ``key`` of ``scenario`` (``controller.kinematic.K`` is in
    the controller's config).

    Raises
    ------
    ValueError
        A key that names no field.
    """
    node = scenario
    for part in key.split("."):
        if isinstance(node, ControllerChoice):
            node = node.config
        if not dataclasses.is_dataclass(node) or not hasattr(node, part):
            raise ValueError(f"{key} is not a field of the scenario")
        node = getattr(node, part)
    return node


def _indexed_list_yaml(text: str, key: str, index: int, raw: str, current: Scenario) -> str:
    """The list at ``key`` of ``current`` with entry ``index`` replaced by the YAML ``raw``,
    as YAML flow text (``--set q0[2]=0.1`` sets all of ``q0``, changed in one entry)."""
    try:
        node = scenario_value(current, key)
    except ValueError as err:
        raise ValueError(f"--set {text}: {err}") from None
    if not isinstance(node, list):
        raise ValueError(
            f"--set {text}: {key} is not a list (it is {type(node).__name__}); "
            "only a list takes an index"
        )
    if index >= len(node):
        raise ValueError(
            f"--set {text}: index {index} is out of range: {key} has {len(node)} entries"
        )
    values = list(node)
    values[index] = yaml.safe_load(raw) if raw else None
    return yaml.safe_dump(values, default_flow_style=True, width=10**6).strip()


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


# ------------------------------------------------------------------------------------------
# Layers
# ------------------------------------------------------------------------------------------

#: The tagged variants of a scenario: dotted path → {name: type}; a layer names one by its
#: tag (``!Reduced``: the name capitalized, or the type's own name) or by the name alone.
VARIANTS = {
    "robot.plant": PLANTS,
    "camera.model": CAMERA_MODELS,
    "target.markers": MARKER_KINDS,
}
_DEFAULT_MAP_TAG = "tag:yaml.org,2002:map"


@dataclass
class _Layer:
    source: str
    node: yaml.MappingNode


@dataclass
class _Section:
    """A controller section of a layer: its source, its mapping, the controller it is for."""

    source: str
    node: yaml.MappingNode
    owner: str


def _parse(source: str, text: str) -> yaml.MappingNode:
    try:
        node = compose_mapping(text)
    except YamlSyntaxError as err:
        raise ValueError(f"{source}:{err}") from None
    if node is None:
        raise ValueError(
            f"{source}: the scenario is empty; a scenario is a mapping of fields "
            "(e.g. duration_s: 10.0)"
        )
    return node


def _file_layers(name: str, relative_to: Path | None = None, seen: tuple = ()) -> list[_Layer]:
    """The layers of the scenario file ``name``: those of its ``base`` first, then its own."""
    path = scenario_path(name, relative_to)
    if path.resolve() in seen:
        chain = " -> ".join(str(p) for p in (*seen, path.resolve()))
        raise ValueError(f"{path}: base: the scenario files name each other in a circle: {chain}")
    node = _parse(str(path), path.read_text(encoding="utf-8"))
    base = pop_key(node, "base")
    layers = []
    if base is not None:
        if not isinstance(base, yaml.ScalarNode) or not base.value:
            raise ValueError(f"{path}: base must name one scenario (a name or a .yaml path)")
        try:
            layers = _file_layers(base.value, path.parent, (*seen, path.resolve()))
        except FileNotFoundError as err:
            raise FileNotFoundError(f"{path}: base: {err}") from None
    return [*layers, _Layer(str(path), node)]


def _scalar(node: yaml.Node | None) -> str | None:
    return node.value if isinstance(node, yaml.ScalarNode) else None


def _robot_named(layer: _Layer) -> str | None:
    """The robot a layer names (``robot: {name: …}``), or None."""
    robot = get_key(layer.node, "robot")
    return _scalar(get_key(robot, "name")) if isinstance(robot, yaml.MappingNode) else None


def _robot_layer(robot: Robot) -> tuple[_ScenarioFields, list[_Layer]]:
    """The robot's first layer: a scenario at its home pose on its multibody plant, and its
    description's ``scenario`` section."""
    base = Scenario(q0=[float(x) for x in robot.home_q()])
    base.robot = RobotConfig(robot.name, robot_plant_params(robot, "multibody"))
    if not robot.scenario_layer:
        return base, []
    return base, [_Layer(f"{robot.path}: scenario", _parse(robot.path, robot.scenario_layer))]


def _variant(tag: str, kinds: dict) -> str | None:
    """The variant name a tag names (``!Reduced``, ``!ReducedPlantParams``), or None."""
    for name, kind in kinds.items():
        if tag in (f"!{name.capitalize()}", f"!{kind.__name__}"):
            return name
    return None


def _apply_variant(source: str, node: yaml.MappingNode, path: str, s: Scenario) -> None:
    """Resolve the variant at ``path`` in the layer ``node``: a switch (a tag or a bare
    name) sets ``s``'s value to the new variant's defaults (a plant's are the robot's), and
    the layer's mapping gets the type's tag, so that it changes the variant in place."""
    parent_key, key = path.split(".")
    parent = get_key(node, parent_key)
    value = get_key(parent, key) if isinstance(parent, yaml.MappingNode) else None
    if value is None:
        return
    kinds = VARIANTS[path]
    owner = getattr(s, parent_key)
    current = getattr(owner, key)
    if isinstance(value, yaml.ScalarNode):
        name = value.value
        if name not in kinds:
            raise ValueError(f"{source}: {path} must be one of {list(kinds)}, got {name!r}")
        value = yaml.MappingNode(_DEFAULT_MAP_TAG, [])
        parent.value = [(k, value if k.value == key else v) for k, v in parent.value]
    elif value.tag != _DEFAULT_MAP_TAG:
        name = _variant(value.tag, kinds)
        if name is None:
            tags = ", ".join(f"!{n.capitalize()}" for n in kinds)
            raise ValueError(f"{source}: {path}: unknown tag {value.tag}; expected one of {tags}")
    else:
        name = next(n for n, kind in kinds.items() if isinstance(current, kind))
    if not isinstance(current, kinds[name]):
        fresh = robot_plant_params(s.robot_model(), name) if parent_key == "robot" else None
        setattr(owner, key, fresh if fresh is not None else kinds[name]())
    value.tag = f"!{kinds[name].__name__}"


def _controller_section(source: str, node: yaml.Node, current: str) -> tuple[_Section, str]:
    """The section of a layer's ``controller`` node, and the controller chosen after it."""
    if isinstance(node, yaml.ScalarNode):  # controller: NAME
        name_text, mapping = node.value, yaml.MappingNode(_DEFAULT_MAP_TAG, [])
    elif isinstance(node, yaml.MappingNode):
        name_text = node.tag[1:] if node.tag != _DEFAULT_MAP_TAG else ""
        mapping = yaml.MappingNode(_DEFAULT_MAP_TAG, node.value)
    else:
        raise ValueError(f"{source}: controller must be a name or a mapping (!NAME {{…}})")
    if not name_text:
        return _Section(source, mapping, current), current
    name, variant = split_choice(name_text)
    try:
        preset = variant_layer(name, variant)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None
    if preset:
        merged = compose_mapping(yaml.safe_dump(preset))
        mapping = yaml.MappingNode(_DEFAULT_MAP_TAG, [*merged.value, *mapping.value])
    return _Section(source, mapping, name), name


class _Loader:
    """The state of one :func:`load_scenario`: the scenario so far, the controller chosen so
    far and the controller sections seen."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.scenario, layers = _robot_layer(robot)
        self.controller = DEFAULT_CONTROLLER
        self.controller_source = f"the default controller {DEFAULT_CONTROLLER}"
        self.sections: list[_Section] = []
        for layer in layers:
            self.apply(layer, robots=False)

    def apply(self, layer: _Layer, robots: bool = True) -> None:
        """Lays ``layer`` over the scenario (its ``robots`` section too, when ``robots``)."""
        node, source = layer.node, layer.source
        per_robot = pop_key(node, "robots") if robots else None
        for forbidden in ("base", "robots"):
            if get_key(node, forbidden) is not None:
                raise ValueError(f"{source}: {forbidden} is not allowed here")
        controller = pop_key(node, "controller")
        if controller is not None:
            section, chosen = _controller_section(source, controller, self.controller)
            if chosen != self.controller:
                self.controller, self.controller_source = chosen, source
            self.sections.append(section)
        robot = get_key(node, "robot")
        if isinstance(robot, yaml.MappingNode):
            pop_key(robot, "name")  # the robot is chosen before any layer is read
        for path in VARIANTS:
            _apply_variant(source, node, path, self.scenario)
        if node.value:
            self._load(source, node)
        if per_robot is not None:
            self._apply_robot_section(source, per_robot)

    def _load(self, source: str, node: yaml.MappingNode) -> None:
        text = node_text(node)
        try:
            scenario = yaml_load_typed(
                schema=Scenario, data=text, defaults=self.scenario, retain_map_defaults=True
            )
        except _LOAD_ERRORS as err:
            problem = schema_problem(_ScenarioFields, parse_layer(text)) or " ".join(
                str(err).split()
            )
            raise ValueError(f"{source}: {problem}") from None
        try:
            scenario.validate()
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None
        self.scenario = scenario

    def _apply_robot_section(self, source: str, node: yaml.Node) -> None:
        if not isinstance(node, yaml.MappingNode):
            raise ValueError(f"{source}: robots must map robot names to scenario layers")
        for key, value in node.value:
            name = key.value
            if name not in available_robots() and name != self.robot.name:
                raise ValueError(
                    f"{source}: robots.{name}: unknown robot; known: {available_robots()}"
                )
            if name == self.robot.name:
                if not isinstance(value, yaml.MappingNode):
                    raise ValueError(f"{source}: robots.{name} must be a mapping of fields")
                self.apply(_Layer(f"{source}: robots.{name}", value), robots=False)

    def finish(self) -> Scenario:
        """The scenario with its controller's config laid from the sections that belong
        to controllers of the final one's config type. Once the config is complete, a
        section that breaks it is refused by name."""
        name = self.controller
        try:
            cls = controller_class(name)
        except ValueError as err:
            raise ValueError(f"{self.controller_source}: {err}") from None
        config, complete = cls.Config(), False
        for section in self.sections:
            if not section.node.value or not _same_config(section.owner, cls):
                continue
            config = _load_config(section, cls, config)
            if problem := _config_problem(cls, config, None):
                raise ValueError(f"{section.source}: {problem}")
            problem = _config_problem(cls, config, self.robot)
            if problem and complete:
                raise ValueError(f"{section.source}: {problem}")
            complete = complete or not problem
        problem = _config_problem(cls, config, self.robot)
        if problem:
            raise ValueError(
                f"controller {name} on robot {self.robot.name!r}: {problem} (the robot's "
                f"layer, {self.robot.path}: scenario, gives its robot-sized settings)"
            )
        return dataclasses.replace(self.scenario, controller=ControllerChoice(name, config))


def _config_problem(cls: type[Controller], config, robot: Robot | None) -> str | None:
    """What ``cls.validate_config`` finds wrong with ``config`` (for ``robot``), or None."""
    try:
        cls.validate_config(config, robot, "controller")
    except ValueError as err:
        return str(err)
    return None


def _same_config(owner: str, cls: type[Controller]) -> bool:
    """Whether a section for the controller ``owner`` applies to ``cls``'s config."""
    try:
        return controller_class(owner).Config is cls.Config
    except ValueError:  # a controller that is not the final one and does not load
        return False


def _load_config(section: _Section, cls: type[Controller], config):
    """``config`` with the controller section laid over it."""
    text = node_text(section.node)
    data = parse_layer(text)
    for key in _dotted_keys(data):
        if key in cls.derived:
            raise ValueError(
                f"{section.source}: controller.{key} cannot be set: it is derived from "
                f"{cls.derived[key]}"
            )
    try:
        return yaml_load_typed(
            schema=cls.Config, data=text, defaults=config, retain_map_defaults=True
        )
    except _LOAD_ERRORS as err:
        problem = schema_problem(cls.Config, data, "controller") or " ".join(str(err).split())
        raise ValueError(f"{section.source}: {problem}") from None


def _dotted_keys(node, prefix: str = "") -> list[str]:
    """Every dotted key path of a parsed YAML mapping (``kinematic.rate_hz``, …)."""
    if not isinstance(node, dict):
        return []
    keys = []
    for key, value in node.items():
        if key == "_tag":
            continue
        path = f"{prefix}{key}"
        keys += [path, *_dotted_keys(value, f"{path}.")]
    return keys


#: What Drake's yaml_load_typed raises for data that does not fit the schema.
_LOAD_ERRORS = (RuntimeError, ValueError, TypeError, AttributeError, AssertionError, KeyError)


def _override_layer(text: str, current: Scenario) -> _Layer:
    source = f"--set {text}"
    return _Layer(source, _parse(source, override_yaml(text, current)))


def _final_robot(layers: list[_Layer], overrides: Sequence[str], robot: str | None) -> str:
    """The robot of the run: the last one the layers, the ``--set robot.name=`` overrides
    or ``robot`` name (default :data:`DEFAULT_ROBOT`)."""
    name = DEFAULT_ROBOT
    for layer in layers:
        name = _robot_named(layer) or name
    for text in overrides:
        key, _, value = text.partition("=")
        if key.strip() == "robot.name" and value.strip():
            name = str(yaml.safe_load(value))
    return robot if robot is not None else name


def load_scenario(
    name_or_path: str | Sequence[str],
    overrides: Sequence[str] = (),
    robot: str | None = None,
    controller: str | None = None,
) -> Scenario:
    """Loads, layers and validates a scenario (see the module docstring).

    Parameters
    ----------
    name_or_path : a shipped scenario's name or the path of a YAML file, or a list of
        them: each is laid over the previous one (an empty list: the robot's layer alone).
    overrides : ``"dotted.key=value"`` strings, each one more layer, e.g.
        ``"controller.kinematic.use_obstacle_avoidance=false"``; a list's entry by its
        index, ``"q0[2]=0.1"``.
    robot : run on this robot (``mmvs run --robot NAME``: a name, or a description file).
    controller : run this controller (``mmvs run --controller NAME``: a shipped name,
        ``NAME+VARIANT``, a plugin's name or ``module:attribute``), laid before the
        overrides.

    Raises
    ------
    FileNotFoundError
        Unknown scenario name or missing file, or unknown robot.
    ValueError
        Unknown key, wrong type or bad value, named by its dotted path and by the layer
        that gave it.
    """
    names = [name_or_path] if isinstance(name_or_path, str) else list(name_or_path)
    layers = [layer for name in names for layer in _file_layers(name)]
    chosen = load_robot(_final_robot(layers, overrides, robot))
    overrides = [text for text in overrides if parse_override(text)[0] != "robot.name"]
    loader = _Loader(chosen)
    for layer in layers:
        loader.apply(layer)
    if controller is not None:
        source = f"--controller {controller}"
        loader.apply(_Layer(source, _parse(source, yaml.safe_dump({"controller": controller}))))
    for text in overrides:
        loader.apply(_override_layer(text, loader.scenario), robots=False)
    scenario = loader.finish()
    scenario.robot.name = chosen.name
    return scenario


def scenario_yaml(scenario: Scenario) -> str:
    """A loaded scenario as YAML: every field that differs from the defaults, its
    controller as a tagged section, so that :func:`load_scenario` of it gives it back."""
    fields = {f.name: getattr(scenario, f.name) for f in dataclasses.fields(_ScenarioFields)}
    text = yaml_dump_typed(_ScenarioFields(**fields), defaults=_ScenarioFields())
    choice = scenario.controller
    config = yaml_dump_typed(choice.config, defaults=type(choice.config)()).strip()
    body = (
        ""
        if config in ("{}", "")
        else "\n" + "\n".join(f"  {line}" for line in config.splitlines())
    )
    return f"{text}controller: !{choice.name}{' {}' if not body else ''}{body}\n"


def place_target(scenario: Scenario, kinematics) -> Scenario:
    """The scenario with the target placed so that ξ(0) = ``xi0_px`` (when given).

    Raises
    ------
    ValueError
        If no placement reproduces ξ(0) (:func:`solve_target_placement`).
    """
    if len(scenario.xi0_px) != 3:
        return scenario
    target = solve_target_placement(
        scenario.q0,
        scenario.xi0_px,
        scenario.target,
        scenario.camera_params.focal_px,
        kinematics,
    )
    return dataclasses.replace(scenario, target=target)


def reference_chi(scenario: Scenario) -> np.ndarray:
    """The platform's χ the scenario treats as true: the reduced plant's own when it runs,
    else the robot's identified χ (its ``plants.reduced``)."""
    robot = scenario.robot_model()
    plant = scenario.robot.plant
    if plant_name(plant) == "reduced":
        return plant.chi_vector("robot.plant", robot.kind)
    return robot.reference_chi()
