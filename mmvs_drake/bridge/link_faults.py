"""The link's fault cases, each a run of the station and a controller as two processes.

========== ========================================================================
case       what happens to the link
========== ========================================================================
nominal    nothing
delay      every message, both ways, is held ``delay_s`` (``--link-delay``)
drop       every message, both ways, is lost with probability ``drop`` (``--link-drop``)
killed     the controller process is killed (SIGKILL) ``kill_s`` into the run
restarted  killed so, and a new one started ``restart_s`` later
========== ========================================================================

:func:`run_case` runs one (``python -m mmvs_drake.bridge station|control``, on
127.0.0.1) and returns its outcome from the station's files: the metrics of
``metrics.json``, the delays and watchdog events of ``link.json``, and whether it ended
safe (:func:`judge`: no collision, within the limits, at rest when killed; tracking
within the paper's bound is reported beside it). ``python -m mmvs_drake.bridge.link_faults``
prints the table of every case (docs/bridge.md).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

#: Each case: the control node's extra arguments, and when it is killed and restarted
#: (wall s after it started following the station's clock).
CASES = {
    "nominal": {},
    "delay": {"control": ["--link-delay", "0.02"]},
    "drop": {"control": ["--link-drop", "0.1"]},
    "killed": {"kill_s": 10.0},
    "restarted": {"kill_s": 10.0, "restart_s": 1.0},
}
#: The paper's bound of Experiment II (final max |ξ̃|, px).
BOUND_PX = 4.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class _Process:
    args: list[str]
    log: Path
    process: subprocess.Popen = field(init=False)

    def __post_init__(self) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "mmvs_drake.bridge", *self.args],
            stdout=self.log.open("w"),
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )

    def wait_for(self, words: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while words not in self.log.read_text():
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"no {words!r} from {' '.join(self.args)}: see {self.log}")
            time.sleep(0.05)

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout=30)


def run_case(
    name: str, scenario: list[str], folder: Path, realtime_factor: float = 1.0,
    timeout_s: float = 900.0,
) -> dict:  # fmt: skip
    """Runs the case ``name`` of :data:`CASES` on ``scenario`` (``mmvs run``'s scenario
    arguments) in ``folder``; returns its outcome (see the module docstring)."""
    case = CASES[name]
    folder.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    station_args = ["station", *scenario, "--listen", endpoint, "--out", str(folder / "station")]
    station_args += ["--realtime-factor", repr(realtime_factor)]
    control_args = ["control", *scenario, "--connect", endpoint, *case.get("control", [])]
    control_args += ["--silence", "5"]
    processes = [_Process(station_args, folder / "station.log")]
    try:
        processes.append(_Process(control_args, folder / "control.log"))
        processes[-1].wait_for("following the station's clock", 300)
        if "kill_s" in case:
            time.sleep(case["kill_s"] / realtime_factor)
            processes[-1].kill()
        if "restart_s" in case:
            time.sleep(case["restart_s"] / realtime_factor)
            processes.append(_Process(control_args, folder / "control_restarted.log"))
        if processes[0].process.wait(timeout=timeout_s) != 0:
            raise RuntimeError(f"the station failed: see {folder / 'station.log'}")
    finally:
        for process in processes:
            process.kill()
    return outcome(name, folder / "station")


def outcome(name: str, station_out: Path) -> dict:
    """A case's figures from the station's files, and :func:`judge`'s verdict."""
    metrics = json.loads((station_out / "metrics.json").read_text())
    link = json.loads((station_out / "link.json").read_text())
    result = {
        "case": name,
        "final_max_abs_feature_error_px": metrics["final_max_abs_feature_error_px"],
        "min_obstacle_clearance_m": metrics["min_obstacle_clearance_m"],
        "within_velocity_limits": metrics["within_velocity_limits"],
        "realtime_factor": metrics["realtime_factor"],
        "camera_to_command_ms": link["camera_to_command"],
        "command_age_ms": link["command_age_on_arrival"],
        "commands_received": link["commands_received"],
        "watchdog": link["watchdog"],
    }
    result["safe"], result["verdict"] = judge(name, result)
    return result


def judge(name: str, result: dict) -> tuple[bool, str]:
    """Whether a case ended safe: no collision and within the velocity limits, and a
    killed controller's robot at rest; the verdict says too whether it kept tracking
    within the paper's bound (:data:`BOUND_PX`)."""
    clearance = result["min_obstacle_clearance_m"]
    if clearance is None or clearance <= 0 or not result["within_velocity_limits"]:
        return False, "collision or beyond the velocity limits"
    if name == "killed":
        events = result["watchdog"]
        if not events or events[-1]["at_rest_s"] is None:
            return False, "not at rest after the kill"
        stop = events[-1]["at_rest_s"] - events[-1]["last_command_s"]
        return True, f"at rest {stop:.3f} s after the last command"
    error = result["final_max_abs_feature_error_px"]
    within = error is not None and error <= BOUND_PX
    shown = "unseen" if error is None else f"{error:.2f} px"
    return True, f"final max |ξ̃| {shown} ({'within' if within else 'beyond'} {BOUND_PX:g} px)"


def main(argv: list[str] | None = None) -> int:
    """Runs the cases and prints their table (the figures of docs/bridge.md)."""
    parser = argparse.ArgumentParser(prog="python -m mmvs_drake.bridge.link_faults")
    parser.add_argument("--only", action="append", choices=list(CASES), help="a case (repeat)")
    parser.add_argument("--out", default="results/link_faults", help="the cases' folders")
    parser.add_argument("--realtime-factor", type=float, default=1.0)
    args, scenario = parser.parse_known_args(argv)  # the rest: mmvs run's scenario arguments
    scenario = scenario or ["experiment2"]
    rows = []
    for name in args.only or list(CASES):
        result = run_case(name, scenario, Path(args.out) / name, args.realtime_factor)
        rows.append(result)
        age, cmd = result["command_age_ms"], result["camera_to_command_ms"]
        print(
            f"{name:10s} safe={result['safe']!s:5s} {result['verdict']}; clearance "
            f"{result['min_obstacle_clearance_m']:.3f} m; camera-to-command median "
            f"{cmd['median_ms']:.1f} ms p99 {cmd['p99_ms']:.1f} ms; command age median "
            f"{age['median_ms']:.1f} ms p99 {age['p99_ms']:.1f} ms; watchdog "
            f"{len(result['watchdog'])}",
            flush=True,
        )
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "cases.json").write_text(json.dumps(rows, indent=2) + "\n")
    return 0 if all(row["safe"] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
