"""Figures of merit of a run, computed from its logged signals.

Plain numpy: every metric is a function of the arrays of ``signals.npz``,
so a saved run can be re-scored without simulating.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mmvs_drake.robot.description import as_robot
from mmvs_drake.robot.limits import robot_limits


def __getattr__(name: str):
    """``VELOCITY_LIMITS``: the default robot's |u|, |ω|, |θ̇_i| limits (m/s, rad/s),
    ``robot_limits().velocity``; ``PLATFORM_HALF_EXTENTS_M``: its footprint's half
    extents (m). Read when first asked for, so that importing the metrics parses no model."""
    if name == "VELOCITY_LIMITS":
        return robot_limits().velocity
    if name == "PLATFORM_HALF_EXTENTS_M":
        return np.asarray(as_robot(None).description.footprint_half_extents_m, dtype=float)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def footprint_clearance(
    q: np.ndarray, center_xy: np.ndarray, radius_m: float, robot=None
) -> np.ndarray:
    """Distance (m) from the platform's footprint rectangle to a cylinder's surface.

    ``q`` is N×num_q (only x, y, ψ are used); the footprint is ``robot``'s (a name or
    a Robot; None: the default robot). Negative values mean overlap (a collision in
    the plane).
    """
    half = np.asarray(as_robot(robot).description.footprint_half_extents_m, dtype=float)
    q = np.atleast_2d(q)
    d = np.asarray(center_xy, dtype=float)[None, :] - q[:, :2]
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    outside = np.maximum(np.abs(local) - half[None, :], 0.0)
    dist_to_rect = np.linalg.norm(outside, axis=1)
    inside = np.all(np.abs(local) <= half[None, :], axis=1)
    depth_inside = np.min(half[None, :] - np.abs(local), axis=1)
    return np.where(inside, -depth_inside, dist_to_rect) - radius_m


def feature_error(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """ξ̃ = ξd − ξ (N×3, px); NaN where the features were not seen."""
    return np.asarray(signals["xi_d"])[None, :] - np.asarray(signals["xi"])


def final_max_abs_feature_error(signals: Mapping[str, np.ndarray], window_s: float = 2.0):
    """max over the last ``window_s`` of max_i |ξ̃_i| (px); NaN if unseen there."""
    t = signals["t"]
    last = t >= t[-1] - window_s
    err = np.abs(feature_error(signals)[last])
    if not np.all(np.isfinite(err)):
        return float("nan")
    return float(np.max(err))


def rms_feature_error(signals: Mapping[str, np.ndarray]) -> float:
    """RMS of ξ̃ (px) over the run and the three features (seen samples only)."""
    err = feature_error(signals)
    err = err[np.all(np.isfinite(err), axis=1)]
    return float(np.sqrt(np.mean(err**2))) if err.size else float("nan")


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


#: The logged signals (names of ``diagram.SIGNALS``) that :func:`compute_metrics` reads;
#: the clearance is computed from ``q_true``, or from ``q`` when only that is logged.
METRIC_SIGNALS = (
    "xi",
    "valid",
    "v",
    "v_c",
    "v_ref",
    "chi_hat",
    "target_v",
    "target_v_hat",
    "arm_manipulability",
)


def compute_metrics(signals: Mapping[str, np.ndarray], robot=None) -> dict:
    """The metrics of ``metrics.json`` (without the run's identity and timing) of a run of
    ``robot`` (a name or a Robot; None: the default robot)."""
    robot = as_robot(robot)
    platform_rms, per_channel = rms_velocity_tracking_error(signals, robot.num_platform_v)
    clearance = np.asarray(signals["obstacle_clearance"])
    max_v_ref = np.max(np.abs(signals["v_ref"]), axis=0)
    max_v_c = np.max(np.abs(signals["v_c"]), axis=0)
    return {
        "final_max_abs_feature_error_px": final_max_abs_feature_error(signals),
        "rms_feature_error_px": rms_feature_error(signals),
        "min_obstacle_clearance_m": (
            float(np.min(clearance)) if np.all(np.isfinite(clearance)) else float("nan")
        ),
        "max_abs_v_ref": max_v_ref.tolist(),
        "max_abs_v_c": max_v_c.tolist(),
        "within_velocity_limits": bool(
            np.all(max_v_ref <= robot_limits(robot).velocity + 1e-9)
            and np.all(max_v_c <= robot_limits(robot).velocity + 1e-9)
        ),
        "chi_hat_final": np.asarray(signals["chi_hat"])[-1].tolist(),
        "chi_hat_rel_change_last5s": chi_hat_relative_change(signals),
        "rms_velocity_tracking_error": platform_rms,
        "rms_velocity_tracking_error_per_channel": per_channel.tolist(),
        "fraction_features_valid": float(np.mean(signals["xi_valid"])),
        "rms_target_velocity_error_mps": float(
            np.sqrt(
                np.nanmean(
                    np.sum((signals["target_v_hat"][:, :2] - signals["target_v"][:, :2]) ** 2, 1)
                )
            )
        ),
        "final_arm_manipulability": float(np.asarray(signals["arm_manipulability"])[-1]),
    }
