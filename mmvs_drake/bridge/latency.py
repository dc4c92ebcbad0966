"""The link's delays and watchdog events, from what the station saw: plain functions.

All wall times are one clock's (the station's ``time.monotonic()``):

- a command's *age on arrival*: its arrival minus the wall time at which the station's
  simulated clock showed the command's stamp (the control node stamps a command with the
  clock time it computed it at): the link both ways and the control node's work;
- the *camera-to-command delay* of a frame: from the station publishing its features (or
  image) to its receiving the first command computed from them, i.e. stamped after the
  frame's command stage (``LoopTiming.offset_s("kinematic_controller")``, when a command
  that uses this frame's features updates). In one process that delay is the loop's own
  staging, simulated time; across processes the link adds the age on arrival to it.
"""

from __future__ import annotations

import numpy as np


def wall_at(sim_ns: np.ndarray, clock_ns: np.ndarray, clock_wall_s: np.ndarray) -> np.ndarray:
    """The wall time (s) at which the station's clock showed each of ``sim_ns``, by
    linear interpolation between its clock publications (``clock_ns``, ``clock_wall_s``)."""
    return np.interp(np.asarray(sim_ns, dtype=float), clock_ns.astype(float), clock_wall_s)


def command_ages_s(
    stamps_ns: np.ndarray, arrivals_s: np.ndarray, clock_ns: np.ndarray, clock_wall_s: np.ndarray
) -> np.ndarray:
    """Each command's age on arrival (s) (see the module docstring)."""
    return np.asarray(arrivals_s) - wall_at(stamps_ns, clock_ns, clock_wall_s)


def camera_to_command_s(
    frames_ns: np.ndarray,
    frames_wall_s: np.ndarray,
    stamps_ns: np.ndarray,
    arrivals_s: np.ndarray,
    stage_ns: int,
    within_s: float = 1.0,
) -> np.ndarray:
    """For each frame (captured at ``frames_ns``, published at ``frames_wall_s``), the wall
    time until the first arrival of a command stamped later than ``frame + stage_ns``;
    frames no command answered within ``within_s`` (no controller then) are left out."""
    stamps, arrivals = np.asarray(stamps_ns), np.asarray(arrivals_s)
    order = np.argsort(stamps, kind="stable")
    stamps, arrivals = stamps[order], arrivals[order]
    # The first arrival among the commands stamped after each time: a suffix minimum.
    first_after = np.minimum.accumulate(arrivals[::-1])[::-1]
    delays = []
    for captured, published in zip(frames_ns, frames_wall_s, strict=True):
        i = int(np.searchsorted(stamps, captured + stage_ns, side="right"))
        if i < stamps.size and first_after[i] - published <= within_s:
            delays.append(first_after[i] - published)
    return np.array(delays)


def summary_ms(values_s: np.ndarray) -> dict:
    """Median, p99 and max (ms) and the count of a sample of delays (s)."""
    values = np.asarray(values_s, dtype=float)
    if values.size == 0:
        return {"median_ms": None, "p99_ms": None, "max_ms": None, "count": 0}
    return {
        "median_ms": float(np.median(values) * 1e3),
        "p99_ms": float(np.percentile(values, 99) * 1e3),
        "max_ms": float(np.max(values) * 1e3),
        "count": int(values.size),
    }


def stop_time_s(t_s: np.ndarray, speed: np.ndarray, after_s: float, tolerance: float) -> float:
    """The first time at or after ``after_s`` at which ``speed`` (max |v| over the
    channels) is below ``tolerance`` (NaN: never)."""
    t, speed = np.asarray(t_s), np.asarray(speed)
    stopped = np.nonzero((t >= after_s) & (speed < tolerance))[0]
    return float(t[stopped[0]]) if stopped.size else float("nan")
