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
q                  N×6     [x, y, ψ, θ1, θ2, θ3]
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
manipulability     N       the arm's w (eq. 10)
laser_distance     N       the range sensor's d (m)
================== ======= ===================================================
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from mmvs_drake.experiments.diagram import ExperimentDiagram, build_diagram, reference_chi
from mmvs_drake.experiments.metrics import compute_metrics, footprint_clearance
from mmvs_drake.scenarios.scenario import Scenario, scenario_to_dict


def simulate(
    experiment: ExperimentDiagram, duration_s: float | None = None, progress: bool = False
) -> tuple[dict[str, np.ndarray], float]:
    """Simulates ``experiment`` from its initial conditions; returns (signals, wall time s)."""
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    simulator = Simulator(experiment.diagram)
    context = simulator.get_mutable_context()
    experiment.set_initial_conditions(context)
    simulator.Initialize()
    start = time.perf_counter()
    step = max(duration / 50.0, 0.5)
    t = 0.0
    while t < duration - 1e-9:
        t = min(t + step, duration)
        simulator.AdvanceTo(t)
        if progress:
            wall = time.perf_counter() - start
            bar = "#" * int(30 * t / duration)
            sys.stderr.write(
                f"\r  [{bar:<30}] {t:6.1f}/{duration:.1f} s sim  {wall:6.1f} s wall"
                f"  ({t / max(wall, 1e-9):5.1f}x)"
            )
            sys.stderr.flush()
    wall = time.perf_counter() - start
    if progress:
        sys.stderr.write("\n")
    experiment.last_context = context
    experiment.last_simulator = simulator
    return collect_signals(experiment, context), wall


def collect_signals(experiment: ExperimentDiagram, root_context) -> dict[str, np.ndarray]:
    """The loggers' data as the arrays described in the module docstring."""
    s = experiment.scenario
    logs = {}
    t = None
    for name, logger in experiment.loggers.items():
        log = logger.FindLog(root_context)
        logs[name] = log.data().T.copy()
        t = log.sample_times().copy() if t is None else t
    n = min(len(v) for v in logs.values())
    logs = {k: v[:n] for k, v in logs.items()}
    t = t[:n]
    p_WM = logs["p_WM"]
    target_p = 0.5 * (p_WM[:, :3] + p_WM[:, 3:])
    obstacle = s.obstacle_scene
    if obstacle.enabled:
        clearance = footprint_clearance(logs["q"], np.array(obstacle.center_xy), obstacle.radius_m)
        obstacle_row = np.array([*obstacle.center_xy, obstacle.radius_m, obstacle.height_m])
    else:
        clearance = np.full(n, np.nan)
        obstacle_row = np.full(4, np.nan)
    return {
        "t": t,
        "xi": logs["xi"],
        "xi_d": np.asarray(s.kinematic.xi_d, dtype=float),
        "xi_valid": np.all(logs["valid"] > 0.5, axis=1).astype(float),
        "features": logs["features"],
        "v_c": logs["v_c"],
        "v_ref": logs["v_ref"],
        "v": logs["v"],
        "q": logs["q"],
        "chi_hat": logs["chi_hat"],
        "chi_true": reference_chi(s),
        "target_p": target_p,
        "target_p_hat": logs["target_p_hat"],
        "target_v": logs["target_v"],
        "target_v_hat": logs["target_v_hat"],
        "p_WM": p_WM,
        "obstacle_clearance": clearance,
        "obstacle": obstacle_row,
        "manipulability": logs["manipulability"][:, 0],
        "visual_manipulability": logs["visual_manipulability"][:, 0],
        "condition_number": logs["condition_number"][:, 0],
        "stopped": logs["stopped"][:, 0],
        "coasting": logs["coasting"][:, 0],
        "depths": logs["depths"],
        "laser_distance": logs["laser_distance"][:, 0],
        "obstacle_v": logs["obstacle_v"],
        "target_positions": logs["target_positions"],
    }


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

    With ``video_fps`` (rendered camera only) what the robot saw is also saved,
    as ``camera.mp4`` when imageio-ffmpeg is installed, else ``camera.gif``.
    """
    experiment = build_diagram(scenario, video_fps=video_fps)
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    signals, wall = simulate(experiment, duration, progress=progress)
    metrics = compute_metrics(signals)
    metrics.update(
        {
            "sim_time_s": float(duration),
            "wall_time_s": float(wall),
            "realtime_factor": float(duration / max(wall, 1e-9)),
            "scenario": s.name,
            "plant": s.robot.plant,
            "camera": s.camera_type,
            "controller": s.adaptive.mode,
            "seed": s.seed,
            "chi_hat_initial": list(map(float, s.adaptive.chi_hat0)),
            "chi_reference": reference_chi(s).tolist(),
            "target_initial_pose": list(map(float, s.target.initial_pose)),
            "target_mast_height_m": float(s.target.mast_height_m),
        }
    )
    metrics = _json_safe(metrics)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out_dir / "signals.npz", **signals)
        (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        (out_dir / "scenario.json").write_text(
            json.dumps(_json_safe(scenario_to_dict(s)), indent=2) + "\n"
        )
        if figures:
            from mmvs_drake.experiments.plots import save_all_figures

            save_all_figures(signals, out_dir)
        if replay:
            from mmvs_drake.experiments.replay import write_replay_html

            write_replay_html(signals, s, out_dir / "replay.html")
        if video_fps is not None:
            from mmvs_drake.vision.frame_recorder import save_video

            recorder = experiment.systems["frame_recorder"]
            frames = recorder.frames(recorder.GetMyContextFromRoot(experiment.last_context))
            save_video(frames, out_dir / "camera.mp4", video_fps)
    return RunResult(signals, metrics, out_dir, experiment)
