"""The floor under the loop's speed: Experiment II with every Python update skipped.

``python -m mmvs_drake.benchmarks.floor [--scenario NAME] [--plants ...] [--duration S]``

While the diagram is built, every discrete or unrestricted update event that a
``LeafSystem`` written in Python declares (the camera, the α-β estimator, the
range sensor, the obstacle avoidance, the kinematic controller, the adaptive
compensator, the multibody drive's monitor) is declared with a callback that
does nothing instead (``EventStatus.DidNothing()``). The events, their times
and the Simulator's call into Python stay; the blocks' work, and the port
evaluations it makes, go. The robot then stands still (v_ref stays 0), while
the plant is integrated, the target moves and every logged signal is still
evaluated and logged at each frame.

What is left is the cost of the diagram's structure: the Simulator's steps
(one per event time), the plant's integration or time steps, the dependency
tracking, the dispatch of each event into Python, and the output ports the
loggers and holds pull (the target's motion, the camera pose, the
reconstruction: blocks' output calculations, which do run). No speed-up of the
blocks' update callbacks can make a run faster than this, so it bounds what the
speed targets can reach with this event structure (``docs/performance.md``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

from pydrake.systems.framework import EventStatus

from mmvs_drake.benchmarks.declarers import patched_declarers

#: The declarers of the update events that are replaced by a callback that does nothing.
_UPDATE_DECLARERS = (
    "DeclarePeriodicDiscreteUpdateEvent",
    "DeclareInitializationDiscreteUpdateEvent",
    "DeclarePeriodicUnrestrictedUpdateEvent",
    "DeclareInitializationUnrestrictedUpdateEvent",
)


def _does_nothing(*args) -> EventStatus:
    return EventStatus.DidNothing()


def skipped_updates() -> contextlib.AbstractContextManager:
    """While open, every update event a Python ``LeafSystem`` declares does nothing."""
    return patched_declarers(_UPDATE_DECLARERS, lambda system, callback: _does_nothing)


def floor_realtime_factor(
    scenario: str = "experiment2",
    plant: str = "reduced",
    duration_s: float | None = None,
    skip: bool = True,
) -> dict:
    """Simulated s per wall s of ``scenario`` (geometric camera), its updates skipped.

    ``skip=False`` measures the same run with the blocks at work, for comparison.
    Returns the realtime factor, the wall s and the Simulator's step count.
    """
    from mmvs_drake.experiments.diagram import build_diagram
    from mmvs_drake.experiments.run import simulate
    from mmvs_drake.scenarios.scenario import load_scenario

    s = load_scenario(scenario, [f"robot.plant={plant}", "camera.model=geometric"])
    with skipped_updates() if skip else contextlib.nullcontext():
        experiment = build_diagram(s)
    duration = s.duration_s if duration_s is None else duration_s
    sim = simulate(experiment, duration)
    return {
        "plant": plant,
        "updates": "skipped" if skip else "run",
        "sim_s": duration,
        "wall_s": sim.wall_time_s,
        "realtime_factor": duration / sim.wall_time_s,
        "steps": sim.simulator.get_num_steps_taken(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="experiment2")
    parser.add_argument("--plants", nargs="+", default=["reduced", "multibody"])
    parser.add_argument("--duration", type=float, default=None, metavar="S")
    args = parser.parse_args(argv)
    for plant in args.plants:
        for skip in (False, True):
            row = floor_realtime_factor(args.scenario, plant, args.duration, skip)
            print(json.dumps(row))
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
