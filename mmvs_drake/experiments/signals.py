"""Which logged signals the figures and the replay of a run read (without importing them).

The figures (:mod:`mmvs_drake.experiments.plots`) and the replay import matplotlib and
Meshcat; a run checks its ``loggers`` against these lists before it simulates.
"""

from __future__ import annotations

from collections.abc import Mapping

#: The logged signals each figure reads (the controller's own where it offers them).
FIGURE_SIGNALS = {
    "fig06_image_plane.png": ("features",),
    "fig07_feature_errors.png": ("features",),
    "fig08_platform_commands.png": ("v_ref", "v"),
    "fig09_joint_commands.png": ("v_ref",),
    "fig10_stroboscopic.png": ("q", "p_WM"),
    "fig14_target_velocity.png": ("target_v", "target_v_hat"),
    "fig15_chi_hat.png": ("chi_hat",),
}


def missing_signals(s: Mapping[str, object]) -> dict[str, list[str]]:
    """The figures that cannot be drawn from ``s``, each with the signals it lacks."""
    missing = {}
    for name, needed in FIGURE_SIGNALS.items():
        lacking = [signal for signal in needed if signal not in s]
        if lacking:
            missing[name] = lacking
    return missing


#: The logged signals the replay (``replay.py``) reads.
REPLAY_SIGNALS = ("q", "target_positions")
