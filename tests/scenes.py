"""Random scenes for the kinematic controller's tests: a robot pose with both markers in view."""

from __future__ import annotations

import numpy as np

from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.vision.projection import project

#: The focal length of the test camera (px).
F_PX = 550.0


def true_features(kin, q, p_W1, p_W2):
    """Pixels [u1, v1, u2, v2] and depths (m) of the two markers (in W) seen from q."""
    X_CW = kin.X_WC(q).inverse()
    p_C = np.vstack([X_CW @ p_W1, X_CW @ p_W2])
    return project(p_C, F_PX).reshape(-1), p_C[:, 2]


def random_scene(kin, rng):
    """A random robot configuration with both markers in view 1–2.5 m ahead.

    Returns ``(q, p_W1, p_W2, features, depths)``: the markers in W (m), their
    pixels (in ±250 px) and depths (> 0.5 m) from q.
    """
    while True:
        q = np.concatenate(
            [
                rng.uniform(-1, 1, 2),
                rng.uniform(-np.pi, np.pi, 1),
                rng.uniform(-0.4, 0.4, 1),
                rng.uniform(0.0, 0.9, 1),
                rng.uniform(-1.4, -0.3, 1),
            ]
        )
        X_WC = kin.X_WC(q)
        p_C1 = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.4, -0.1), rng.uniform(1.0, 2.5)])
        p_W1 = X_WC @ p_C1
        p_W2 = p_W1 - np.array([0.0, 0.0, MARKER_SEPARATION_M])
        features, depths = true_features(kin, q, p_W1, p_W2)
        if np.all(depths > 0.5) and np.all(np.abs(features) < 250):
            return q, p_W1, p_W2, features, depths
