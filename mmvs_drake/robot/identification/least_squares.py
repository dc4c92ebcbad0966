"""State-variable filter and least squares of the Martins parameters χ, Newey–West errors.

The platform's velocity-input model (:mod:`mmvs_drake.robot.martins`) is linear in
χ = [θ1 … θ6]::

    u_ref = θ1 u̇ − θ3 ω² + θ4 u
    ω_ref = θ2 ω̇ + θ5 u ω + θ6 ω            i.e.  v_ref = Φ(v̇, v) χ

Both sides pass through the same filter ``F(s) = λ²/(s + λ)²``, whose realization
``ż₁ = z₂, ż₂ = λ²(y − z₁) − 2λ z₂`` gives ``F[y]`` and, exactly, ``F[ẏ]``, so the
regression holds on filtered signals with no differentiated velocity (the products
``ω²``, ``u ω`` are filtered as signals of their own). Each row is an ordinary least
squares: (θ1, θ3, θ4) from the u row, (θ2, θ5, θ6) from the ω row, with Newey–West
(HAC, Bartlett) standard errors, as the filter colours the residuals. Units: v in m/s
and rad/s, t in s, λ in rad/s. The method, its error terms and the choice of λ:
docs/paper.md#identification.

The numpy core of the identification, with no Drake: :func:`state_variable_filter`,
:func:`regressor_from_signals` and :func:`identify_chi`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from mmvs_drake.checks import require_nonnegative, require_positive
from mmvs_drake.robot.martins import NUM_PARAMETERS

#: Names of θ1 … θ6 in reports.
PARAMETER_NAMES = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6")

#: Indices of the parameters identified from the u row and from the ω row.
U_ROW_PARAMETERS = (0, 2, 3)
W_ROW_PARAMETERS = (1, 4, 5)

METHOD = "state-variable-filter least squares"


def state_variable_filter(
    y: np.ndarray, dt: float, bandwidth_rad_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Filter the columns of ``y`` with ``F(s) = λ²/(s+λ)²``; return ``F[y]`` and ``s F[y]``.

    The realization ``ż₁ = z₂, ż₂ = λ²(y − z₁) − 2λ z₂`` is discretized exactly
    for an input linear between samples (first-order hold). The filter starts
    at the steady state of the first sample (``z₁ = y[0]``, ``z₂ = 0``).

    Parameters
    ----------
    y : (N,) or (N, m) uniformly sampled signals.
    dt : sample period (s).
    bandwidth_rad_s : λ (rad/s).

    Returns
    -------
    (y_f, dy_f), both shaped like ``y``: the filtered signals and their exact
    time derivatives (units of y per second).
    """
    y = np.asarray(y, dtype=float)
    squeeze = y.ndim == 1
    y2 = y[:, None] if squeeze else y
    lam = float(bandwidth_rad_s)
    # Augmented system [z; y; Δy] with ẏ = Δy / dt over one sample.
    aug = np.zeros((4, 4))
    aug[0, 1] = 1.0
    aug[1, 0] = -(lam**2)
    aug[1, 1] = -2.0 * lam
    aug[1, 2] = lam**2
    aug[2, 3] = 1.0 / dt
    e = expm(aug * dt)
    phi, gamma0, gamma1 = e[:2, :2], e[:2, 2], e[:2, 3]
    n, m = y2.shape
    z = np.zeros((n, 2, m))
    z[0, 0] = y2[0]
    dy = np.diff(y2, axis=0)
    for k in range(n - 1):
        z[k + 1] = phi @ z[k] + np.outer(gamma0, y2[k]) + np.outer(gamma1, dy[k])
    y_f, dy_f = z[:, 0], z[:, 1]
    if squeeze:
        return y_f[:, 0], dy_f[:, 0]
    return y_f, dy_f


def regressor_from_signals(
    a_p: np.ndarray, v_p: np.ndarray, w_sq: np.ndarray, u_w: np.ndarray
) -> np.ndarray:
    """Stacked regressor (N, 2, 6) of ``v_ref = Φ χ`` from its signals.

    The columns are those of ``martins.martins_regressor`` with the products
    ``ω²`` and ``u ω`` given as signals of their own, so that filtered data
    (``F[ω²]``, ``F[u ω]``) can be passed. With ``w_sq = ω²`` and ``u_w = u ω``
    it equals ``martins_regressor(a_p[k], v_p[k])`` at every sample.

    Parameters
    ----------
    a_p : (N, 2) [u̇, ω̇] (m/s², rad/s²).
    v_p : (N, 2) [u, ω] (m/s, rad/s).
    w_sq : (N,) ω² (rad²/s²).
    u_w : (N,) u ω (m rad/s²).
    """
    a_p = np.asarray(a_p, dtype=float)
    v_p = np.asarray(v_p, dtype=float)
    phi = np.zeros((a_p.shape[0], 2, NUM_PARAMETERS))
    phi[:, 0, 0] = a_p[:, 0]
    phi[:, 0, 2] = -np.asarray(w_sq, dtype=float)
    phi[:, 0, 3] = v_p[:, 0]
    phi[:, 1, 1] = a_p[:, 1]
    phi[:, 1, 4] = np.asarray(u_w, dtype=float)
    phi[:, 1, 5] = v_p[:, 1]
    return phi


@dataclass
class IdentificationResult:
    """Result of :func:`identify_chi`.

    Attributes
    ----------
    chi : (6,) identified θ1 … θ6.
    std_errors : (6,) Newey–West standard errors of ``chi``.
    covariance : (6, 6) their covariance (block diagonal: u row, ω row).
    residual_rms : (2,) RMS of the filtered regression's residual, u row (m/s)
        and ω row (rad/s).
    condition_number : 2-norm condition number of the regression matrix with
        unit-norm columns (each row's 3 columns; the larger of the two). It
        measures collinearity independently of the units of θ.
    num_samples : samples used (after ``discard_s``).
    filter_bandwidth_rad_s : λ of the state-variable filter.
    method : name of the method.
    """

    chi: np.ndarray
    std_errors: np.ndarray
    covariance: np.ndarray
    residual_rms: np.ndarray
    condition_number: float
    num_samples: int
    filter_bandwidth_rad_s: float
    method: str = METHOD


def _as_series(name: str, values, num_columns: int) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim == 1 and num_columns == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[1] != num_columns:
        raise ValueError(f"{name} must have shape (N, {num_columns}), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _newey_west_covariance(x: np.ndarray, e: np.ndarray, num_lags: int) -> np.ndarray:
    """HAC covariance of the OLS estimate for regressors x (N×p) and residuals e (N)."""
    xe = x * e[:, None]
    s = xe.T @ xe
    for lag in range(1, min(num_lags, x.shape[0] - 1) + 1):
        weight = 1.0 - lag / (num_lags + 1.0)
        g = xe[lag:].T @ xe[:-lag]
        s += weight * (g + g.T)
    xtx_inv = np.linalg.inv(x.T @ x)
    return xtx_inv @ s @ xtx_inv


def _check_record(
    t: np.ndarray, v_ref_p: np.ndarray, v_p: np.ndarray, discard_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """``t``, ``v_ref_p``, ``v_p`` as arrays, the sample period and the kept samples.

    Raises ``ValueError`` naming the argument (see :func:`identify_chi`).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    v_ref_p = _as_series("v_ref_p", v_ref_p, 2)
    v_p = _as_series("v_p", v_p, 2)
    if v_ref_p.shape[0] != t.size:
        raise ValueError(
            f"v_ref_p must have one row per sample of t ({t.size}), got {len(v_ref_p)}"
        )
    if v_p.shape[0] != t.size:
        raise ValueError(f"v_p must have one row per sample of t ({t.size}), got {len(v_p)}")
    if t.size < 2 or not np.all(np.isfinite(t)):
        raise ValueError(f"t must hold at least 2 finite samples, got {t.size}")
    steps = np.diff(t)
    dt = float(np.mean(steps))
    if np.any(steps <= 0) or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ValueError("t must be strictly increasing and uniformly spaced")
    keep = t >= t[0] + discard_s
    min_samples = 2 * len(U_ROW_PARAMETERS) + 1
    if np.count_nonzero(keep) < min_samples:
        raise ValueError(
            f"t: too short, {np.count_nonzero(keep)} samples after discard_s = {discard_s} s, "
            f"need at least {min_samples} (the regression would be rank-deficient)"
        )
    return t, v_ref_p, v_p, dt, keep


def _filtered_regression(
    v_ref_p: np.ndarray, v_p: np.ndarray, dt: float, bandwidth_rad_s: float, keep: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Filtered regressor (N, 2, 6) and right-hand side F[v_ref_p] (N, 2) on the kept samples."""
    u, w = v_p[:, 0], v_p[:, 1]
    signals = np.column_stack([u, w, w * w, u * w, v_ref_p[:, 0], v_ref_p[:, 1]])
    y_f, dy_f = state_variable_filter(signals, dt, bandwidth_rad_s)
    y_f, dy_f = y_f[keep], dy_f[keep]
    phi = regressor_from_signals(dy_f[:, 0:2], y_f[:, 0:2], y_f[:, 2], y_f[:, 3])
    return phi, y_f[:, 4:6]


def _condition_number(x: np.ndarray) -> float:
    """2-norm condition number of ``x`` with its columns scaled to unit norm (inf if singular)."""
    norms = np.linalg.norm(x, axis=0)
    singular = np.linalg.svd(x / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return math.inf if singular[-1] <= 0 or np.any(norms == 0) else singular[0] / singular[-1]


def _fit_row(
    x: np.ndarray,
    rhs: np.ndarray,
    columns: tuple[int, ...],
    max_condition_number: float,
    num_lags: int,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """OLS of one row: (θ of ``columns``, their HAC covariance, residual RMS, condition number)."""
    cond = _condition_number(x)
    if not cond <= max_condition_number:
        names = ", ".join(PARAMETER_NAMES[c] for c in columns)
        raise ValueError(
            f"v_p, v_ref_p: the regression for ({names}) is rank-deficient "
            f"(condition number {cond:.3g} > {max_condition_number:.3g}); "
            "the record does not excite the platform enough"
        )
    theta, *_ = np.linalg.lstsq(x, rhs, rcond=None)
    residual = rhs - x @ theta
    covariance = _newey_west_covariance(x, residual, num_lags)
    return theta, covariance, float(np.sqrt(np.mean(residual**2))), cond


def identify_chi(
    t: np.ndarray,
    v_ref_p: np.ndarray,
    v_p: np.ndarray,
    filter_bandwidth_rad_s: float = 10.0,
    discard_s: float = 1.0,
    max_condition_number: float = 1e6,
) -> IdentificationResult:
    """Least-squares estimate of χ from a record of ``v_ref`` and ``v`` of the platform.

    State-variable filter and ordinary least squares per row, Newey–West standard
    errors (module docstring).

    Parameters
    ----------
    t : (N,) uniformly spaced sample times (s).
    v_ref_p : (N, 2) reference velocities [u_ref, ω_ref] (m/s, rad/s) sent to
        the platform's servos.
    v_p : (N, 2) measured platform velocities [u, ω] (m/s, rad/s).
    filter_bandwidth_rad_s : λ of ``F(s) = λ²/(s+λ)²`` (rad/s): above the platform's
        corner θ4/θ1, well below the noise of the record (docs/paper.md#identification).
    discard_s : initial stretch (s) left out of the regression (filter start-up).
    max_condition_number : refuse a regression whose column-normalized
        condition number exceeds this (insufficient excitation).

    Raises
    ------
    ValueError
        Naming the argument: mismatched lengths, non-increasing or non-uniform
        ``t``, too few samples, or a rank-deficient (non-exciting) record.
    """
    require_positive("filter_bandwidth_rad_s", filter_bandwidth_rad_s)
    require_nonnegative("discard_s", discard_s)
    require_positive("max_condition_number", max_condition_number)
    t, v_ref_p, v_p, dt, keep = _check_record(t, v_ref_p, v_p, discard_s)

    phi, rhs = _filtered_regression(v_ref_p, v_p, dt, filter_bandwidth_rad_s, keep)
    num_lags = max(1, math.ceil(6.0 / (filter_bandwidth_rad_s * dt)))
    chi = np.zeros(NUM_PARAMETERS)
    covariance = np.zeros((NUM_PARAMETERS, NUM_PARAMETERS))
    residual_rms = np.zeros(2)
    condition = 0.0
    for row, columns in enumerate((U_ROW_PARAMETERS, W_ROW_PARAMETERS)):
        x = phi[:, row, list(columns)]
        theta, cov, rms, cond = _fit_row(x, rhs[:, row], columns, max_condition_number, num_lags)
        chi[list(columns)] = theta
        covariance[np.ix_(columns, columns)] = cov
        residual_rms[row] = rms
        condition = max(condition, cond)
    return IdentificationResult(
        chi=chi,
        std_errors=np.sqrt(np.diag(covariance)),
        covariance=covariance,
        residual_rms=residual_rms,
        condition_number=float(condition),
        num_samples=int(np.count_nonzero(keep)),
        filter_bandwidth_rad_s=float(filter_bandwidth_rad_s),
    )
