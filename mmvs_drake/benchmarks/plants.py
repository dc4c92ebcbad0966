"""Speed of the robot plants: simulated seconds per wall second of a 40 s drive.

``python -m mmvs_drake.benchmarks.plants [--duration S] [--repeats R] [--plants NAME ...]``

Each plant ("multibody", "reduced") drives the path
of :func:`mmvs_drake.robot.drive.drive_profile` (straight runs, turns, arm motion) for
``--duration`` simulated seconds from a v_ref trajectory source, with q and v
logged at 30 Hz as in the experiments. The figure is the best of R repeats
(the machine is shared), as simulated seconds per wall second (the realtime
factor) and per CPU second of this process; building the diagram is not
timed. The machine (CPUs, CPU model, load average) and the drake version are
printed with the figures.

Targets on the 2-core reference machine: reduced ≥ 50×, multibody ≥ 10×.
"""

import argparse
import os
import platform
from importlib.metadata import PackageNotFoundError, version

from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot
from mmvs_drake.robot.drive import run_drive
from mmvs_drake.robot.plants import PLANT_NAMES

#: Realtime factors the plants must reach on the reference machine.
TARGETS = {"multibody": 10.0, "reduced": 50.0}
LOG_PERIOD_S = 1.0 / 30.0


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as stream:
            for line in stream:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _drake_version() -> str:
    try:
        return version("drake")
    except PackageNotFoundError:
        import pydrake

        return getattr(pydrake, "__version__", "unknown")


def machine_info() -> dict[str, str]:
    """CPUs (``nproc``: usable by this process), CPU model, load, Python and drake versions."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 0
    try:
        load = "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = "unknown"
    return {
        "nproc": str(usable),
        "cpu": _cpu_model(),
        "load average (1, 5, 15 min)": load,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "drake": _drake_version(),
    }


def measure(plant: str, duration_s: float, repeats: int) -> dict[str, float]:
    """Best realtime factors (per wall second and per CPU second) of ``repeats`` drives."""
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        result = run_drive(load_robot(DEFAULT_ROBOT), plant, duration_s, log_period_s=LOG_PERIOD_S)
        best_wall = min(best_wall, result["wall_s"])
        best_cpu = min(best_cpu, result["cpu_s"])
    return {
        "wall_s": best_wall,
        "cpu_s": best_cpu,
        "rtf_wall": duration_s / best_wall,
        "rtf_cpu": duration_s / best_cpu,
    }


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python -m mmvs_drake.benchmarks.plants``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=3, help="runs per plant; the best counts")
    parser.add_argument("--plants", nargs="+", choices=PLANT_NAMES, default=list(PLANT_NAMES))
    args = parser.parse_args(argv)

    print("mmvs_drake benchmark: robot plants, a drive with turns and arm motion")
    for key, value in machine_info().items():
        print(f"  {key}: {value}")
    print(
        f"  drive: {args.duration:.0f} s simulated, q and v logged at 30 Hz, "
        f"best of {args.repeats}"
    )
    print(
        "  realtime factor: simulated s per wall s of the plant alone (build not timed); "
        "per CPU s: per CPU s of this process"
    )
    print(f"{'plant':<11}{'wall s':>9}{'realtime factor':>17}{'per CPU s':>11}{'target':>9}  met")
    for plant in args.plants:
        m = measure(plant, args.duration, args.repeats)
        target = TARGETS[plant]
        met = "yes" if m["rtf_wall"] >= target else "no"
        print(
            f"{plant:<11}{m['wall_s']:>9.2f}{m['rtf_wall']:>16.1f}x{m['rtf_cpu']:>10.1f}x"
            f"{target:>8.0f}x  {met}"
        )


if __name__ == "__main__":
    main()
