"""Time per frame of the rendered camera (RgbdSensor + RenderEngineVtk + MarkerDetector).

``python -m mmvs_drake.benchmarks.vision_rendered [--frames N]``

The scene is the robot (kinematic), the floor, the target and its markers in
view, at the camera's size (640×480 by default). The robot turns a little
between frames so that every frame is rendered anew. Figures, each averaged
over N frames (N >= 50):

- *render*: evaluating the sensor's colour image (RenderEngineVtk, headless);
- *detect*: :func:`mmvs_drake.vision.detector.detect_markers` on those images;
- *simulated*: a Simulator advancing the diagram over one frame instant
  (render + detection in the detector's discrete update), without and with a
  ``FrameRecorder`` on the colour image (the recorder reuses the cached image,
  so the two should be close).

Machine information is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from mmvs_drake.robot.models import add_floor, add_mobile_manipulator
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.detector import detect_markers
from mmvs_drake.vision.frame_recorder import FrameRecorder
from mmvs_drake.vision.rendered_camera import (
    RenderedCameraPorts,
    add_kinematic_target,
    add_rendered_camera,
)

#: Robot configuration: level arm, camera at about 0.47 m looking along W's +x.
_Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3])
#: Target 1.6 m ahead, marker 2 at about the camera's height.
_TARGET = np.array([2.1, 0.0, 0.4, 0.45])


@dataclass
class _Scene:
    diagram: Diagram
    robot_q: ConstantVectorSource
    ports: RenderedCameraPorts


def _build_scene(params: CameraParams, record: bool) -> _Scene:
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = MultibodyPlant(0.0)
    robot.set_name("robot_plant")
    robot.RegisterAsSourceForSceneGraph(scene_graph)
    add_mobile_manipulator(robot)
    add_floor(robot)
    robot.Finalize()
    robot_q = builder.AddSystem(ConstantVectorSource(_Q0))
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(robot))
    builder.Connect(robot_q.get_output_port(), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(robot.get_source_id())
    )
    _, target_input = add_kinematic_target(builder, scene_graph)
    target = builder.AddSystem(ConstantVectorSource(_TARGET))
    builder.Connect(target.get_output_port(), target_input)
    ports = add_rendered_camera(builder, scene_graph, robot, "camera", params)
    if record:
        recorder = builder.AddSystem(
            FrameRecorder(1.0 / params.rate_hz, params.width_px, params.height_px)
        )
        builder.Connect(ports.color_image, recorder.get_input_port())
    return _Scene(builder.Build(), robot_q, ports)


def _set_yaw(scene: _Scene, context, k: int) -> None:
    q = _Q0.copy()
    q[2] = 0.15 * np.sin(0.3 * k)
    source_context = scene.robot_q.GetMyContextFromRoot(context)
    scene.robot_q.get_mutable_source_value(source_context).SetFromVector(q)


def time_render_and_detect(frames: int, params: CameraParams) -> tuple[float, float]:
    """Seconds per frame of rendering the colour image, and of detecting the markers in it."""
    scene = _build_scene(params, record=False)
    context = scene.diagram.CreateDefaultContext()
    sensor_context = scene.ports.sensor.GetMyContextFromRoot(context)
    port = scene.ports.color_image
    port.Eval(sensor_context)  # the first render initializes the renderer
    images = []
    render = 0.0
    for k in range(frames):
        _set_yaw(scene, context, k + 1)
        start = time.perf_counter()
        image = port.Eval(sensor_context)
        render += time.perf_counter() - start
        images.append(np.array(image.data, copy=True))
    detect = 0.0
    for rgba in images:
        start = time.perf_counter()
        _, valid = detect_markers(rgba)
        detect += time.perf_counter() - start
        if not np.all(valid == 1.0):
            raise RuntimeError("benchmark scene: a marker left the camera's view")
    return render / frames, detect / frames


def time_simulated(frames: int, params: CameraParams, record: bool) -> float:
    """Seconds per frame of a Simulator run (render + detection [+ recording])."""
    scene = _build_scene(params, record=record)
    simulator = Simulator(scene.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    period = 1.0 / params.rate_hz
    simulator.AdvanceTo(0.5 * period)  # frame 0 initializes the renderer
    start = time.perf_counter()
    for k in range(1, frames + 1):
        _set_yaw(scene, context, k)
        simulator.AdvanceTo((k + 0.5) * period)
    elapsed = time.perf_counter() - start
    valid = scene.ports.valid.Eval(scene.ports.detector.GetMyContextFromRoot(context))
    if not np.all(valid == 1.0):
        raise RuntimeError("benchmark scene: a marker left the camera's view")
    return elapsed / frames


def _package_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, str]:
    """Platform, CPU, library versions and the display the renderer may use."""
    return {
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": _package_version("scipy"),
        "drake": _package_version("drake"),
        "DISPLAY": os.environ.get("DISPLAY", "(unset: headless EGL)"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames to average (>= 50)")
    args = parser.parse_args(argv)
    if args.frames < 50:
        parser.error("--frames must be >= 50")
    params = CameraParams(noise_std_px=0.0)
    render, detect = time_render_and_detect(args.frames, params)
    simulated = time_simulated(args.frames, params, record=False)
    recorded = time_simulated(args.frames, params, record=True)
    for key, value in machine_info().items():
        print(f"{key:>10}: {value}")
    print(
        f"rendered camera {params.width_px}×{params.height_px}, f = {params.focal_px:g} px, "
        f"mean over {args.frames} frames:"
    )
    print(f"  render (RenderEngineVtk)        : {render * 1e3:7.2f} ms/frame")
    print(f"  detect (detect_markers)         : {detect * 1e3:7.2f} ms/frame")
    print(f"  Simulator, render + detect      : {simulated * 1e3:7.2f} ms/frame")
    print(f"  Simulator, + FrameRecorder      : {recorded * 1e3:7.2f} ms/frame")
    print(f"  → at most {1.0 / simulated:.0f} rendered frames per second of wall time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
