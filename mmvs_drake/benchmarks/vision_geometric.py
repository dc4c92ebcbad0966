"""Time per frame of the geometric camera.

``python -m mmvs_drake.benchmarks.vision_geometric [--frames N] [--repeats R]``

Two figures, each the best of R repeats of N frames:

- *update*: the camera's periodic discrete update alone
  (``EvalUniquePeriodicDiscreteUpdate`` on a fixed context: projection,
  validity, seeded noise, latency buffer);
- *simulated*: a Simulator advancing a diagram of a moving scene source and the
  camera over N frames, outputs evaluated once per frame — the cost the camera
  adds to a closed-loop run.

Machine information is printed with the figures.
"""

import argparse
import os
import platform
import time
from importlib.metadata import PackageNotFoundError, version

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mmvs_drake.vision.camera import CameraParams, GeometricCamera

# Camera looking along W's +x (C: +z = W +x, +x = W −y, +y = W −z).
_R_WC0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class _MovingScene(LeafSystem):
    """A camera panning slowly and a two-marker mast moving at 0.3 m/s."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_X_WC
        )
        self.DeclareVectorOutputPort("p_WM", 6, self._calc_p_WM)

    def _calc_X_WC(self, context, output):
        t = context.get_time()
        R = RollPitchYaw(0.0, 0.0, 0.2 * np.sin(t)).ToRotationMatrix().matrix() @ _R_WC0
        output.set_value(RigidTransform(RotationMatrix(R), np.array([0.0, 0.0, 0.5])))

    def _calc_p_WM(self, context, output):
        t = context.get_time()
        base = np.array([1.5 + 0.3 * np.sin(0.2 * t), 0.3 * np.sin(0.3 * t), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        output.SetFromVector(np.concatenate([base + 0.65 * up, base + 0.35 * up]))


def _package_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def machine_info() -> dict[str, str]:
    """Platform, CPU and library versions."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "drake": _package_version("drake"),
    }


def time_update(frames: int, params: CameraParams) -> float:
    """Seconds per call of the camera's discrete update on a fixed context."""
    camera = GeometricCamera(params)
    context = camera.CreateDefaultContext()
    camera.GetInputPort("X_WC").FixValue(
        context, RigidTransform(RotationMatrix(_R_WC0), np.array([0.0, 0.0, 0.5]))
    )
    camera.GetInputPort("p_WM").FixValue(context, [1.5, 0.1, 0.65, 1.5, 0.1, 0.35])
    start = time.perf_counter()
    for _ in range(frames):
        context.SetDiscreteState(camera.EvalUniquePeriodicDiscreteUpdate(context))
    return (time.perf_counter() - start) / frames


def time_simulated(frames: int, params: CameraParams) -> float:
    """Seconds per frame of a Simulator run of a moving scene and the camera."""
    builder = DiagramBuilder()
    scene = builder.AddSystem(_MovingScene())
    camera = builder.AddSystem(GeometricCamera(params))
    builder.Connect(scene.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
    builder.Connect(scene.GetOutputPort("p_WM"), camera.GetInputPort("p_WM"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    camera_context = camera.GetMyContextFromRoot(simulator.get_context())
    features = camera.GetOutputPort("features_px")
    T = 1.0 / params.rate_hz
    start = time.perf_counter()
    for k in range(frames):
        simulator.AdvanceTo((k + 0.5) * T)
        features.Eval(camera_context)
    elapsed = time.perf_counter() - start
    if not np.all(np.isfinite(features.Eval(camera_context))):
        raise RuntimeError("benchmark scene left the camera's view")
    return elapsed / frames


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000, help="frames per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="repeats (best is reported)")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        parser.error("--frames and --repeats must be >= 1")
    params = CameraParams()
    update = min(time_update(args.frames, params) for _ in range(args.repeats))
    simulated = min(time_simulated(args.frames, params) for _ in range(args.repeats))
    for key, value in machine_info().items():
        print(f"{key:>10}: {value}")
    print(
        f"geometric camera, {params.num_markers} markers, {args.frames} frames, "
        f"best of {args.repeats}:"
    )
    print(f"  discrete update alone : {update * 1e6:8.1f} µs/frame")
    print(
        f"  in a Simulator run    : {simulated * 1e6:8.1f} µs/frame "
        f"(scene source + camera, {params.rate_hz:g} Hz)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
