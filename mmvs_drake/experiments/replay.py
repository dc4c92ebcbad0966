"""A self-contained Meshcat replay (``replay.html``) of a run, from its logged signals.

The run itself is simulated without visualization; afterwards a
scene-only diagram — the robot, the target, the floor and the obstacle, all
kinematic — is posed at the logged configurations and recorded into a
Meshcat animation, which ``Meshcat.StaticHtml()`` writes as one HTML file
that opens in a browser without a server. The Meshcat server that records
it lives only while the file is written, so its "Meshcat listening at
http://localhost:…" notice is silenced (:func:`_quiet_drake_log`), and it
listens on loopback only (:func:`recorder_meshcat`; Drake's default is every
interface). The view opens on the whole run: the robot's and the target's paths and
the obstacle (:func:`framing_camera`), not on Meshcat's default spot near the origin.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
    SceneGraph,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.robot.models import (
    MARKER_SEPARATION_M,
    add_floor,
    add_mobile_manipulator,
    add_obstacle,
    add_target,
)

#: Vertical field of view (degrees) of Meshcat's default perspective camera.
MESHCAT_FOV_DEG = 75.0
#: Height (m) drawn above the robot's path when framing it: above its arm and camera.
ROBOT_HEIGHT_M = 1.0


@contextlib.contextmanager
def _quiet_drake_log(level: int = logging.WARNING):
    """Raise the level of Drake's logger (``logging.getLogger("drake")``) to ``level``.

    pydrake routes Drake's C++ log to that Python logger and syncs its level
    back to C++, so INFO messages such as Meshcat's URL are not emitted at all.
    The previous level is restored on exit.
    """
    logger = logging.getLogger("drake")
    saved = logger.level
    logger.setLevel(max(level, logger.getEffectiveLevel()))
    try:
        yield
    finally:
        logger.setLevel(saved)


def framing_camera(
    points_W: np.ndarray,
    toward_xy: np.ndarray,
    fov_deg: float = MESHCAT_FOV_DEG,
    elevation_deg: float = 35.0,
    margin: float = 1.1,
) -> tuple[np.ndarray, np.ndarray]:
    """A camera position and view target (W, m) from which every one of ``points_W``
    (N×3, m) is in view.

    The target is the centre of the points' bounding box; the camera looks at it
    along the horizontal direction ``toward_xy`` (for instance from the robot's
    start towards the centre), from ``elevation_deg`` above the horizon, at the
    distance at which the box's bounding sphere, enlarged by ``margin``, fits
    within the cone of half-angle ``fov_deg / 2`` (the vertical field of view; a
    browser window wider than tall sees more across).
    """
    points = np.asarray(points_W, dtype=float).reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = (lo + hi) / 2
    radius = max(margin * np.linalg.norm(hi - lo) / 2, 0.5)
    distance = radius / np.sin(np.radians(fov_deg) / 2)
    toward = np.asarray(toward_xy, dtype=float)[:2]
    toward = toward / np.linalg.norm(toward) if np.linalg.norm(toward) > 1e-9 else np.array([1, 0])
    elevation = np.radians(elevation_deg)
    back = -np.array([*(np.cos(elevation) * toward), -np.sin(elevation)])
    return center + distance * back, center


def _run_points(signals: dict[str, np.ndarray], scenario) -> np.ndarray:
    """Points (N×3, W, m) of what the replay shows over the run: the robot's path up to
    its arm's height, the target's markers and the obstacle's cylinder."""
    xy = signals["q"][:, :2]
    target = signals["target_positions"]
    points = [
        np.column_stack([xy, np.zeros(len(xy))]),
        np.column_stack([xy, np.full(len(xy), ROBOT_HEIGHT_M)]),
        np.column_stack([target[:, :2], np.zeros(len(target))]),
        np.column_stack([target[:, :2], target[:, 3] + MARKER_SEPARATION_M]),
    ]
    obstacle = scenario.obstacle_scene
    if obstacle.enabled:
        (cx, cy), r, h = obstacle.center_xy, obstacle.radius_m, obstacle.height_m
        points.append([[cx - r, cy - r, 0.0], [cx + r, cy + r, h]])
    return np.vstack(points)


def recorder_meshcat() -> Meshcat:
    """A Meshcat that listens on localhost only: a recorder nobody else need reach."""
    return Meshcat(MeshcatParams(host="localhost"))


def write_replay_html(
    signals: dict[str, np.ndarray], scenario, path: Path, fps: float = 15.0
) -> Path:
    """Writes the Meshcat replay of ``signals`` to ``path`` and returns it."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    plant = builder.AddSystem(MultibodyPlant(0.0))
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    builder.Connect(
        plant.get_geometry_pose_output_port(),
        scene_graph.get_source_pose_port(plant.get_source_id()),
    )
    robot = add_mobile_manipulator(plant, scenario.robot_model())
    target = add_target(plant)
    add_floor(plant)
    obstacle = scenario.obstacle_scene
    if obstacle.enabled:
        add_obstacle(plant, obstacle.center_xy, obstacle.radius_m, obstacle.height_m)
    plant.Finalize()
    with _quiet_drake_log():
        meshcat = recorder_meshcat()  # for StaticHtml, not a viewer: no URL to announce
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    t = signals["t"]
    visualizer.StartRecording(set_transforms_while_recording=False)
    for time in np.arange(t[0], t[-1] + 1e-9, 1.0 / fps):
        k = min(int(np.searchsorted(t, time)), len(t) - 1)
        plant.SetPositions(plant_context, robot, signals["q"][k])
        plant.SetPositions(plant_context, target, signals["target_positions"][k])
        context.SetTime(float(time))
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    points = _run_points(signals, scenario)
    start_xy = signals["q"][0, :2]
    center_xy = (points.min(axis=0)[:2] + points.max(axis=0)[:2]) / 2
    toward = center_xy - start_xy
    if np.linalg.norm(toward) < 1e-6:  # a run that stays put: look along the robot
        toward = np.array([np.cos(signals["q"][0, 2]), np.sin(signals["q"][0, 2])])
    meshcat.SetCameraPose(*framing_camera(points, toward))
    path = Path(path)
    path.write_text(meshcat.StaticHtml())
    return path
