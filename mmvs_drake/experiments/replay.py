"""A self-contained Meshcat replay (``replay.html``) of a run, from its logged signals.

The run itself is simulated without visualization (faster); afterwards a
scene-only diagram — the robot, the target, the floor and the obstacle, all
kinematic — is posed at the logged configurations and recorded into a
Meshcat animation, which ``Meshcat.StaticHtml()`` writes as one HTML file
that opens in a browser without a server. The Meshcat server that records
it lives only while the file is written, so its "Meshcat listening at
http://localhost:…" notice is silenced (:func:`_quiet_drake_log`), and it
listens on loopback only (:func:`recorder_meshcat`; Drake's default is every
interface).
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

from mmvs_drake.robot.models import add_floor, add_mobile_manipulator, add_obstacle, add_target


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
    robot = add_mobile_manipulator(plant, scenario.robot.name)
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
    path = Path(path)
    path.write_text(meshcat.StaticHtml())
    return path
