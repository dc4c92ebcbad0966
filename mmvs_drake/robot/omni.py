"""The omnidirectional (mecanum) platform: kinematics and velocity-input dynamic model.

Plain numpy, no Drake. The platform frame P has its origin on the floor at the
footprint's centre, +x forward, +z up. ``q = [x, y, ψ, θ1 … θn]`` (P's origin in W, yaw,
arm joint angles); ``v = [u, v_y, ω, θ̇1 … θ̇n]``, the forward and lateral speed of P's
origin expressed in P (m/s) and the yaw rate (rad/s). The plant's velocities are
``v_plant = N(q) v`` (:func:`holonomic_map`; :func:`body_velocity` is the inverse).

The model, Martins' velocity-input form for three channels, linear in
χ = [χ1 … χ11] (:data:`NUM_OMNI_PARAMETERS`)::

    v_ref = M̄ v̇ + C̄(v) v = Y(v̇, v) χ
    M̄ = [[χ1, 0, 0], [0, χ2, χ7], [0, χ8, χ3]]
    C̄(v) = [[χ9, −χ4 ω, −χ6 ω], [χ5 ω, χ10, 0], [χ8 ω, 0, χ11]]

χ1, χ2, χ3, χ9, χ10, χ11 are > 0 and ``det M̄ > 0`` (:func:`validate_omni_chi`). The
derivation from a rigid body under PD servos, the PI-servo equivalent and the
compensator's Lyapunov conditions: docs/paper.md#omni-model.
"""

from __future__ import annotations

import math

import numpy as np

#: Entries of χ_omni.
NUM_OMNI_PARAMETERS = 11
#: Platform velocities [u, v_y, ω].
NUM_PLATFORM_V = 3
#: The row of Φ (channel u, v_y or ω) in which each parameter appears: the rows use
#: disjoint parameters (see :func:`omni_regressor`).
OMNI_PARAMETER_CHANNELS = (0, 1, 2, 0, 1, 0, 1, 2, 0, 1, 2)
#: Indices in χ of the diagonal of M̄ (χ1, χ2, χ3), which must stay > 0.
OMNI_INERTIA_INDICES = (0, 1, 2)
#: Indices (0-based) of the entries of χ_omni that must be > 0.
POSITIVE_PARAMETERS = (0, 1, 2, 8, 9, 10)


def _vec(name: str, values, size: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}")
    return arr


def holonomic_map(q: np.ndarray, n: int) -> np.ndarray:
    """N(q) ((3+n)×(3+n)) with ``v_plant = N(q) v``.

    Parameters
    ----------
    q : (3+n,) ``[x, y, ψ, θ1 … θn]`` (m, rad); only ψ is used.
    n : number of arm joints (≥ 0).

    Returns
    -------
    ``blockdiag(R(ψ), 1, I_n)``: ``[ẋ, ẏ]`` (W) = R(ψ)·``[u, v_y]`` (P), ψ̇ = ω,
    joint rates unchanged.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    psi = float(_vec("q", q, 3 + n)[2])
    c, s = math.cos(psi), math.sin(psi)
    big_n = np.eye(3 + n)
    big_n[:2, :2] = [[c, -s], [s, c]]
    return big_n


def body_velocity(q: np.ndarray, v_plant: np.ndarray) -> np.ndarray:
    """The body-frame velocity ``v = [u, v_y, ω, θ̇…]`` of ``v_plant = [ẋ, ẏ, ψ̇, θ̇…]``.

    The inverse of :func:`holonomic_map`: ``u = ẋ cos ψ + ẏ sin ψ``,
    ``v_y = −ẋ sin ψ + ẏ cos ψ`` (m/s, in P), ``ω = ψ̇``.
    """
    v_plant = np.asarray(v_plant, dtype=float).reshape(-1)
    if v_plant.size < 3:
        raise ValueError(f"v_plant must have >= 3 entries, got {v_plant.size}")
    psi = float(_vec("q", q, v_plant.size)[2])
    c, s = math.cos(psi), math.sin(psi)
    v = v_plant.copy()
    v[0] = c * v_plant[0] + s * v_plant[1]
    v[1] = -s * v_plant[0] + c * v_plant[1]
    return v


def omni_regressor(a_p: np.ndarray, v_p: np.ndarray) -> np.ndarray:
    """Y (3×11) with ``v_ref_p = M̄ a_p + C̄(v_p) v_p = Y(a_p, v_p) χ``.

    Parameters
    ----------
    a_p : (3,) ``[u̇, v̇_y, ω̇]`` (m/s², rad/s²), body-frame rates of change of v_p.
    v_p : (3,) ``[u, v_y, ω]`` (m/s, rad/s) in P.
    """
    du, dvy, dw = _vec("a_p", a_p, 3)
    u, vy, w = _vec("v_p", v_p, 3)
    y = np.zeros((3, NUM_OMNI_PARAMETERS))
    y[0, [0, 3, 5, 8]] = [du, -vy * w, -(w**2), u]
    y[1, [1, 4, 6, 9]] = [dvy, u * w, dw, vy]
    y[2, [2, 7, 10]] = [dw, dvy + u * w, w]
    return y


def omni_control_regressor(sigma_p: np.ndarray, v_p: np.ndarray, v_c_p: np.ndarray) -> np.ndarray:
    """Φ (3×11) of the control law: ``v_ref = M̂ σ + Ĉ(v) v_c = Φ χ̂``.

    As ``martins_control_regressor``: Ĉ is evaluated at the measured
    ``v_p = [u, v_y, ω]`` and multiplies the commanded ``v_c_p = [u_c, v_yc, ω_c]``;
    ``sigma_p`` (3) takes the accelerations' place. With ``v_c_p = v_p`` it equals
    ``omni_regressor(sigma_p, v_p)``.
    """
    su, svy, sw = _vec("sigma_p", sigma_p, 3)
    _, _, w = _vec("v_p", v_p, 3)
    uc, vyc, wc = _vec("v_c_p", v_c_p, 3)
    phi = np.zeros((3, NUM_OMNI_PARAMETERS))
    phi[0, [0, 3, 5, 8]] = [su, -w * vyc, -w * wc, uc]
    phi[1, [1, 4, 6, 9]] = [svy, w * uc, sw, vyc]
    phi[2, [2, 7, 10]] = [sw, svy + w * uc, wc]
    return phi


def omni_mass_matrix(chi: np.ndarray) -> np.ndarray:
    """M̄ = [[χ1, 0, 0], [0, χ2, χ7], [0, χ8, χ3]] (s; rows in s·m/s, columns per m/s²)."""
    c = _vec("chi", chi, NUM_OMNI_PARAMETERS)
    return np.array([[c[0], 0.0, 0.0], [0.0, c[1], c[6]], [0.0, c[7], c[2]]])


def omni_coriolis_matrix(chi: np.ndarray, v_p: np.ndarray) -> np.ndarray:
    """C̄(v) = [[χ9, −χ4 ω, −χ6 ω], [χ5 ω, χ10, 0], [χ8 ω, 0, χ11]] at ``v_p = [u, v_y, ω]``."""
    c = _vec("chi", chi, NUM_OMNI_PARAMETERS)
    w = _vec("v_p", v_p, 3)[2]
    return np.array(
        [
            [c[8], -c[3] * w, -c[5] * w],
            [c[4] * w, c[9], 0.0],
            [c[7] * w, 0.0, c[10]],
        ]
    )


def omni_accel(chi: np.ndarray, v_p: np.ndarray, v_ref_p: np.ndarray) -> np.ndarray:
    """Platform acceleration ``[u̇, v̇_y, ω̇]`` (m/s², rad/s²): ``M̄⁻¹(v_ref − C̄(v) v)``."""
    v_p = _vec("v_p", v_p, 3)
    rhs = _vec("v_ref_p", v_ref_p, 3) - omni_coriolis_matrix(chi, v_p) @ v_p
    c = _vec("chi", chi, NUM_OMNI_PARAMETERS)
    du = rhs[0] / c[0]
    det = c[1] * c[2] - c[6] * c[7]  # the 2×2 [v_y, ω] block, solved in closed form
    dvy = (c[2] * rhs[1] - c[6] * rhs[2]) / det
    dw = (c[1] * rhs[2] - c[7] * rhs[1]) / det
    return np.array([du, dvy, dw])


def validate_omni_chi(name: str, chi) -> np.ndarray:
    """Check a χ_omni: 11 finite entries, χ1..3 and χ9..11 > 0, det M̄ > 0.

    Returns the array; raises ``ValueError`` naming ``name`` otherwise.
    """
    arr = np.asarray(chi, dtype=float).reshape(-1)
    if arr.size != NUM_OMNI_PARAMETERS:
        raise ValueError(f"{name} must have {NUM_OMNI_PARAMETERS} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {list(arr)}")
    bad = [i + 1 for i in POSITIVE_PARAMETERS if arr[i] <= 0]
    if bad:
        raise ValueError(f"{name}: χ{bad} must be > 0 (inertias, 1 + resistance/gain)")
    if arr[1] * arr[2] - arr[6] * arr[7] <= 0:
        raise ValueError(f"{name}: det M̄ must be > 0 (χ2·χ3 > χ7·χ8)")
    return arr


def omni_chi_from_pd_servos(
    mass_kg: float,
    yaw_inertia_kgm2: float,
    com_x_m: float,
    kp: np.ndarray,
    kd: np.ndarray,
    resistance: np.ndarray,
) -> np.ndarray:
    """χ_omni of a rigid platform under PD velocity servos (exact; docs/paper.md#omni-model).

    Parameters
    ----------
    mass_kg : m, the whole robot's mass.
    yaw_inertia_kgm2 : I_P, yaw inertia about P's origin (kg·m²).
    com_x_m : x_c, the centre of mass ahead of P's origin (m).
    kp : (3,) servo gains k [N·s/m, N·s/m, N·m·s/rad] for u, v_y, ω.
    kd : (3,) derivative gains d [kg, kg, kg·m²].
    resistance : (3,) viscous resistances b [N·s/m, N·s/m, N·m·s/rad].
    """
    kx, ky, kw = _vec("kp", kp, 3)
    dx, dy, dw = _vec("kd", kd, 3)
    bx, by, bw = _vec("resistance", resistance, 3)
    m, i_p, mx = float(mass_kg), float(yaw_inertia_kgm2), float(mass_kg) * float(com_x_m)
    return np.array(
        [
            (m + dx) / kx,
            (m + dy) / ky,
            (i_p + dw) / kw,
            m / kx,
            m / ky,
            mx / kx,
            mx / ky,
            mx / kw,
            1.0 + bx / kx,
            1.0 + by / ky,
            1.0 + bw / kw,
        ]
    )


def omni_chi_from_pi_servos(
    kp: np.ndarray, ki: np.ndarray, resistance: np.ndarray, setpoint_weight: float
) -> np.ndarray:
    """χ_omni equivalent to PI servos with set-point weight β (docs/paper.md#omni-pi-servos).

    ``χ_M = ((1 − β) kp + b)/ki`` for χ1..3, 0 for the coupling terms χ4..8,
    1 for χ9..11: the first two terms of each channel's low-frequency expansion.

    Parameters
    ----------
    kp, ki : (3,) PI gains per channel u, v_y, ω (N·s/m, N/m; N·m·s/rad, N·m/rad).
    resistance : (3,) viscous resistances b of the channels (same units as kp).
    setpoint_weight : β in [0, 1].
    """
    kp = _vec("kp", kp, 3)
    ki = _vec("ki", ki, 3)
    b = _vec("resistance", resistance, 3)
    beta = float(setpoint_weight)
    return np.concatenate([((1.0 - beta) * kp + b) / ki, np.zeros(5), np.ones(3)])


def omni_yaw_rate_bound(chi: np.ndarray, h: np.ndarray) -> float:
    """Largest |ω| (rad/s) below which ``sym(H C̄(v))`` is positive definite.

    ``h`` (3) is the diagonal of H > 0. ``inf`` when the off-diagonal terms
    vanish (``h2 χ5 = h1 χ4`` and ``h3 χ8 = h1 χ6``: the true parameters with
    H = K); the condition is in docs/paper.md#omni-lyapunov. Raises ``ValueError`` if
    a diagonal entry ``h_i χ_{9,10,11}`` is not > 0 (no speed works).
    """
    c = _vec("chi", chi, NUM_OMNI_PARAMETERS)
    h1, h2, h3 = _vec("h", h, 3)
    diag = np.array([h1 * c[8], h2 * c[9], h3 * c[10]])
    if np.any(diag <= 0):
        raise ValueError(f"sym(H C̄) needs h·χ9..11 > 0, got {list(diag)}")
    coupling = (h2 * c[4] - h1 * c[3]) ** 2 / (4 * diag[1]) + (h3 * c[7] - h1 * c[5]) ** 2 / (
        4 * diag[2]
    )
    if coupling == 0.0:
        return math.inf
    return math.sqrt(diag[0] / coupling)
