"""Scenarios are data: typed dataclasses loaded from YAML files.

A :class:`Scenario` holds every value a run needs: the initial
configuration, the desired and initial features, every block's parameters,
the target's path and the obstacle. The experiments of the paper are the
files ``experiment1.yaml`` and ``experiment2.yaml`` next to this module;
:func:`load_scenario` takes such a name or a path, applies ``--set``-style
overrides by dotted path, loads the result with
``pydrake.common.yaml.yaml_load_typed`` (unknown keys fail there, naming the
key) and validates every field (bad values fail naming the field).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import copy
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from mmvs_drake.checks import require_in, require_positive, require_size
from mmvs_drake.control.adaptive_compensator import AdaptiveParams
from mmvs_drake.control.kinematic_controller import KinematicControllerParams
from mmvs_drake.control.obstacle_avoidance import ObstacleAvoidanceParams
from mmvs_drake.experiments.target_motion import TargetParams
from mmvs_drake.robot.plants import RobotConfig
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.estimator import AlphaBetaParams
from mmvs_drake.vision.reconstruction import ReconstructionParams

SCENARIO_DIR = Path(__file__).resolve().parent
CAMERA_TYPES = ("geometric", "rendered")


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
    q0 : initial configuration [x, y, ψ, θ1, θ2, θ3] (m, rad); v(0) = 0.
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
    robot, camera, reconstruction, estimator, kinematic, avoidance, adaptive,
    target, obstacle_scene : the blocks' parameters (see each class).
    """

    name: str = "custom"
    description: str = ""
    duration_s: float = 40.0
    seed: int = 0
    q0: list[float] = field(default_factory=lambda: [0.0] * 6)
    xi0_px: list[float] = field(default_factory=list)
    initial_chi_error: Optional[float] = 0.25
    camera_type: str = "geometric"
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraParams = field(default_factory=CameraParams)
    reconstruction: ReconstructionParams = field(default_factory=ReconstructionParams)
    estimator: AlphaBetaParams = field(default_factory=AlphaBetaParams)
    kinematic: KinematicControllerParams = field(default_factory=KinematicControllerParams)
    avoidance: ObstacleAvoidanceParams = field(default_factory=ObstacleAvoidanceParams)
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    target: TargetParams = field(default_factory=TargetParams)
    obstacle_scene: ObstacleScene = field(default_factory=ObstacleScene)

    def validate(self) -> None:
        """Validate every field, naming the first bad one by its dotted path."""
        require_positive("duration_s", self.duration_s)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        require_size("q0", self.q0, 6)
        if len(self.xi0_px) not in (0, 3):
            raise ValueError(f"xi0_px must be empty or have 3 entries, got {len(self.xi0_px)}")
        require_size("xi0_px", self.xi0_px, len(self.xi0_px))
        if self.initial_chi_error is not None and not (
            np.isfinite(self.initial_chi_error) and self.initial_chi_error > -1
        ):
            raise ValueError(f"initial_chi_error must be > -1, got {self.initial_chi_error!r}")
        require_in("camera_type", self.camera_type, CAMERA_TYPES)
        for name in (
            "robot",
            "camera",
            "reconstruction",
            "estimator",
            "kinematic",
            "avoidance",
            "adaptive",
            "target",
            "obstacle_scene",
        ):
            getattr(self, name).validate(prefix=name)
        for name, rate in (
            ("estimator.rate_hz", self.estimator.rate_hz),
            ("kinematic.rate_hz", self.kinematic.rate_hz),
            ("avoidance.rate_hz", self.avoidance.rate_hz),
        ):
            if abs(rate - self.camera.rate_hz) > 1e-9:
                raise ValueError(
                    f"{name} ({rate}) must equal camera.rate_hz ({self.camera.rate_hz}): the "
                    "vision and kinematic blocks run once per frame"
                )
        if abs(self.kinematic.focal_px - self.camera.focal_px) > 1e-9:
            raise ValueError(
                f"kinematic.focal_px ({self.kinematic.focal_px}) must equal camera.focal_px "
                f"({self.camera.focal_px})"
            )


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


def _set_dotted(data: dict, dotted: str, value) -> None:
    keys = dotted.split(".")
    node = data
    for i, key in enumerate(keys[:-1]):
        child = node.get(key)
        if child is None:
            child = {}
            node[key] = child
        if not isinstance(child, dict):
            raise ValueError(f"--set {dotted}: {'.'.join(keys[: i + 1])} is not a mapping")
        node = child
    node[keys[-1]] = value


def parse_override(text: str) -> tuple[str, object]:
    """Parses ``KEY=VALUE`` (VALUE in YAML syntax: 0.3, true, [1, 2]) into (key, value)."""
    if "=" not in text:
        raise ValueError(f"--set expects KEY=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"--set expects KEY=VALUE, got {text!r}")
    return key, yaml.safe_load(raw)


def load_scenario(name_or_path: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Loads, overrides and validates a scenario.

    Parameters
    ----------
    name_or_path : a shipped scenario's name or the path of a YAML file.
    overrides : ``"dotted.key=value"`` strings applied before typed loading,
        e.g. ``"kinematic.use_obstacle_avoidance=false"``.

    Raises
    ------
    FileNotFoundError
        Unknown scenario name or missing file.
    ValueError
        Unknown key (named), wrong type or bad value (named by its dotted path).
    """
    path = scenario_path(name_or_path)
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a scenario must be a mapping of fields")
    data = copy.deepcopy(data)
    for text in overrides:
        key, value = parse_override(text)
        _set_dotted(data, key, value)
    try:
        scenario = yaml_load_typed(
            schema=Scenario,
            data=yaml.safe_dump(data),
            defaults=Scenario(),
            retain_map_defaults=True,
        )
    except RuntimeError as err:
        raise ValueError(f"{path}: {err}") from None
    scenario.validate()
    return scenario


def scenario_to_dict(scenario: Scenario) -> dict:
    """A plain dict of the scenario (for metrics.json and reproducibility)."""

    def convert(value):
        if isinstance(value, np.ndarray):
            return value.tolist()
        return value

    return {k: convert(v) for k, v in dataclasses.asdict(scenario).items()}
