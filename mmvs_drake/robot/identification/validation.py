"""Validation of an identified χ: open-loop simulation of the Martins model and its fit.

:func:`simulate_martins` integrates the platform's velocity model with some χ
(scipy); :func:`validate_fit` scores it on a recorded run
(:class:`~mmvs_drake.robot.identification.runs.ExcitationData`) by
:func:`fit_percent`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from mmvs_drake.robot.identification.runs import ExcitationData
from mmvs_drake.robot.martins import martins_accel, validate_chi


def simulate_martins(
    chi: np.ndarray,
    t: np.ndarray,
    v_ref_p_of_t,
    v0_p: np.ndarray | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> np.ndarray:
    """Platform velocities [u, ω] of the Martins model with parameters ``chi``.

    Parameters
    ----------
    chi : (6,) θ1 … θ6.
    t : (N,) increasing output times (s); the integration starts at ``t[0]``.
    v_ref_p_of_t : callable ``t (s) -> [u_ref, ω_ref]`` (m/s, rad/s).
    v0_p : (2,) initial [u, ω] at ``t[0]``; default rest.

    Returns
    -------
    (N, 2) [u, ω] at ``t`` (m/s, rad/s).
    """
    chi = validate_chi("chi", chi)
    t = np.asarray(t, dtype=float).reshape(-1)
    v0 = np.zeros(2) if v0_p is None else np.asarray(v0_p, dtype=float).reshape(2)

    def rhs(time: float, v: np.ndarray) -> np.ndarray:
        return martins_accel(chi, v, np.asarray(v_ref_p_of_t(time))[:2])

    solution = solve_ivp(
        rhs, (t[0], t[-1]), v0, t_eval=t, method="RK45", rtol=rtol, atol=atol, max_step=0.05
    )
    if not solution.success:
        raise RuntimeError(f"simulate_martins: integration failed: {solution.message}")
    return solution.y.T


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Fit ``100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖)`` (%) of a prediction ``ŷ`` of a signal ``y``.

    100 % is a perfect prediction, 0 % is no better than the mean ȳ; it can be
    negative. Equals ``100 (1 − NRMSE)``.
    """
    y = np.asarray(y, dtype=float).reshape(-1)
    y_hat = np.asarray(y_hat, dtype=float).reshape(-1)
    if y.size != y_hat.size:
        raise ValueError(f"y_hat must have the size of y ({y.size}), got {y_hat.size}")
    spread = float(np.linalg.norm(y - np.mean(y)))
    if spread == 0:
        raise ValueError("y must not be constant (the fit is undefined)")
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / spread)


@dataclass
class ValidationMetrics:
    """How well the Martins model with some χ predicts a recorded run.

    Attributes
    ----------
    fit_u_percent, fit_w_percent : fit ``100 (1 − ‖y − ŷ‖/‖y − ȳ‖)`` (%) of u and ω.
    nrmse : (2,) ``‖y − ŷ‖/‖y − ȳ‖`` of u and ω.
    rmse : (2,) RMS prediction errors of u (m/s) and ω (rad/s).
    v_p_predicted : (N, 2) the model's [u, ω].
    """

    fit_u_percent: float
    fit_w_percent: float
    nrmse: np.ndarray
    rmse: np.ndarray
    v_p_predicted: np.ndarray = field(repr=False)


def validate_fit(chi: np.ndarray, data: ExcitationData) -> ValidationMetrics:
    """Simulate the Martins model with ``chi`` on the input of ``data`` and score it.

    The model runs open loop (a pure simulation, not a one-step prediction)
    from the first measured ``[u, ω]`` of ``data`` with the recorded input
    (re-evaluated exactly when ``data.excitation`` is known, else linearly
    interpolated between samples), and is compared with the measured
    ``data.v_p_measured``. ``data`` should be a run not used to estimate
    ``chi`` (e.g. another seed).
    """
    chi = validate_chi("chi", chi)
    t = np.asarray(data.t, dtype=float)
    if data.excitation is not None:
        excitation = data.excitation

        def v_ref_p_of_t(time: float) -> np.ndarray:
            return excitation(time)[:2]
    else:
        v_ref = np.asarray(data.v_ref, dtype=float)

        def v_ref_p_of_t(time: float) -> np.ndarray:
            return np.array([np.interp(time, t, v_ref[:, 0]), np.interp(time, t, v_ref[:, 1])])

    y = np.asarray(data.v_p_measured, dtype=float)
    y_hat = simulate_martins(chi, t, v_ref_p_of_t, v0_p=y[0])
    error_norm = np.linalg.norm(y - y_hat, axis=0)
    spread = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return ValidationMetrics(
        fit_u_percent=fit_percent(y[:, 0], y_hat[:, 0]),
        fit_w_percent=fit_percent(y[:, 1], y_hat[:, 1]),
        nrmse=error_norm / spread,
        rmse=np.sqrt(np.mean((y - y_hat) ** 2, axis=0)),
        v_p_predicted=y_hat,
    )
