"""Figures of merit of a run, computed from its logged signals.

Plain numpy: every metric is a function of the arrays of ``signals.npz``,
so a saved run can be re-scored without simulating.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import robot_limits


def footprint_clearance(
    q: np.ndarray, center_xy: np.ndarray, radius_m: float, robot: Robot
) -> np.ndarray:
    """Distance (m) from the platform's footprint rectangle to a cylinder's surface.

    ``q`` is N×num_q (only x, y, ψ are used); the footprint is ``robot``'s. Negative
    values mean overlap (a collision in the plane).
    """
    half = np.asarray(robot.description.footprint_half_extents_m, dtype=float)
    q = np.atleast_2d(q)
    d = np.asarray(center_xy, dtype=float)[None, :] - q[:, :2]
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    outside = np.maximum(np.abs(local) - half[None, :], 0.0)
    dist_to_rect = np.linalg.norm(outside, axis=1)
    inside = np.all(np.abs(local) <= half[None, :], axis=1)
    depth_inside = np.min(half[None, :] - np.abs(local), axis=1)
    return np.where(inside, -depth_inside, dist_to_rect) - radius_m


def feature_error(signals: Mapping[str, np.ndarray], key: str = "features") -> np.ndarray:
    """ξ̃ = ξd − ξ (N×3, px) of the features ξ = [u1, v1, v2] logged as ``key``: the
    camera's (``features``, NaN where not seen) or the true ones (``features_true``)."""
    return np.asarray(signals["xi_d"])[None, :] - np.asarray(signals[key])[:, [0, 1, 3]]


def final_max_abs_feature_error(
    signals: Mapping[str, np.ndarray], window_s: float = 2.0, key: str = "features"
) -> tuple[float, int, int]:
    """max over the last ``window_s`` of max_i |ξ̃_i| (px), over the samples where all of
    ξ was seen; with the number of those samples and of all samples in the window.

    The value is NaN only when no sample of the window was seen.
    """
    t = signals["t"]
    err = np.abs(feature_error(signals, key)[t >= t[-1] - window_s])
    seen = np.all(np.isfinite(err), axis=1)
    value = float(np.max(err[seen])) if np.any(seen) else float("nan")
    return value, int(np.count_nonzero(seen)), len(err)


def rms_feature_error(signals: Mapping[str, np.ndarray], key: str = "features") -> float:
    """RMS of ξ̃ (px) over the run and the three features (seen samples only)."""
    err = feature_error(signals, key)
    err = err[np.all(np.isfinite(err), axis=1)]
    return float(np.sqrt(np.mean(err**2))) if err.size else float("nan")


def feature_error_metrics(signals: Mapping[str, np.ndarray]) -> dict:
    """The feature-error metrics: on the camera's measured features and, when logged, on
    the true ones (``true_…``; None when ``features_true`` is not logged)."""
    final, seen, samples = final_max_abs_feature_error(signals)
    out = {
        "final_max_abs_feature_error_px": final,
        "final_window_seen_samples": seen,
        "final_window_samples": samples,
        "rms_feature_error_px": rms_feature_error(signals),
        "true_final_max_abs_feature_error_px": None,
        "true_rms_feature_error_px": None,
    }
    if "features_true" in signals:
        out["true_final_max_abs_feature_error_px"] = final_max_abs_feature_error(
            signals, key="features_true"
        )[0]
        out["true_rms_feature_error_px"] = rms_feature_error(signals, "features_true")
    return out


def rms_velocity_tracking_error(
    signals: Mapping[str, np.ndarray], num_platform_v: int = 2
) -> tuple[float, np.ndarray]:
    """RMS of ṽ = v_c − v: for the platform, sqrt(mean(ũ² (+ ṽ_y²) + ω̃²)) over its
    ``num_platform_v`` channels, and per channel (num_v)."""
    v_tilde = np.asarray(signals["v_c"]) - np.asarray(signals["v"])
    per_channel = np.sqrt(np.mean(v_tilde**2, axis=0))
    platform = float(np.sqrt(np.mean(np.sum(v_tilde[:, :num_platform_v] ** 2, axis=1))))
    return platform, per_channel


def chi_hat_relative_change(signals: Mapping[str, np.ndarray], window_s: float = 5.0) -> float:
    """‖χ̂(T) − χ̂(T − window)‖ / ‖χ̂(T)‖ over the last ``window_s`` (a norm, since some
    of the Martins parameters are near zero and a per-entry ratio is meaningless)."""
    t, chi = signals["t"], np.asarray(signals["chi_hat"])
    k = int(np.searchsorted(t, t[-1] - window_s))
    return float(np.linalg.norm(chi[-1] - chi[k]) / max(np.linalg.norm(chi[-1]), 1e-12))


#: Chatter (docs/paper.md#chatter-metric): the width of the centred moving mean (s), the
#: time from which it is measured (s; over the second half of a shorter run), and the
#: relative tolerance of "at the acceleration limit".
CHATTER_WINDOW_S = 1.0
CHATTER_FROM_S = 30.0
RATE_LIMIT_TOLERANCE = 0.05


def moving_mean_samples(period_s: float, window_s: float = CHATTER_WINDOW_S) -> int:
    """The odd number of samples n of a centred moving mean ``window_s`` wide at a sample
    period ``period_s``: ``round(window_s/period_s)``, plus one when even (25 at 25 Hz)."""
    n = max(1, round(window_s / period_s))
    return n + 1 - n % 2


def centred_moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """The mean of each sample's n (odd) centred neighbours (N×c, per column); NaN where the
    window does not fit in the signal or holds a NaN."""
    x = np.asarray(x, dtype=float)
    x2 = x.reshape(len(x), -1)
    out = np.full(x2.shape, np.nan)
    h = n // 2
    if len(x2) >= n:
        cumsum = np.vstack([np.zeros((1, x2.shape[1])), np.cumsum(x2, axis=0)])
        out[h : len(x2) - h] = (cumsum[n:] - cumsum[:-n]) / n  # NaN spreads over its windows
    return out.reshape(x.shape)


def chatter(
    t: np.ndarray, x: np.ndarray, window_s: float = CHATTER_WINDOW_S,
    from_s: float = CHATTER_FROM_S,
) -> np.ndarray:  # fmt: skip
    """Chatter of each channel of x (N×c): the RMS of x about its own centred moving mean of
    ``window_s`` (:func:`centred_moving_mean`, :func:`moving_mean_samples` of the median
    sample period), over the samples with t ≥ min(from_s, t_end/2) whose window is whole and
    finite (the second half of a run shorter than 2·from_s). NaN for a channel with none.

    A sinusoid of amplitude A faster than the window (an integer number of periods in it)
    about any ramp gives A/√2; a signal linear over each window gives 0.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    if len(t) < 2:
        return np.full(x.shape[1], np.nan)
    mean = centred_moving_mean(x, moving_mean_samples(float(np.median(np.diff(t))), window_s))
    late = t >= min(from_s, 0.5 * t[-1])
    out = np.full(x.shape[1], np.nan)
    for j in range(x.shape[1]):
        d = (x[:, j] - mean[:, j])[late]
        d = d[np.isfinite(d)]
        if d.size:
            out[j] = np.sqrt(np.mean(d**2))
    return out


def rate_at_limit_fraction(
    t: np.ndarray, x: np.ndarray, limits: np.ndarray, tolerance: float = RATE_LIMIT_TOLERANCE
) -> np.ndarray:
    """Per channel of x (N×c), the fraction of the logged intervals over which the rate
    |Δx/Δt| is at its limit: ≥ (1 − tolerance)·limit (c limits, > 0), over the whole run.

    On the logged samples (the frame rate), so a sample at the limit is a reference that
    moved at its acceleration limit during the whole interval.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    if len(t) < 2:
        return np.zeros(x.shape[1])
    rate = np.abs(np.diff(x, axis=0)) / np.diff(t)[:, None]
    limits = np.asarray(limits, dtype=float).reshape(1, -1)
    return np.mean(rate >= (1.0 - tolerance) * limits, axis=0)


def chatter_metrics(signals: Mapping[str, np.ndarray], robot: Robot) -> dict:
    """The chatter of v_ref, the measured v and (when offered) v_c per channel (m/s, rad/s;
    :func:`chatter`), and the fraction of the run v_ref's rate sits at the robot's
    acceleration limits per channel (:func:`rate_at_limit_fraction`)."""
    t = signals["t"]
    out = {
        "chatter_v_c": chatter(t, signals["v_c"]).tolist() if "v_c" in signals else None,
        "chatter_v_ref": chatter(t, signals["v_ref"]).tolist(),
        "chatter_v": chatter(t, signals["v"]).tolist(),
        "v_ref_rate_at_limit_fraction": rate_at_limit_fraction(
            t, signals["v_ref"], robot_limits(robot).acceleration
        ).tolist(),
    }
    return out


def pose_flip_metrics(signals: Mapping[str, np.ndarray]) -> dict:
    """The pose flips of a controller that logs ``pose_estimate`` (the PBVS's: per frame
    its time, the tag, the chosen IPPE solution and both solutions,
    ``control/pbvs.py``) against the truth ``tag_poses_true`` at the frame's time
    (``vision/pose.py``: a flip is the chosen rotation > 30° from the truth while the
    other solution is within 5°). None where either is not logged.

    ``pose_flips_per_min`` counts the controller's choices, ``pose_flips_lowest_error_per_min``
    the frames in which IPPE's lowest-error solution would have been a flip; per minute of
    the run. ``pose_median_rotation_error_deg``: the median angle of the chosen rotation
    from the truth.
    """
    from mmvs_drake.vision.pose import is_flip, rotation_angle_deg

    keys = ("pose_frames", "pose_flips", "pose_flips_per_min", "pose_flips_lowest_error_per_min",
            "pose_median_rotation_error_deg")  # fmt: skip
    out = dict.fromkeys(keys)
    if "pose_estimate" not in signals or "tag_poses_true" not in signals:
        return out
    t, estimate = np.asarray(signals["t"]), np.asarray(signals["pose_estimate"])
    truth = np.asarray(signals["tag_poses_true"])
    frame_times, first = np.unique(estimate[:, 0], return_index=True)
    chosen_flips = lowest_flips = frames = 0
    errors = []
    for time_s, i in zip(frame_times, first, strict=True):
        row = estimate[i]
        if not np.isfinite(time_s) or not np.isfinite(row[2]):
            continue
        k, choice = int(row[1]) - 1, int(row[2])
        j = int(np.argmin(np.abs(t - time_s)))
        R_true = truth[j, 12 * k : 12 * k + 9].reshape(3, 3)
        R = [row[3 + 12 * m : 12 + 12 * m].reshape(3, 3) for m in (0, 1)]
        frames += 1
        errors.append(rotation_angle_deg(R[choice], R_true))
        if not np.all(np.isfinite(R[1])):
            continue
        chosen_flips += is_flip(R[choice], R[1 - choice], R_true)
        lowest_flips += is_flip(R[0], R[1], R_true)
    minutes = max(float(t[-1] - t[0]), 1e-9) / 60.0
    out.update(
        pose_frames=frames,
        pose_flips=int(chosen_flips),
        pose_flips_per_min=chosen_flips / minutes,
        pose_flips_lowest_error_per_min=lowest_flips / minutes,
        pose_median_rotation_error_deg=float(np.median(errors)) if errors else float("nan"),
    )
    return out


#: The logged signals :func:`compute_metrics` reads whatever the controller (the clearance
#: is computed from ``q_true``, or from ``q`` when only that is logged) …
METRIC_SIGNALS = ("features", "valid", "v", "v_ref")
#: … and those it reads when the controller offers them (its figures of merit).
CONTROLLER_METRIC_SIGNALS = ("v_c", "chi_hat", "target_v", "target_v_hat", "arm_manipulability")


def _controller_metrics(signals: Mapping[str, np.ndarray], robot: Robot) -> dict:
    """The metrics of the signals only some controllers offer (None where not offered)."""
    has = signals.__contains__
    out = dict.fromkeys(
        ("max_abs_v_c", "chi_hat_final", "chi_hat_rel_change_last5s",
         "rms_velocity_tracking_error", "rms_velocity_tracking_error_per_channel",
         "rms_target_velocity_error_mps", "final_arm_manipulability"),
    )  # fmt: skip
    if has("v_c"):
        platform_rms, per_channel = rms_velocity_tracking_error(signals, robot.num_platform_v)
        out["max_abs_v_c"] = np.max(np.abs(signals["v_c"]), axis=0).tolist()
        out["rms_velocity_tracking_error"] = platform_rms
        out["rms_velocity_tracking_error_per_channel"] = per_channel.tolist()
    if has("chi_hat"):
        out["chi_hat_final"] = np.asarray(signals["chi_hat"])[-1].tolist()
        out["chi_hat_rel_change_last5s"] = chi_hat_relative_change(signals)
    if has("target_v_hat") and has("target_v"):
        error = signals["target_v_hat"][:, :2] - signals["target_v"][:, :2]
        out["rms_target_velocity_error_mps"] = float(np.sqrt(np.nanmean(np.sum(error**2, 1))))
    if has("arm_manipulability"):
        out["final_arm_manipulability"] = float(np.asarray(signals["arm_manipulability"])[-1])
    return out


def safety_metrics(signals: Mapping[str, np.ndarray]) -> dict:
    """How often and how much the station's safety filter changed v_ref (None when its
    signals are not logged): samples and fraction of the run it acted, its largest change
    (|Δv|/limit), and the fraction of the run an input was stale."""
    out = dict.fromkeys(("safety_active_samples", "safety_active_fraction",
                         "safety_max_amount", "safety_stale_fraction"))  # fmt: skip
    if "safety_active" in signals:
        active = np.asarray(signals["safety_active"]) > 0
        out["safety_active_samples"] = int(np.count_nonzero(active))
        out["safety_active_fraction"] = float(np.mean(active))
    if "safety_amount" in signals:
        out["safety_max_amount"] = float(np.max(signals["safety_amount"]))
    if "safety_stale" in signals:
        out["safety_stale_fraction"] = float(np.mean(np.asarray(signals["safety_stale"]) > 0))
    return out


def compute_metrics(signals: Mapping[str, np.ndarray], robot: Robot) -> dict:
    """The metrics of ``metrics.json`` (without the run's identity and timing) of a run of
    ``robot``; those of signals the controller does not offer are None."""
    clearance = np.asarray(signals["obstacle_clearance"])
    max_v_ref = np.max(np.abs(signals["v_ref"]), axis=0)
    limits = robot_limits(robot).velocity + 1e-9
    metrics = {
        **feature_error_metrics(signals),
        "min_obstacle_clearance_m": (
            float(np.min(clearance)) if np.all(np.isfinite(clearance)) else float("nan")
        ),
        "max_abs_v_ref": max_v_ref.tolist(),
        "fraction_features_valid": float(np.mean(signals["xi_valid"])),
    }
    metrics.update(_controller_metrics(signals, robot))
    metrics.update(safety_metrics(signals))
    metrics.update(chatter_metrics(signals, robot))
    metrics.update(pose_flip_metrics(signals))
    within = np.all(max_v_ref <= limits)
    if "v_c" in signals:
        within = within and np.all(np.max(np.abs(signals["v_c"]), axis=0) <= limits)
    metrics["within_velocity_limits"] = bool(within)
    return metrics


def json_safe(value):
    """``value`` with NaN and inf as None and numpy scalars as Python's (JSON)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def run_metrics(
    signals: Mapping[str, np.ndarray], scenario, controller: str, duration_s: float, wall_s: float
) -> dict:
    """A run's ``metrics.json``: :func:`compute_metrics` of its ``signals`` and the run's
    identity (simulated and wall time in s, the scenario, robot, plant, camera, the
    ``controller``'s label, the seed, χ̂(0) when logged, the reference χ, the target's
    start), JSON-safe (:func:`json_safe`)."""
    from mmvs_drake.scenarios.scenario import reference_chi

    s = scenario
    metrics = compute_metrics(signals, s.robot_model())
    chi_hat = signals.get("chi_hat")
    metrics.update(
        {
            "sim_time_s": float(duration_s),
            "wall_time_s": float(wall_s),
            "realtime_factor": float(duration_s / max(wall_s, 1e-9)),
            "scenario": s.name,
            "robot": s.robot.name,
            "plant": s.robot.plant_name,
            "camera": "rendered" if s.camera.rendered else "geometric",
            "controller": controller,
            "seed": s.seed,
            "chi_hat_initial": None if chi_hat is None else np.asarray(chi_hat)[0].tolist(),
            "chi_reference": reference_chi(s).tolist(),
            "target_initial_pose": list(map(float, s.target.initial_pose)),
            "target_mast_height_m": float(s.target.mast_height_m),
        }
    )
    return json_safe(metrics)
