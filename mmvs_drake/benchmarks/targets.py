"""``mmvs bench`` (``make bench``): the speed and memory figures beside their targets.

``python -m mmvs_drake.benchmarks.targets [--duration S] [--frames N] [--skip-rendered]``

The targets are those of docs/performance.md, on the 2-core reference machine. Each
figure is measured and printed beside its target with whether it is met; no test
asserts a time (a shared machine makes wall-clock asserts flaky):

- Experiment II, reduced + geometric: simulated s per wall s ≥ 100;
- Experiment II, multibody + geometric: ≥ 30;
- Experiment II, rendered camera (640×480), the scenario's plant: ≥ 3, and
  the rendered camera's render + detection in a Simulator ≤ 13 ms per frame
  (with RenderEngineVtk, and with RenderEngineGl when an X display is set);
- the loop's Python per camera frame (reconstruction, estimator, avoidance,
  kinematic controller, the compensator's updates) ≤ 0.3 ms;
- the peak memory of a geometric run ≤ 200 MiB;
- campaign throughput: Experiment II runs (60 s) per hour per core, for both
  plants (no target: the figure that sets what a campaign costs);
- the floor of each plant's run, with every Python update skipped
  (:mod:`.floor`; no target: no speed-up of the blocks can pass it).

Each Experiment II run is its own process (:mod:`.experiments`), so that its
peak memory is its own. A campaign's run builds its diagram, simulates and
computes the metrics: that whole time sets the throughput.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass

from mmvs_drake.benchmarks.experiments import measure_in_process
from mmvs_drake.benchmarks.floor import floor_realtime_factor
from mmvs_drake.benchmarks.plants import machine_info

#: Experiment II's length (s): the throughput is for 60 s runs whatever ``--duration`` is.
CAMPAIGN_RUN_S = 60.0
#: Simulated seconds of the run whose callbacks are timed for the loop's Python per frame.
LOOP_PYTHON_RUN_S = 20.0


@dataclass(frozen=True)
class Figure:
    """One row of the table: a measured value against its target.

    ``at_least`` says which side of the target is good (True: value ≥ target);
    a figure without a target (``target = None``) is reported, not judged.
    """

    name: str
    value: float
    unit: str
    target: float | None = None
    at_least: bool = True

    @property
    def met(self) -> str:
        if self.target is None:
            return "—"
        ok = self.value >= self.target if self.at_least else self.value <= self.target
        return "yes" if ok else "no"

    def row(self) -> str:
        sign = "≥" if self.at_least else "≤"
        target = "" if self.target is None else f"{sign} {self.target:g} {self.unit}"
        return f"| {self.name} | {self.value:.3g} {self.unit} | {target} | {self.met} |"


def experiment_figures(duration: float | None, rendered: bool) -> list[Figure]:
    """Experiment II's speed, memory and throughput figures (one process per run)."""
    rows = {
        plant: measure_in_process("experiment2", plant, "geometric", duration)
        for plant in ("reduced", "multibody")
    }
    figures = [
        Figure("Experiment II, reduced + geometric", rows["reduced"]["realtime_factor"], "×", 100),
        Figure(
            "Experiment II, multibody + geometric", rows["multibody"]["realtime_factor"], "×", 30
        ),
    ]
    if rendered:
        row = measure_in_process("experiment2", "multibody", "rendered", duration)
        figures.append(Figure("Experiment II, rendered camera", row["realtime_factor"], "×", 3))
        if os.environ.get("DISPLAY"):  # RenderEngineGl needs an X display (e.g. xvfb-run)
            gl = ["camera.config.renderer_class=RenderEngineGl"]
            row = measure_in_process("experiment2", "multibody", "rendered", duration, gl)
            name = "Experiment II, rendered camera (RenderEngineGl)"
            figures.append(Figure(name, row["realtime_factor"], "×", 3))
    for plant in rows:
        # No target: what the diagram costs with every update skipped (benchmarks.floor).
        floor = floor_realtime_factor("experiment2", plant, duration)["realtime_factor"]
        figures.append(Figure(f"floor: {plant}, every Python update skipped", floor, "×"))
    peak = max(row["peak_rss_mib"] for row in rows.values())
    figures.append(Figure("peak memory, geometric runs", peak, "MiB", 200, at_least=False))
    for plant, row in rows.items():
        # A whole run (build, simulate, metrics) scaled to a 60 s simulated run.
        build = row["run_wall_s"] - row["wall_s"]
        per_run = build + row["wall_s"] * CAMPAIGN_RUN_S / row["sim_s"]
        figures.append(
            Figure(f"campaign throughput, {plant} (60 s runs)", 3600.0 / per_run, "runs/h/core")
        )
    return figures


def rendered_frame_figures(frames: int) -> list[Figure]:
    """The rendered camera's render + detection per frame, in a Simulator (ms).

    With RenderEngineVtk (the default), and with RenderEngineGl too when an X
    display is set (``DISPLAY``; e.g. under ``xvfb-run``).
    """
    from mmvs_drake.benchmarks.vision_rendered import time_simulated
    from mmvs_drake.vision.camera import CameraParams

    renderers = ["RenderEngineVtk"] + (["RenderEngineGl"] if os.environ.get("DISPLAY") else [])
    figures = []
    for renderer in renderers:
        wall, _ = time_simulated(frames, CameraParams(noise_std_px=0.0), False, renderer)
        name = f"rendered camera, render + detection ({renderer})"
        figures.append(Figure(name, 1e3 * wall, "ms/frame", 13, at_least=False))
    return figures


def loop_python_figure(duration: float | None) -> Figure:
    """The loop's Python per camera frame, Experiment II on the reduced plant (ms)."""
    from mmvs_drake.benchmarks.loop_python import loop_python_per_frame_ms

    seconds = LOOP_PYTHON_RUN_S if duration is None else duration
    result = loop_python_per_frame_ms("experiment2", "reduced", duration_s=seconds)
    return Figure(
        "the loop's Python per camera frame", result["loop_ms_per_frame"], "ms", 0.3, False
    )


def main(argv: list[str] | None = None) -> int:
    """Command line: ``mmvs bench`` (or ``python -m mmvs_drake.benchmarks.targets``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="simulated s (default: 60)"
    )
    parser.add_argument("--frames", type=int, default=60, help="rendered frames to average")
    parser.add_argument(
        "--skip-rendered", action="store_true", help="leave out the two rendered-camera figures"
    )
    args = parser.parse_args(argv)
    for key, value in machine_info().items():
        print(f"  {key}: {value}")
    sys.stdout.flush()
    figures = experiment_figures(args.duration, rendered=not args.skip_rendered)
    if not args.skip_rendered:
        figures += rendered_frame_figures(args.frames)
    figures.append(loop_python_figure(args.duration))
    print("\n| figure | measured | target | met |\n|---|---|---|---|")
    for figure in figures:
        print(figure.row())
    return 0


if __name__ == "__main__":
    sys.exit(main())
