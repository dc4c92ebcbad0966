"""Time per frame of the rendered camera (RgbdSensor + RenderEngineVtk + its detector).

``python -m mmvs_drake.benchmarks.vision_rendered [--frames N] [--renderer ENGINE]
[--backend EGL|GLX] [--markers spheres|apriltag|aruco] [--calibration NAME]``

The scene is the robot (kinematic), the floor, the target and its markers in
view, at the camera's size (640×480 by default). The robot turns between
frames (yaw 0.15·sin(0.3 k) rad at frame k: up to about 25 px per frame, against
at most 3 px in the experiments) so that every frame is rendered anew. Figures,
each averaged over N frames (N >= 50):

- *render*: evaluating the sensor's colour image (RenderEngineVtk, headless,
  or ``--renderer RenderEngineGl``, which needs an X display: ``DISPLAY``; VTK's
  ``--backend``: ``RenderEngineVtkParams.backend``, EGL or GLX, default Drake's choice);
- *lens* (with ``--calibration``): distorting the render into the lens's image
  (``cv2.remap``, ``vision/lens.py``);
- *detect* of tags (``--markers apriltag|aruco``): ``cv2.aruco`` on the frame and the
  corners undistorted (``tag_detector.detect_tags`` + ``tag_frame``);
- *detect*: on those images, in order, :func:`~mmvs_drake.vision.detector.track_markers`
  (what the ``MarkerDetector`` runs: each marker looked for in a region around
  its last blob, the whole image when that fails; the frames that needed the
  whole image are counted) and, for comparison, the full-frame search
  :func:`~mmvs_drake.vision.detector.detect_markers` alone (the cost of a frame
  in which the markers are lost);
- *simulated*: a Simulator advancing the diagram over one frame instant
  (render + detection in the detector's discrete update), without and with a
  ``FrameRecorder`` on the colour image (the recorder reuses the cached image
  and copies it). Beside the wall time, the process's CPU time over all its
  threads (the renderer's included) per frame, which depends less on what
  else the machine runs.

Target (docs/performance.md, the 2-core reference machine): Experiment II with the
rendered camera at 640×480 at 3× real time or more, i.e. at most
``TARGET_MS_PER_FRAME`` = 13 ms per frame for render + detection in a
Simulator (the camera runs at 25 fps). Machine information is printed with
the figures; on a shared machine the times are noisy.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot
from mmvs_drake.robot.models import add_floor
from mmvs_drake.robot.plants import add_posed_robot
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.camera_config import (
    RENDER_ENGINES,
    CameraSetup,
    camera_params,
    default_camera_config,
    default_render_engine,
)
from mmvs_drake.vision.detector import detect_markers, track_markers
from mmvs_drake.vision.frame_recorder import FrameRecorder
from mmvs_drake.vision.markers import MARKER_KINDS, Markers, SphereMarkers, is_tag
from mmvs_drake.vision.rendered_camera import (
    RenderedCameraPorts,
    add_kinematic_target,
    add_rendered_camera,
)

#: Target of render + detection per frame in a Simulator (ms): 3× real time at 25 fps.
TARGET_MS_PER_FRAME = 13.0
#: Robot configuration: level arm, camera at about 0.47 m looking along W's +x.
_Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3])
#: Target 1.6 m ahead, marker 2 at about the camera's height.
_TARGET = np.array([2.1, 0.0, 0.4, 0.45])


@dataclass
class _Scene:
    diagram: Diagram
    robot_q: ConstantVectorSource
    ports: RenderedCameraPorts


def _build_scene(
    params: CameraParams,
    record: bool,
    renderer: str = "RenderEngineVtk",
    markers: Markers | None = None,
    backend: str = "",
) -> _Scene:
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot, robot_q = add_posed_robot(
        builder, scene_graph, load_robot(DEFAULT_ROBOT), _Q0, add_scene=add_floor
    )
    _, target_input = add_kinematic_target(builder, scene_graph, markers=markers)
    target = builder.AddSystem(ConstantVectorSource(_TARGET))
    builder.Connect(target.get_output_port(), target_input)
    config = default_camera_config()
    config.renderer_class = renderer  # our lights for it (camera_config.resolve_renderer)
    if renderer == "RenderEngineVtk":
        engine = default_render_engine()
        engine.backend = backend
        config.renderer_class = engine
    ports = add_rendered_camera(
        builder, scene_graph, robot, "camera", params, config=config, markers=markers
    )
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


@dataclass
class FrameTimes:
    """Seconds per frame of one benchmark run (see the module docstring).

    Attributes
    ----------
    render : evaluating the colour image.
    track : ``track_markers`` on the frames in order (the detector's own path); tags:
        ``detect_tags`` + ``tag_frame``.
    full_frame : ``detect_markers`` on each frame (the full-frame search alone); tags: as
        ``track``.
    full_frame_searches : frames in which ``track_markers`` searched the whole
        image for a marker (the first one always does).
    lens : distorting the render into the lens's image (0 without a calibration).
    """

    render: float
    track: float
    full_frame: float
    full_frame_searches: int
    lens: float = 0.0


def _cpu_s() -> float:
    """CPU time (s) of this process so far, over all its threads."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _rendered_frames(
    frames: int,
    params: CameraParams,
    renderer: str,
    markers: Markers | None = None,
    backend: str = "",
) -> tuple[list[np.ndarray], float, float]:
    """``frames`` colour images of the turning robot's view (the lens's, with a
    calibration), seconds per render and per lens remap."""
    scene = _build_scene(params, False, renderer, markers, backend)
    context = scene.diagram.CreateDefaultContext()
    sensor_context = scene.ports.sensor.GetMyContextFromRoot(context)
    render_port = scene.ports.sensor.color_image_output_port()
    lens = scene.ports.lens
    lens_context = lens.GetMyContextFromRoot(context) if lens is not None else None
    render_port.Eval(sensor_context)  # the first render initializes the renderer
    images = []
    render = remap = 0.0
    for k in range(frames):
        _set_yaw(scene, context, k + 1)
        start = time.perf_counter()
        image = render_port.Eval(sensor_context)
        render += time.perf_counter() - start
        if lens is not None:
            start = time.perf_counter()
            image = scene.ports.color_image.Eval(lens_context)
            remap += time.perf_counter() - start
        images.append(np.array(image.data, copy=True))
    return images, render / frames, remap / frames


def _time_tags(images: list[np.ndarray], params: CameraParams, markers: Markers) -> float:
    """Seconds per frame of ``detect_tags`` + ``tag_frame`` (the TagDetector's update)."""
    from mmvs_drake.vision.camera import tag_frame
    from mmvs_drake.vision.tag_detector import detect_tags, make_aruco_detector

    detector = make_aruco_detector(markers)
    lens = params.lens
    total = 0.0
    for k, rgba in enumerate(images):
        start = time.perf_counter()
        corners, found = detect_tags(rgba, detector, markers.ids)
        _, valid, _ = tag_frame(corners, found, params, lens, k)
        total += time.perf_counter() - start
        if not np.all(valid == 1.0):
            raise RuntimeError("benchmark scene: a tag left the camera's view")
    return total / len(images)


def time_render_and_detect(
    frames: int,
    params: CameraParams,
    renderer: str = "RenderEngineVtk",
    markers: Markers | None = None,
    backend: str = "",
) -> FrameTimes:
    """Seconds per frame of rendering the colour image and of detecting the markers in it."""
    images, render, remap = _rendered_frames(frames, params, renderer, markers, backend)
    if is_tag(markers):
        detect = _time_tags(images, params, markers)
        return FrameTimes(render, detect, detect, 0, remap)
    regions = np.full((params.num_markers, 4), -1)
    track, searches = 0.0, 0
    for rgba in images:
        start = time.perf_counter()
        tracking = track_markers(rgba, regions)
        track += time.perf_counter() - start
        regions = tracking.regions
        searches += int(tracking.full_frame.any())
        if not np.all(tracking.valid == 1.0):
            raise RuntimeError("benchmark scene: a marker left the camera's view")
    full = 0.0
    for rgba in images:
        start = time.perf_counter()
        detect_markers(rgba)
        full += time.perf_counter() - start
    return FrameTimes(render, track / frames, full / frames, searches, remap)


def time_simulated(
    frames: int,
    params: CameraParams,
    record: bool,
    renderer: str = "RenderEngineVtk",
    markers: Markers | None = None,
    backend: str = "",
) -> tuple[float, float]:
    """Wall and CPU seconds per frame of a Simulator run (render + detection [+ recording])."""
    scene = _build_scene(params, record, renderer, markers, backend)
    simulator = Simulator(scene.diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    period = 1.0 / params.rate_hz
    simulator.AdvanceTo(0.5 * period)  # frame 0 initializes the renderer
    start, cpu_start = time.perf_counter(), _cpu_s()
    for k in range(1, frames + 1):
        _set_yaw(scene, context, k)
        simulator.AdvanceTo((k + 0.5) * period)
    elapsed, cpu = time.perf_counter() - start, _cpu_s() - cpu_start
    valid = scene.ports.valid.Eval(scene.ports.detector.GetMyContextFromRoot(context))
    if not np.all(valid == 1.0):
        raise RuntimeError("benchmark scene: a marker left the camera's view")
    return elapsed / frames, cpu / frames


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
        "opencv-python-headless": _package_version("opencv-python-headless"),
        "DISPLAY": os.environ.get("DISPLAY", "(unset: headless EGL)"),
    }


def _verdict(ms: float) -> str:
    met = "met" if ms <= TARGET_MS_PER_FRAME else "not met"
    return f"target <= {TARGET_MS_PER_FRAME:g} ms: {met}"


def _rows(
    times: FrameTimes,
    simulated: tuple[float, float],
    recorded: tuple[float, float],
    frames: int,
    tags: bool = False,
) -> list[tuple[str, float, str]]:
    """(figure, ms per frame, remark) of the printed table."""
    render, track, lens = times.render * 1e3, times.track * 1e3, times.lens * 1e3
    searched = f"{times.full_frame_searches} of {frames} frames searched whole"
    wall, cpu = simulated[0] * 1e3, simulated[1] * 1e3
    rows = [("render", render, "")]
    if times.lens:
        rows.append(("lens (cv2.remap)", lens, ""))
    if tags:
        rows.append(("detect (cv2.aruco + undistort)", track, ""))
    else:
        rows += [
            ("detect (track_markers: regions)", track, searched),
            ("detect (detect_markers: full frame)", times.full_frame * 1e3, "markers lost"),
        ]
    total = render + lens + track
    return [
        *rows,
        ("render + lens + detect" if times.lens else "render + detect", total, _verdict(total)),
        ("Simulator, render + detect", wall, f"{_verdict(wall)}; CPU {cpu:.1f} ms"),
        ("Simulator, + FrameRecorder", recorded[0] * 1e3, f"CPU {recorded[1] * 1e3:.1f} ms"),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="frames to average (>= 50)")
    parser.add_argument(
        "--renderer",
        choices=list(RENDER_ENGINES),
        default="RenderEngineVtk",
        help="render engine (RenderEngineGl needs an X display)",
    )
    parser.add_argument(
        "--backend",
        choices=("", "EGL", "GLX"),
        default="",
        help="RenderEngineVtkParams.backend (default: Drake's choice)",
    )
    parser.add_argument("--markers", choices=list(MARKER_KINDS), default="spheres")
    parser.add_argument(
        "--calibration", default="", help="the camera's lens (e.g. webcam_640x480)"
    )
    args = parser.parse_args(argv)
    if args.frames < 50:
        parser.error("--frames must be >= 50")
    # The scenarios' camera (640×480, f = 550 px, 25 fps), noise-free.
    params = camera_params(CameraSetup(noise_std_px=0.0, calibration=args.calibration))
    markers = MARKER_KINDS[args.markers]()
    markers = None if isinstance(markers, SphereMarkers) else markers
    run = (params, args.renderer, markers, args.backend)
    times = time_render_and_detect(args.frames, *run)
    simulated = time_simulated(args.frames, params, False, *run[1:])
    recorded = time_simulated(args.frames, params, True, *run[1:])
    for key, value in machine_info().items():
        print(f"{key:>10}: {value}")
    engine = args.renderer + (f" (backend {args.backend})" if args.backend else "")
    print(
        f"rendered camera {params.width_px}×{params.height_px}, f = {params.focal_px:g} px, "
        f"{engine}, {args.markers}, lens {args.calibration or 'none'}, mean over "
        f"{args.frames} frames:"
    )
    for label, ms, remark in _rows(times, simulated, recorded, args.frames, is_tag(markers)):
        print(f"  {label:<36}: {ms:7.2f} ms/frame" + (f"   ({remark})" if remark else ""))
    print(
        f"  → at most {1.0 / simulated[0]:.0f} rendered frames per second of wall time, "
        f"{1.0 / (simulated[0] * params.rate_hz):.2f}× real time at {params.rate_hz:g} fps"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
