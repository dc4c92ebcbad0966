"""The loop's own Python per camera frame: the controller's blocks, timed one by one.

``python -m mmvs_drake.benchmarks.loop_python [--scenario NAME] [--plant P] [--duration S]``

Every Python callback that a ``LeafSystem`` of the experiment declares
(output ports, discrete-update and publish events) is wrapped, while the
diagram is built, in a timer that keeps each system's *exclusive* time: a
callback that evaluates a port of another Python system (the kinematic
controller reading the plant's ``q``) is charged without the time of that
other system's callback. The loop's Python is the exclusive time of the
controller's blocks (:data:`LOOP_BLOCKS`: the reconstruction, the α-β
estimator, the obstacle avoidance, the kinematic controller and the adaptive
compensator with its updates), divided by the number of camera frames; the
plant, the camera, the range sensor and the target are reported apart
(``other_python_ms_per_frame``), Drake's C++ not at all.

The clock is the thread's CPU time (``time.thread_time``) by default, so that
on a shared machine the time the process waits for a core is not counted;
``--clock wall`` uses ``time.perf_counter``. The timer's own cost (two clock
readings and a closure per callback, under a microsecond) falls partly inside
the figure. Overrides of ``LeafSystem`` virtuals (``DoCalcTimeDerivatives``) are not
declared callbacks and are not timed: no loop block has one.

Target (docs/performance.md): the loop's Python ≤ 0.3 ms per camera frame.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections import defaultdict
from collections.abc import Callable

from pydrake.systems.framework import LeafSystem

from mmvs_drake.benchmarks.declarers import patched_declarers

#: The blocks of the paper's controller whose Python is the loop's (by system name).
LOOP_BLOCKS = (
    "target_reconstructor",
    "alpha_beta_estimator",
    "obstacle_avoidance",
    "kinematic_controller",
    "adaptive_compensator",
)

#: The target (ms of the loop's Python per camera frame; docs/performance.md).
TARGET_MS_PER_FRAME = 0.3

#: The clocks the timer can read: the thread's CPU time, or wall time.
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}

#: The ``LeafSystem`` methods whose callable arguments are the system's callbacks.
_DECLARERS = (
    "DeclareVectorOutputPort",
    "DeclareAbstractOutputPort",
    "DeclarePeriodicDiscreteUpdateEvent",
    "DeclareInitializationDiscreteUpdateEvent",
    "DeclarePeriodicUnrestrictedUpdateEvent",
    "DeclareInitializationUnrestrictedUpdateEvent",
    "DeclarePeriodicPublishEvent",
    "DeclareInitializationPublishEvent",
    "DeclarePerStepPublishEvent",
    "DeclareForcedPublishEvent",
)


class CallbackTimer:
    """Exclusive wall time (s) and call counts of wrapped callbacks, per system."""

    def __init__(self, clock: Callable[[], float] = time.thread_time) -> None:
        self._clock = clock
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._nested: list[float] = []  # time of the wrapped callbacks inside each open one
        self._systems: list[LeafSystem] = []
        self._names: dict[int, str] = {}

    def wrap(self, system: LeafSystem, callback: Callable) -> Callable:
        """``callback`` timed and charged to ``system`` (named at its first call)."""
        self._systems.append(system)
        key = id(system)
        clock, nested, seconds, calls, names = (
            self._clock, self._nested, self.seconds, self.calls, self._names
        )  # fmt: skip

        def timed(*args):
            nested.append(0.0)
            start = clock()
            try:
                return callback(*args)
            finally:
                elapsed = clock() - start
                inner = nested.pop()
                name = names.get(key) or names.setdefault(key, system.get_name())
                seconds[name] += elapsed - inner
                calls[name] += 1
                if nested:
                    nested[-1] += elapsed

        return timed

    def reset(self) -> None:
        """Forget the times and counts so far (e.g. those of building and initializing)."""
        self.seconds.clear()
        self.calls.clear()


def timed_callbacks(timer: CallbackTimer) -> contextlib.AbstractContextManager:
    """While open, every ``LeafSystem`` built declares its callbacks wrapped by ``timer``."""
    return patched_declarers(_DECLARERS, timer.wrap)


def loop_python_per_frame_ms(
    scenario: str = "experiment2",
    plant: str = "reduced",
    duration_s: float = 20.0,
    camera: str = "geometric",
    clock: str = "cpu",
) -> dict:
    """The loop's Python per camera frame (ms) of a run of ``scenario``, and its parts.

    Parameters
    ----------
    scenario : a scenario name or YAML path.
    plant, camera : the robot plant and the camera (``robot.plant``, ``camera.model``).
    duration_s : simulated time (s).
    clock : ``"cpu"`` (the thread's CPU time) or ``"wall"``.

    Returns
    -------
    dict with ``loop_ms_per_frame`` (the sum over :data:`LOOP_BLOCKS`),
    ``blocks`` (ms per frame of each loop block), ``calls_per_frame`` (each
    loop block's callbacks per frame), ``other_python_ms_per_frame`` (every
    other Python system by name: plant, camera, range sensor, target), the
    number of ``frames``, ``wall_s`` of the simulation and its
    ``realtime_factor``.
    """
    from mmvs_drake.experiments.diagram import build_diagram
    from mmvs_drake.experiments.run import simulate
    from mmvs_drake.scenarios.scenario import load_scenario, loop_timing

    s = load_scenario(scenario, [f"robot.plant={plant}", f"camera.model={camera}"])
    if clock not in CLOCKS:
        raise ValueError(f"clock must be one of {list(CLOCKS)}, got {clock!r}")
    timer = CallbackTimer(CLOCKS[clock])
    with timed_callbacks(timer):
        experiment = build_diagram(s)
    timer.reset()
    sim = simulate(experiment, duration_s)
    frames = max(1, round(duration_s * loop_timing(s).rate_hz))
    per_frame = {name: 1e3 * t / frames for name, t in timer.seconds.items()}
    blocks = {name: per_frame.get(name, 0.0) for name in LOOP_BLOCKS}
    return {
        "scenario": s.name,
        "plant": plant,
        "camera": camera,
        "duration_s": duration_s,
        "clock": clock,
        "frames": frames,
        "loop_ms_per_frame": sum(blocks.values()),
        "blocks": blocks,
        "calls_per_frame": {name: timer.calls.get(name, 0) / frames for name in LOOP_BLOCKS},
        "other_python_ms_per_frame": {
            name: ms for name, ms in sorted(per_frame.items()) if name not in LOOP_BLOCKS
        },
        "wall_s": sim.wall_time_s,
        "realtime_factor": duration_s / sim.wall_time_s,
    }


def format_report(result: dict) -> str:
    """The figures of :func:`loop_python_per_frame_ms` as a small table."""
    met = "yes" if result["loop_ms_per_frame"] <= TARGET_MS_PER_FRAME else "no"
    lines = [
        f"{result['scenario']}, {result['plant']} plant, {result['camera']} camera, "
        f"{result['duration_s']:g} s ({result['frames']} frames, {result['clock']} time), "
        f"{result['realtime_factor']:.1f}x real time",
        f"{'block':26s} {'ms/frame':>9s} {'calls/frame':>12s}",
    ]
    for name, ms in result["blocks"].items():
        lines.append(f"{name:26s} {ms:9.4f} {result['calls_per_frame'][name]:12.2f}")
    lines.append(
        f"{'loop total':26s} {result['loop_ms_per_frame']:9.4f}   "
        f"target <= {TARGET_MS_PER_FRAME} ms  met: {met}"
    )
    lines.append("other Python (not the loop's):")
    for name, ms in result["other_python_ms_per_frame"].items():
        lines.append(f"  {name:24s} {ms:9.4f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="experiment2")
    parser.add_argument("--plant", default="reduced")
    parser.add_argument("--camera", default="geometric")
    parser.add_argument("--duration", type=float, default=20.0, metavar="S")
    parser.add_argument("--clock", choices=list(CLOCKS), default="cpu")
    args = parser.parse_args(argv)
    result = loop_python_per_frame_ms(
        args.scenario, args.plant, args.duration, args.camera, args.clock
    )
    print(format_report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
