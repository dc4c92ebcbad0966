"""The velocity-input dynamic model of a unicycle platform (Martins et al., 2008).

Plain numpy, no Drake. With χ = [θ1 … θ6] and platform velocity v_p = [u, ω]
(m/s, rad/s)::

    u̇ = (θ3/θ1) ω² − (θ4/θ1) u + u_ref/θ1
    ω̇ = −(θ5/θ2) u ω − (θ6/θ2) ω + ω_ref/θ2

equivalently ``v_ref = Φ(v̇, v) χ`` with the regressor
``Φ = [[u̇, 0, −ω², u, 0, 0], [0, ω̇, 0, 0, uω, ω]]``; in matrix form
``M = diag(θ1, θ2)`` and ``C(v) = [[θ4, −θ3 ω], [θ5 ω, θ6]]``.
"""

from __future__ import annotations

import numpy as np

NUM_PARAMETERS = 6

#: Published identified parameters, θ1 … θ6 (docs/paper.md#platform-model).
CHI_P3DX_WITH_LASER = np.array([0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768])
CHI_P3DX_WITHOUT_LASER = np.array([0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590])
CHI_P2_ONBOARD_PC = np.array([0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725])


def martins_regressor(a_p: np.ndarray, v_p: np.ndarray) -> np.ndarray:
    """Regressor Φ (2×6) such that ``v_ref = Φ(a_p, v_p) χ``.

    Parameters
    ----------
    a_p : (2,) platform acceleration [u̇, ω̇] (m/s², rad/s²), or σ of eq. (17)
        in the control law.
    v_p : (2,) platform velocity [u, ω] (m/s, rad/s).
    """
    du, dw = np.asarray(a_p, dtype=float).reshape(2)
    u, w = np.asarray(v_p, dtype=float).reshape(2)
    return np.array(
        [
            [du, 0.0, -(w**2), u, 0.0, 0.0],
            [0.0, dw, 0.0, 0.0, u * w, w],
        ]
    )


def martins_control_regressor(
    sigma_p: np.ndarray, v_p: np.ndarray, v_c_p: np.ndarray
) -> np.ndarray:
    """Regressor of the control law (16): ``v_ref = M̂ σ + Ĉ(v) v_c = Φ χ̂``.

    Unlike :func:`martins_regressor`, the velocity-proportional terms act on the
    commanded velocity ``v_c`` while C is evaluated at the measured ``v``::

        C(v) v_c = [θ4 u_c − θ3 ω ω_c, θ5 ω u_c + θ6 ω_c]

    With ``v_c = v`` it equals ``martins_regressor(sigma_p, v_p)``.
    """
    su, sw = np.asarray(sigma_p, dtype=float).reshape(2)
    _, w = np.asarray(v_p, dtype=float).reshape(2)
    uc, wc = np.asarray(v_c_p, dtype=float).reshape(2)
    return np.array(
        [
            [su, 0.0, -w * wc, uc, 0.0, 0.0],
            [0.0, sw, 0.0, 0.0, w * uc, wc],
        ]
    )


def martins_mass_matrix(chi: np.ndarray) -> np.ndarray:
    """M = diag(θ1, θ2) of the velocity-input model."""
    chi = np.asarray(chi, dtype=float)
    return np.diag([chi[0], chi[1]])


def martins_coriolis_matrix(chi: np.ndarray, v_p: np.ndarray) -> np.ndarray:
    """C(v) = [[θ4, −θ3 ω], [θ5 ω, θ6]] of the velocity-input model."""
    chi = np.asarray(chi, dtype=float)
    _, w = np.asarray(v_p, dtype=float).reshape(2)
    return np.array([[chi[3], -chi[2] * w], [chi[4] * w, chi[5]]])


def martins_accel(chi: np.ndarray, v_p: np.ndarray, v_ref_p: np.ndarray) -> np.ndarray:
    """Platform acceleration [u̇, ω̇] (m/s², rad/s²) of the Martins model."""
    chi = np.asarray(chi, dtype=float)
    u, w = np.asarray(v_p, dtype=float).reshape(2)
    u_ref, w_ref = np.asarray(v_ref_p, dtype=float).reshape(2)
    t1, t2, t3, t4, t5, t6 = chi
    return np.array(
        [
            (t3 / t1) * w**2 - (t4 / t1) * u + u_ref / t1,
            -(t5 / t2) * u * w - (t6 / t2) * w + w_ref / t2,
        ]
    )


def validate_chi(name: str, chi) -> np.ndarray:
    """Check a χ vector: 6 finite entries with θ1, θ2 > 0 (inertias)."""
    arr = np.asarray(chi, dtype=float).reshape(-1)
    if arr.size != NUM_PARAMETERS:
        raise ValueError(f"{name} must have {NUM_PARAMETERS} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {list(arr)}")
    if arr[0] <= 0 or arr[1] <= 0:
        raise ValueError(f"{name}: θ1 and θ2 must be > 0, got {arr[0]!r}, {arr[1]!r}")
    return arr
