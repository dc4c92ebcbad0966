"""``mmvs bench [NAME [OPTIONS ...]]`` (``make bench``): the benchmarks of the toolkit.

Without a name it runs ``targets``: every speed and memory figure that has a
target, printed as a table beside it (:mod:`mmvs_drake.benchmarks.targets`).
With a name it runs that benchmark alone, passing it the options after the
name (``mmvs bench plants --duration 20``; ``mmvs bench plants --help`` lists
them); ``mmvs bench all`` runs every benchmark in turn with its defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Sequence

from mmvs_drake.benchmarks import (
    experiments,
    flips,
    floor,
    loop_python,
    noise,
    plants,
    targets,
    vision_geometric,
    vision_rendered,
)
from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot
from mmvs_drake.robot.drive import run_drive, summarize
from mmvs_drake.robot.plants import PLANT_NAMES


def _plants_and_tracking(argv: Sequence[str]) -> None:
    """The plants' speed (``benchmarks.plants``), then each plant's tracking on the same drive."""
    plants.main(list(argv))
    # The options of benchmarks.plants that the tracking report shares (same defaults).
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--plants", nargs="+", default=list(PLANT_NAMES))
    args, _ = parser.parse_known_args(list(argv))
    for plant in args.plants:
        # Logged every millisecond for the errors' maxima: slower than the table's runs.
        print(f"\ntracking of the {plant} robot on the {args.duration:g} s drive (v_ref → v):")
        print(summarize(run_drive(load_robot(DEFAULT_ROBOT), plant, args.duration)))


@contextlib.contextmanager
def _program_name(name: str):
    """Set ``sys.argv[0]``, so a benchmark's argparse usage line names the ``mmvs`` command."""
    saved = sys.argv[0] if sys.argv else ""
    if sys.argv:
        sys.argv[0] = name
    try:
        yield
    finally:
        if sys.argv:
            sys.argv[0] = saved


#: The benchmarks by name: (title, function of the options after the name).
BENCHMARKS: dict[str, tuple[str, Callable[[Sequence[str]], object]]] = {
    "targets": ("the figures and their targets", lambda argv: targets.main(list(argv))),
    "plants": ("robot plants: speed and tracking on the drive", _plants_and_tracking),
    "vision_geometric": ("geometric camera", lambda argv: vision_geometric.main(list(argv))),
    "vision_rendered": ("rendered camera", lambda argv: vision_rendered.main(list(argv))),
    "experiments": ("Experiment II", lambda argv: experiments.main(list(argv))),
    "loop_python": ("the loop's Python per frame", lambda argv: loop_python.main(list(argv))),
    "flips": ("pose flips of a tag per minute", lambda argv: flips.main(list(argv))),
    "floor": (
        "Experiment II with every Python update skipped",
        lambda argv: floor.main(list(argv)),
    ),
    "noise": ("true error against chatter at each noise", lambda argv: noise.main(list(argv))),
}


def run_benchmarks(name: str | None = None, argv: Sequence[str] = ()) -> int:
    """Run the benchmark ``name`` (default ``targets``) with the options ``argv``.

    ``name = "all"`` runs every benchmark in turn with its defaults.
    """
    if name == "all":
        if argv:
            raise ValueError(f"options {list(argv)} need a benchmark name before them")
        names = list(BENCHMARKS)
    elif name is None:
        names = ["targets"]
    elif name in BENCHMARKS:
        names = [name]
    else:
        raise ValueError(f"unknown benchmark {name!r}; choose from {', '.join(BENCHMARKS)}")
    for key in names:
        title, function = BENCHMARKS[key]
        print(f"\n=== {title} ===")
        sys.stdout.flush()
        with _program_name(f"mmvs bench {key}"):
            function(argv)
    return 0
