"""Running a scenario: simulate the diagram of Fig. 3 and save what it logged.

:func:`simulate` runs a built :class:`~mmvs_drake.experiments.diagram.ExperimentDiagram`
and returns its signals (a dict of arrays sampled at the control rate);
:func:`run_scenario` adds the files of a run: ``signals.npz``,
``metrics.json``, the paper's figures (PNG) and ``replay.html``.

Signals (N samples at the control rate; W is the world frame):

================== ======= ===================================================
name               shape   meaning
================== ======= ===================================================
t                  N       time (s)
xi                 N×3     ξ = [u1, v1, v2] (px) the controller used
xi_d               3       desired features (px)
xi_valid           N       1 when both markers were seen
features           N×4     [u1, v1, u2, v2] (px) from the camera
v_c, v_ref, v      N×5     kinematic command, servo reference, measured velocity
q                  N×6     [x, y, ψ, θ1, θ2, θ3] as the controller got them (odometry)
q_true, v_true     N×6, N×5 the plant's own q and v (equal to q, v without odometry faults)
chi_hat            N×l     parameter estimate χ̂
chi_true           6       the plant's reference χ (identified or exact)
target_p           N×3     true target point (midpoint of the markers) in W (m)
target_p_hat       N×3     its α-β estimate (m)
target_v           N×3     true target velocity in W (m/s)
target_v_hat       N×3     its α-β estimate (m/s)
p_WM               N×6     true marker positions in W (m)
target_positions   N×4     the target's [x, y, ψ, mast_height] (for the replay)
obstacle_clearance N       platform footprint to obstacle surface (m); NaN without
obstacle           4       [x, y, radius, height] of the obstacle (NaN without)
arm_manipulability N       the arm's w (eq. 10)
visual_manipulability N    w of the normalized visual Jacobian J/f
laser_distance     N       the range sensor's d (m)
================== ======= ===================================================
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context
from tqdm import tqdm

from mmvs_drake.experiments.diagram import ExperimentDiagram, build_diagram
from mmvs_drake.experiments.metrics import METRIC_SIGNALS, compute_metrics, footprint_clearance
from mmvs_drake.scenarios.scenario import Scenario, reference_chi, scenario_yaml


@dataclass
class Simulation:
    """A finished simulation of an experiment: its signals and what produced them."""

    signals: dict[str, np.ndarray]
    wall_time_s: float
    simulator: Simulator
    context: Context


def simulate(
    experiment: ExperimentDiagram, duration_s: float | None = None, progress: bool = False
) -> Simulation:
    """Simulates ``experiment`` from its initial conditions with the scenario's
    ``simulator_config`` (``ApplySimulatorConfig``)."""
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    simulator = Simulator(experiment.diagram)
    ApplySimulatorConfig(s.simulator_config, simulator)
    if s.robot_faults.payload is not None:
        # A payload changes a mass parameter of the plant: the station applies it after
        # each step from its time on (no system can change the plant's parameters).
        simulator.set_monitor(experiment.station.fault_monitor)
    context = simulator.get_mutable_context()
    experiment.set_initial_conditions(context)
    simulator.Initialize()
    # The diagram's objects live as long as the run: the garbage collector's
    # generation-2 passes over them cost about 12 % of a geometric run's time
    # (Experiment II, reduced plant), so they are frozen out of its view. No
    # gc.collect() first: it took 0.1 s per run in a campaign's worker (85,000
    # objects), and garbage frozen with the rest is collected after the unfreeze.
    gc.freeze()
    try:
        wall = _advance(simulator, duration, progress)
    finally:
        gc.unfreeze()
    return Simulation(collect_signals(experiment, context), wall, simulator, context)


def _advance(simulator: Simulator, duration: float, progress: bool) -> float:
    """``simulator.AdvanceTo(duration)`` in 50 slices (a progress bar); returns the wall s."""
    start = time.perf_counter()
    step = max(duration / 50.0, 0.5)
    t = 0.0
    with tqdm(
        total=duration,
        unit="sim s",
        disable=None if progress else True,
        bar_format=_BAR,
        file=sys.stderr,
    ) as bar:
        while t < duration - 1e-9:
            t = min(t + step, duration)
            simulator.AdvanceTo(t)
            bar.update(t - bar.n)
    return time.perf_counter() - start


#: Progress bar: simulated seconds, wall time and the realtime factor.
_BAR = "  {l_bar}{bar:30}| {n:.1f}/{total:.1f} s sim  {elapsed} wall  ({rate_noinv_fmt})"


def collect_signals(experiment: ExperimentDiagram, root_context: Context) -> dict[str, np.ndarray]:
    """The loggers' data as the arrays described in the module docstring.

    Signals the scenario does not log are left out, with those derived from them.
    """
    s = experiment.scenario
    t, logs = experiment.signal_logs(root_context)
    n = len(t)
    signals = {"t": t, "xi_d": np.asarray(s.kinematic.xi_d, dtype=float)}
    signals["chi_true"] = reference_chi(s)
    obstacle = s.obstacle_scene
    signals["obstacle"] = (
        np.array([*obstacle.center_xy, obstacle.radius_m, obstacle.height_m])
        if obstacle.enabled
        else np.full(4, np.nan)
    )
    if "valid" in logs:
        signals["xi_valid"] = np.all(logs["valid"] > 0.5, axis=1).astype(float)
    if "p_WM" in logs:
        signals["target_p"] = 0.5 * (logs["p_WM"][:, :3] + logs["p_WM"][:, 3:])
    q_true = logs.get("q_true", logs.get("q"))  # the plant's own q, not the odometry's
    if q_true is not None:
        signals["obstacle_clearance"] = (
            footprint_clearance(
                q_true, np.array(obstacle.center_xy), obstacle.radius_m, s.robot.name
            )
            if obstacle.enabled
            else np.full(n, np.nan)
        )
    for name, values in logs.items():  # a signal of one entry is saved as a 1-D array
        signals[name] = values[:, 0] if values.shape[1] == 1 else values
    return signals


@dataclass
class RunResult:
    """What :func:`run_scenario` produced."""

    signals: dict[str, np.ndarray]
    metrics: dict
    out_dir: Path | None
    experiment: ExperimentDiagram


def _json_safe(value):
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return _json_safe(value.item())
    return value


def run_scenario(
    scenario: Scenario,
    out_dir: Path | None = None,
    progress: bool = False,
    figures: bool = True,
    replay: bool = True,
    duration_s: float | None = None,
    video_fps: float | None = None,
) -> RunResult:
    """Builds, simulates and scores a scenario; writes its files to ``out_dir`` if given.

    ``out_dir`` is checked before simulating (:func:`check_out_dir`); the files
    are written into a staging folder next to it, ``metrics.json`` last, that
    replaces ``out_dir`` once complete (:func:`staged_out_dir`): an interrupted
    run leaves no folder that looks complete, a rerun never mixes old and new files.

    With ``video_fps`` (rendered camera only) what the robot saw is also saved,
    as ``camera.mp4`` when imageio-ffmpeg is installed, else ``camera.gif``.
    """
    if out_dir is not None:
        check_out_dir(out_dir)
    experiment = build_diagram(scenario, video_fps=video_fps)
    # Before the whole run, not after it.
    written = out_dir is not None
    check_logged_signals(experiment.signal_names, figures and written, replay and written)
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    sim = simulate(experiment, duration, progress=progress)
    signals, wall = sim.signals, sim.wall_time_s
    metrics = compute_metrics(signals, s.robot.name)
    metrics.update(
        {
            "sim_time_s": float(duration),
            "wall_time_s": float(wall),
            "realtime_factor": float(duration / max(wall, 1e-9)),
            "scenario": s.name,
            "robot": s.robot.name,
            "plant": s.robot.plant,
            "camera": s.camera_type,
            "controller": s.adaptive.mode,
            "kinematic_law": s.kinematic.law,
            "seed": s.seed,
            "chi_hat_initial": list(map(float, s.adaptive.chi_hat0)),
            "chi_reference": reference_chi(s).tolist(),
            "target_initial_pose": list(map(float, s.target.initial_pose)),
            "target_mast_height_m": float(s.target.mast_height_m),
        }
    )
    metrics = _json_safe(metrics)
    if out_dir is not None:
        with staged_out_dir(out_dir) as staging:
            _write_run_files(staging, scenario, experiment, sim, figures, replay, video_fps)
            # Written last: a folder with metrics.json is a complete run.
            (staging / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        out_dir = Path(out_dir)
    return RunResult(signals, metrics, out_dir, experiment)


def _write_run_files(
    out: Path,
    scenario: Scenario,
    experiment: ExperimentDiagram,
    sim: Simulation,
    figures: bool,
    replay: bool,
    video_fps: float | None,
) -> None:
    """The files of a run but ``metrics.json``, into the folder ``out``."""
    np.savez_compressed(out / "signals.npz", **sim.signals)
    (out / "scenario.yaml").write_text(scenario_yaml(scenario))
    if figures:
        from mmvs_drake.experiments.plots import save_all_figures

        resolved = experiment.scenario
        save_all_figures(sim.signals, out, resolved.robot.name, scenario=resolved.name)
    if replay:
        from mmvs_drake.experiments.replay import write_replay_html

        write_replay_html(sim.signals, experiment.scenario, out / "replay.html")
    if video_fps is not None:
        from mmvs_drake.vision.frame_recorder import save_video

        recorder = experiment.diagram.GetSubsystemByName("frame_recorder")
        frames = recorder.frames(recorder.GetMyContextFromRoot(sim.context))
        save_video(frames, out / "camera.mp4", video_fps)


#: The logged signals the paper's figures (``plots.py``) and the replay (``replay.py``) read.
FIGURE_SIGNALS = ("features", "p_WM", "q", "xi", "v", "v_c", "v_ref", "chi_hat", "target_v")
REPLAY_SIGNALS = ("q", "target_positions")


def check_logged_signals(logged: list[str], figures: bool, replay: bool) -> None:
    """Refuses, naming the field, a scenario's ``loggers`` that leaves out a signal
    the run's metrics (:data:`~mmvs_drake.experiments.metrics.METRIC_SIGNALS`; the
    clearance from ``q_true``, or ``q``), its figures or its replay read.

    Raises
    ------
    ValueError
        With the missing signals named.
    """
    needed = list(METRIC_SIGNALS)
    needed += list(FIGURE_SIGNALS) if figures else []
    needed += list(REPLAY_SIGNALS) if replay else []
    missing = list(dict.fromkeys(name for name in needed if name not in logged))
    if "q_true" not in logged and "q" not in logged and "q" not in missing:
        missing.append("q_true")
    if missing:
        raise ValueError(
            f"loggers: this run needs the signals {missing}, which the list leaves out: "
            "add them, or set loggers to null (every signal)"
        )


#: What a run writes; a folder holding only these (or nothing) may be replaced by a new run.
RUN_FILES = ("signals.npz", "metrics.json", "scenario.yaml", "replay.html", "camera.*", "fig*.png")


def _is_run_file(path: Path) -> bool:
    return path.is_file() and any(path.match(pattern) for pattern in RUN_FILES)


def check_out_dir(out_dir: str | Path) -> Path:
    """Makes sure a run can write ``out_dir``, without creating it: a folder that is
    empty or holds a previous run's files only, in a writable parent folder, or a
    missing folder whose nearest existing parent is a writable folder.

    Raises
    ------
    ValueError
        Naming ``out_dir`` and what is wrong with it (a file, not writable,
        a folder with other files).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    cwd, target = Path.cwd().resolve(), out.resolve()
    if cwd == target or target in cwd.parents:
        raise ValueError(
            f"--out {out}: is the current folder or holds it; a run needs a folder of its own"
        )
    if not out.exists():  # created when the run writes it (staged_out_dir)
        existing = next(p for p in target.parents if p.exists())
        if not existing.is_dir():
            raise ValueError(f"--out {out}: cannot create the folder ({existing} is a file)")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ValueError(f"--out {out}: cannot create the folder ({existing} is not writable)")
        return out
    parent = out.resolve().parent
    if not (os.access(out, os.W_OK | os.X_OK) and os.access(parent, os.W_OK | os.X_OK)):
        raise ValueError(f"--out {out}: the folder or its parent {parent} is not writable")
    others = sorted(p.name for p in out.iterdir() if not _is_run_file(p))
    if others:
        shown = ", ".join(others[:3]) + (", …" if len(others) > 3 else "")
        raise ValueError(
            f"--out {out}: the folder holds files that are not a run's ({shown}); "
            "a run replaces its folder, so choose an empty or new one"
        )
    return out


@contextlib.contextmanager
def staged_out_dir(out_dir: str | Path) -> Iterator[Path]:
    """A staging folder next to ``out_dir`` (``.NAME.partial-…``) that replaces
    ``out_dir`` when the ``with`` block ends normally, and is removed if it raises
    (with the missing parent folders it created)."""
    out = check_out_dir(out_dir).resolve()
    created = [p for p in (out.parent, *out.parent.parents) if not p.exists()]  # deepest first
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {out_dir}: cannot create the folder ({err.strerror})") from None
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for folder in created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    os.chmod(staging, 0o777 & ~_umask())
    old = staging.with_name(staging.name.replace(".partial-", ".old-"))
    if out.exists():
        os.replace(out, old)
    os.replace(staging, out)
    shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
