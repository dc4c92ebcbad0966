"""Speed and memory of Experiment II for each plant and camera.

``python -m mmvs_drake.benchmarks.experiments [--scenario NAME] [--duration S]
[--plants ...] [--cameras ...]``

Each combination runs in its own process (so that its peak memory is its
own): the diagram of Fig. 3 is built, then simulated for ``--duration``
seconds (default: the scenario's); the figure is simulated seconds per wall
second of the simulation alone (building, plotting and the replay are not
timed), plus the peak resident memory of the process and the wall time of one
whole run (building, simulating and the metrics: what a campaign's worker
spends per run).

Targets on the 2-core reference machine (docs/performance.md): reduced + geometric
≥ 100×, multibody + geometric ≥ 30×, rendered ≥ 3× real time.
"""

import argparse
import json
import resource
import subprocess
import sys
import time

from mmvs_drake.benchmarks.plants import machine_info

TARGETS = {("multibody", "geometric"): 30.0, ("reduced", "geometric"): 100.0}
RENDERED_TARGET = 3.0


def peak_rss_mib() -> float:
    """Peak resident memory of this process (MiB).

    ``VmHWM`` of /proc/self/status, which starts afresh at exec; ``ru_maxrss``
    (the fallback off Linux) keeps the parent's peak at fork time.
    """
    try:
        with open("/proc/self/status", encoding="utf-8") as stream:
            for line in stream:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_one(
    scenario: str, plant: str, camera: str, duration: float | None, overrides: list[str] = ()
) -> dict:
    """Runs one combination in this process; returns its figures.

    ``overrides`` are more ``--set`` entries (``camera.config.renderer_class=RenderEngineGl``).
    """
    from mmvs_drake.experiments.diagram import build_diagram
    from mmvs_drake.experiments.metrics import compute_metrics
    from mmvs_drake.experiments.run import simulate
    from mmvs_drake.scenarios.scenario import load_scenario

    start = time.perf_counter()
    s = load_scenario(scenario, [f"robot.plant={plant}", f"camera.model={camera}", *overrides])
    experiment = build_diagram(s)
    sim_time = s.duration_s if duration is None else duration
    sim = simulate(experiment, sim_time)
    signals, wall = sim.signals, sim.wall_time_s
    metrics = compute_metrics(signals, s.robot_model())
    run_wall = time.perf_counter() - start
    return {
        "plant": plant,
        "camera": camera,
        "sim_s": sim_time,
        "wall_s": wall,
        "realtime_factor": sim_time / wall,
        "run_wall_s": run_wall,
        "peak_rss_mib": peak_rss_mib(),
        "final_max_abs_feature_error_px": metrics["final_max_abs_feature_error_px"],
    }


def measure_in_process(
    scenario: str, plant: str, camera: str, duration: float | None, overrides: list[str] = ()
) -> dict:
    """:func:`measure_one` in a fresh Python process, so that its peak memory is its own."""
    cmd = [sys.executable, "-m", "mmvs_drake.benchmarks.experiments", "--scenario", scenario]
    cmd += ["--one", plant, camera]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    for override in overrides:
        cmd += ["--set", override]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"benchmark run {plant}/{camera} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="experiment2")
    parser.add_argument("--duration", type=float, default=None, metavar="S")
    parser.add_argument("--plants", nargs="+", default=["multibody", "reduced"])
    parser.add_argument("--cameras", nargs="+", default=["geometric", "rendered"])
    parser.add_argument("--one", nargs=2, metavar=("PLANT", "CAMERA"), help=argparse.SUPPRESS)
    parser.add_argument("--set", action="append", default=[], help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(measure_one(args.scenario, *args.one, args.duration, args.set)))
        return 0

    info = machine_info()
    print(f"{args.scenario}: simulated seconds per wall second, one process per row")
    for key, value in info.items():
        print(f"  {key}: {value}")
    header = f"{'plant':10s} {'camera':10s} {'sim s':>6s} {'wall s':>7s} {'sim/wall':>9s}"
    print(f"{header} {'peak MiB':>9s} {'target':>7s} {'met':>4s} {'final err px':>13s}")
    for camera in args.cameras:
        for plant in args.plants:
            row = measure_in_process(args.scenario, plant, camera, args.duration)
            target = RENDERED_TARGET if camera == "rendered" else TARGETS[(plant, camera)]
            met = "yes" if row["realtime_factor"] >= target else "no"
            print(
                f"{plant:10s} {camera:10s} {row['sim_s']:6.1f} {row['wall_s']:7.2f} "
                f"{row['realtime_factor']:8.1f}x {row['peak_rss_mib']:9.0f} {target:6.0f}x "
                f"{met:>4s} {row['final_max_abs_feature_error_px']:13.2f}"
            )
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
