"""Identification of the Martins parameters χ of the platform from an excitation run.

The platform's velocity-input model (``mmvs_drake.robot.martins``) is linear in
χ = [θ1 … θ6]::

    u_ref = θ1 u̇ − θ3 ω² + θ4 u
    ω_ref = θ2 ω̇ + θ5 u ω + θ6 ω            i.e.  v_ref = Φ(v̇, v) χ

so χ follows from a record of ``v_ref`` and ``v = [u, ω]`` by linear least
squares, as Martins et al. (2008) identified their Pioneers. The
accelerations are never obtained by differencing the (noisy) velocities.
Both sides of the regression are passed through the same stable low-pass
filter ``F(s) = λ² / (s + λ)²`` (the *state-variable filter* of continuous-time
identification, Young 1981; Garnier & Wang 2008). Its realization::

    ż₁ = z₂,   ż₂ = λ² (y − z₁) − 2 λ z₂        →   z₁ = F[y],  z₂ = s F[y] = F[ẏ]

gives the filtered signal and, exactly, the filtered derivative. Because the
model is linear in χ and F is linear and time-invariant, the filtered
regression holds exactly::

    F[u_ref] = θ1 F[u̇] − θ3 F[ω²] + θ4 F[u]
    F[ω_ref] = θ2 F[ω̇] + θ5 F[u ω] + θ6 F[ω]

where the products ``ω²`` and ``u ω`` are formed first and then filtered as
signals (``F[ω²] ≠ F[ω]²``). The filter runs on the samples with its exact
discretization for inputs linear between samples (first-order hold), so its
only error is that of the linear interpolation of the sampled signals. The
initial condition of the filter is the steady state of the first sample, which
is exact for a record that starts at rest (the excitation of this module ramps
in from zero); the first ``discard_s`` seconds are dropped anyway.

The two rows share no parameter: (θ1, θ3, θ4) come from the ``u`` row and
(θ2, θ5, θ6) from the ``ω`` row, each an ordinary least-squares problem. The
standard errors are heteroscedasticity- and autocorrelation-consistent
(Newey–West, Bartlett kernel, ``⌈6/(λ dt)⌉`` lags, about the filter's memory):
filtering colours the residuals, so the plain OLS formula σ² (ΦᵀΦ)⁻¹ would
understate them (by 2–3 times with the defaults). Measurement noise on
``u, ω`` also enters the regressors, which biases least squares towards zero by about
var(filtered noise) / var(filtered signal) (errors in variables); with the
default λ = 10 rad/s, σ_u = 5 mm/s and σ_ω = 0.01 rad/s on the default
excitation this is of order 0.1 %, below the standard errors of a 60 s run,
and no correction is applied.

Choice of λ: the regression holds for any λ; λ weights the frequencies of the
fit. Higher λ passes more of the derivative's noise (its variance grows as
λ³), lower λ discounts the fast part of the response that fixes θ1, θ2. On the
multibody robot the validation fit varies by < 1 % for λ from 3 to 40 rad/s.

Structure: a plain numpy core (:func:`excitation_signal`, :func:`identify_chi`,
:func:`simulate_martins`, :func:`fit_percent`), a Drake shell
(:class:`ExcitationSource`, :func:`run_excitation`), and the command
``python -m mmvs_drake.robot.identification`` that identifies χ of the
multibody plant and writes ``mmvs_drake/robot/data/chi_identified.yaml``.
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from mmvs_drake.checks import require_nonnegative, require_positive, require_size
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.martins import NUM_PARAMETERS, martins_accel, validate_chi
from mmvs_drake.robot.plants import RobotConfig, add_robot
from mmvs_drake.robot.reduced_plant import ReducedPlantParams

#: Where ``main`` writes the identified χ (read by scenarios and
#: ``ReducedPlantParams.chi_file``).
CHI_IDENTIFIED_PATH = Path(__file__).resolve().parents[2] / "models/mobile_manipulator_chi.yaml"

#: Names of θ1 … θ6 in reports.
PARAMETER_NAMES = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6")

#: Indices of the parameters identified from the u row and from the ω row.
U_ROW_PARAMETERS = (0, 2, 3)
W_ROW_PARAMETERS = (1, 4, 5)

NUM_Q = 6
NUM_V = 5

METHOD = "state-variable-filter least squares"


# ---------------------------------------------------------------------------
# Excitation (numpy)
# ---------------------------------------------------------------------------


@dataclass
class ExcitationParams:
    """A periodic multisine excitation for the platform's ``[u_ref, ω_ref]``.

    ``u_ref`` and ``ω_ref`` are each a sum of ``num_sines`` sinusoids at
    distinct harmonics of ``base_frequency_hz`` in [``base_frequency_hz``,
    ``max_frequency_hz``], the two channels on disjoint harmonics (so they are
    uncorrelated), with seeded random phases. Each channel is scaled so its
    peak over one period is its amplitude, then multiplied by a smooth ramp
    ``(1 − cos(π t / ramp_s)) / 2`` over the first ``ramp_s`` seconds, so the
    record starts at rest. The arm joint references are 0.

    Attributes
    ----------
    u_amplitude_m_s : float
        Peak |u_ref| (m/s). Default 0.5, inside the Pioneer 3AT's 0.7 m/s.
    w_amplitude_rad_s : float
        Peak |ω_ref| (rad/s). Default 1.5, inside the Pioneer 3AT's 2.4 rad/s.
    base_frequency_hz : float
        Fundamental f₀ (Hz); the signal has period 1/f₀. Default 0.05 (20 s).
    max_frequency_hz : float
        Highest harmonic (Hz). Default 1.2, about 2–4 times the corner
        frequency θ4/(2π θ1) of the published Pioneer sets.
    num_sines : int
        Sinusoids per channel. Default 6.
    ramp_s : float
        Duration of the start-up ramp (s). Default 2.
    """

    u_amplitude_m_s: float = 0.5
    w_amplitude_rad_s: float = 1.5
    base_frequency_hz: float = 0.05
    max_frequency_hz: float = 1.2
    num_sines: int = 6
    ramp_s: float = 2.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "excitation") -> None:
        """Raise ``ValueError`` naming the offending field."""
        require_positive(f"{prefix}.u_amplitude_m_s", self.u_amplitude_m_s)
        require_positive(f"{prefix}.w_amplitude_rad_s", self.w_amplitude_rad_s)
        require_positive(f"{prefix}.base_frequency_hz", self.base_frequency_hz)
        require_positive(f"{prefix}.max_frequency_hz", self.max_frequency_hz)
        require_nonnegative(f"{prefix}.ramp_s", self.ramp_s)
        if int(self.num_sines) != self.num_sines or self.num_sines < 1:
            raise ValueError(f"{prefix}.num_sines must be an integer >= 1, got {self.num_sines!r}")
        num_harmonics = math.floor(self.max_frequency_hz / self.base_frequency_hz + 1e-9)
        if num_harmonics < 2 * self.num_sines:
            raise ValueError(
                f"{prefix}.num_sines: 2 × {self.num_sines} sinusoids need at least as many "
                f"harmonics of base_frequency_hz up to max_frequency_hz, got {num_harmonics}"
            )


@dataclass(frozen=True)
class _Multisine:
    """Harmonic numbers, amplitudes and phases of one excitation channel."""

    frequencies_hz: np.ndarray
    phases_rad: np.ndarray
    amplitude: float

    def __call__(self, t: np.ndarray) -> np.ndarray:
        arg = 2 * np.pi * np.multiply.outer(t, self.frequencies_hz) + self.phases_rad
        return self.amplitude * np.sin(arg).sum(axis=-1)


def _multisines(seed: int, params: ExcitationParams) -> tuple[_Multisine, _Multisine]:
    """The seeded multisines of u_ref and ω_ref, each scaled to its peak amplitude."""
    rng = np.random.default_rng(seed)
    f0 = params.base_frequency_hz
    num_harmonics = math.floor(params.max_frequency_hz / f0 + 1e-9)
    harmonics = rng.permutation(np.arange(1, num_harmonics + 1))
    channels = []
    for k, amplitude in enumerate((params.u_amplitude_m_s, params.w_amplitude_rad_s)):
        n = params.num_sines
        freqs = np.sort(harmonics[k * n : (k + 1) * n]) * f0
        phases = rng.uniform(0.0, 2 * np.pi, n)
        unit = _Multisine(freqs, phases, 1.0)
        # Peak over one period on a grid 50× finer than the highest frequency;
        # between grid points a sinusoid can exceed the grid peak by at most
        # 1 − cos(π/50) ≈ 0.2 %, which the 1 % margin covers.
        grid = np.arange(0.0, 1.0 / f0, 1.0 / (50.0 * freqs[-1]))
        peak = float(np.max(np.abs(unit(grid))))
        channels.append(_Multisine(freqs, phases, amplitude / (1.01 * peak)))
    return channels[0], channels[1]


def _ramp(t: np.ndarray, ramp_s: float) -> np.ndarray:
    """Smooth start-up ramp (1 − cos(π t / ramp_s)) / 2, then 1."""
    if ramp_s <= 0:
        return np.ones_like(t)
    s = np.clip(t / ramp_s, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


class Excitation:
    """The excitation ``v_ref(t)`` of one seed, as a callable (see :class:`ExcitationParams`).

    Construction draws the harmonics and phases and scales the channels once;
    calls are cheap. ``Excitation(seed, params)(t)`` equals
    ``excitation_signal(t, seed, params)``.
    """

    def __init__(self, seed: int, params: ExcitationParams | None = None):
        self.seed = int(seed)
        self.params = params if params is not None else ExcitationParams()
        self.params.validate()
        self._u_sine, self._w_sine = _multisines(self.seed, self.params)

    @property
    def frequencies_hz(self) -> tuple[np.ndarray, np.ndarray]:
        """Frequencies (Hz) of the sinusoids of u_ref and of ω_ref."""
        return self._u_sine.frequencies_hz.copy(), self._w_sine.frequencies_hz.copy()

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """(5,) or (N, 5) ``v_ref`` at time(s) ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        ramp = _ramp(t, self.params.ramp_s)
        out = np.zeros((*t.shape, NUM_V))
        out[..., 0] = ramp * self._u_sine(t)
        out[..., 1] = ramp * self._w_sine(t)
        return out


def excitation_signal(
    t: float | np.ndarray, seed: int, params: ExcitationParams | None = None
) -> np.ndarray:
    """Persistently exciting velocity reference ``v_ref(t)`` (see :class:`ExcitationParams`).

    Parameters
    ----------
    t : float or (N,) time (s) from the start of the run, ≥ 0.
    seed : seed of the harmonic allotment and of the phases.
    params : the excitation's shape; default ``ExcitationParams()``.

    Returns
    -------
    (5,) or (N, 5) ``[u_ref (m/s), ω_ref (rad/s), 0, 0, 0]``; the arm joints are
    held at zero rate. ``|u_ref| ≤ u_amplitude_m_s`` and
    ``|ω_ref| ≤ w_amplitude_rad_s`` everywhere.
    """
    return Excitation(seed, params)(t)


# ---------------------------------------------------------------------------
# State-variable filter and least squares (numpy)
# ---------------------------------------------------------------------------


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


def identify_chi(
    t: np.ndarray,
    v_ref_p: np.ndarray,
    v_p: np.ndarray,
    filter_bandwidth_rad_s: float = 10.0,
    discard_s: float = 1.0,
    max_condition_number: float = 1e6,
) -> IdentificationResult:
    """Least-squares estimate of χ from a record of ``v_ref`` and ``v`` of the platform.

    See the module docstring for the method (state-variable filter + ordinary
    least squares per row, Newey–West standard errors).

    Parameters
    ----------
    t : (N,) uniformly spaced sample times (s).
    v_ref_p : (N, 2) reference velocities [u_ref, ω_ref] (m/s, rad/s) sent to
        the platform's servos.
    v_p : (N, 2) measured platform velocities [u, ω] (m/s, rad/s).
    filter_bandwidth_rad_s : λ of ``F(s) = λ²/(s+λ)²`` (rad/s). Default 10:
        above the platform's corner θ4/θ1 ≈ 2–4 rad/s, well below the noise of
        a 100 Hz record.
    discard_s : initial stretch (s) left out of the regression (filter start-up).
    max_condition_number : refuse a regression whose column-normalized
        condition number exceeds this (insufficient excitation).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ValueError
        Naming the argument: mismatched lengths, non-increasing or non-uniform
        ``t``, too few samples, or a rank-deficient (non-exciting) record.
    """
    require_positive("filter_bandwidth_rad_s", filter_bandwidth_rad_s)
    require_nonnegative("discard_s", discard_s)
    require_positive("max_condition_number", max_condition_number)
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

    u, w = v_p[:, 0], v_p[:, 1]
    signals = np.column_stack([u, w, w * w, u * w, v_ref_p[:, 0], v_ref_p[:, 1]])
    y_f, dy_f = state_variable_filter(signals, dt, filter_bandwidth_rad_s)
    y_f, dy_f = y_f[keep], dy_f[keep]
    phi = regressor_from_signals(dy_f[:, 0:2], y_f[:, 0:2], y_f[:, 2], y_f[:, 3])
    rhs = y_f[:, 4:6]

    num_lags = max(1, math.ceil(6.0 / (filter_bandwidth_rad_s * dt)))
    chi = np.zeros(NUM_PARAMETERS)
    covariance = np.zeros((NUM_PARAMETERS, NUM_PARAMETERS))
    residual_rms = np.zeros(2)
    condition = 0.0
    for row, columns in enumerate((U_ROW_PARAMETERS, W_ROW_PARAMETERS)):
        x = phi[:, row, list(columns)]
        norms = np.linalg.norm(x, axis=0)
        singular = np.linalg.svd(x / np.where(norms > 0, norms, 1.0), compute_uv=False)
        cond = math.inf if singular[-1] <= 0 or np.any(norms == 0) else singular[0] / singular[-1]
        if not cond <= max_condition_number:
            names = ", ".join(PARAMETER_NAMES[c] for c in columns)
            raise ValueError(
                f"v_p, v_ref_p: the regression for ({names}) is rank-deficient "
                f"(condition number {cond:.3g} > {max_condition_number:.3g}); "
                "the record does not excite the platform enough"
            )
        condition = max(condition, cond)
        theta, *_ = np.linalg.lstsq(x, rhs[:, row], rcond=None)
        residual = rhs[:, row] - x @ theta
        chi[list(columns)] = theta
        covariance[np.ix_(columns, columns)] = _newey_west_covariance(x, residual, num_lags)
        residual_rms[row] = float(np.sqrt(np.mean(residual**2)))
    return IdentificationResult(
        chi=chi,
        std_errors=np.sqrt(np.diag(covariance)),
        covariance=covariance,
        residual_rms=residual_rms,
        condition_number=float(condition),
        num_samples=int(np.count_nonzero(keep)),
        filter_bandwidth_rad_s=float(filter_bandwidth_rad_s),
    )


# ---------------------------------------------------------------------------
# Simulation of the identified model and fit figures (numpy / scipy)
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# Drake shell: the excitation source and the excitation run
# ---------------------------------------------------------------------------


class ExcitationSource(LeafSystem):
    """Source of the excitation velocity reference (a function of time only).

    Ports
    -----
    output ``v_ref`` (5): ``[u_ref, ω_ref, 0, 0, 0]`` (m/s, rad/s) of
    :class:`Excitation` at the context's time.
    """

    def __init__(self, excitation: Excitation):
        super().__init__()
        self._excitation = excitation
        self.DeclareVectorOutputPort(
            "v_ref", NUM_V, self._calc_v_ref, prerequisites_of_calc={self.time_ticket()}
        )

    def _calc_v_ref(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._excitation(context.get_time()))


@dataclass
class ExcitationData:
    """The record of an excitation run (:func:`run_excitation`).

    Attributes
    ----------
    t : (N,) sample times (s), uniformly spaced, from 0.
    v_ref : (N, 5) the reference sent to the robot ``[u_ref, ω_ref, θ̇ref…]``.
    q : (N, 6) ``[x, y, ψ, θ1, θ2, θ3]`` (m, rad).
    v : (N, 5) the true ``[u, ω, θ̇1, θ̇2, θ̇3]`` (m/s, rad/s).
    v_p_measured : (N, 2) ``[u, ω]`` as measured: the true ones plus seeded
        Gaussian noise of standard deviations ``noise_std``.
    plant : "multibody" or "reduced".
    seed : seed of the excitation (the noise uses ``seed + 1_000_003``).
    noise_std : (σ_u m/s, σ_ω rad/s).
    excitation : the input, to re-evaluate it between samples.
    """

    t: np.ndarray
    v_ref: np.ndarray
    q: np.ndarray
    v: np.ndarray
    v_p_measured: np.ndarray
    plant: str
    seed: int
    noise_std: tuple[float, float]
    excitation: Excitation | None = field(default=None, repr=False)

    @property
    def duration_s(self) -> float:
        """Length of the record (s)."""
        return float(self.t[-1] - self.t[0])


#: Offset between an excitation's seed and its measurement-noise seed.
NOISE_SEED_OFFSET = 1_000_003


def add_measurement_noise(v_p: np.ndarray, noise_std: Sequence[float], seed: int) -> np.ndarray:
    """``v_p`` (N, 2) plus seeded zero-mean Gaussian noise of std ``noise_std`` = (σ_u, σ_ω)."""
    sigma = np.asarray(noise_std, dtype=float).reshape(-1)
    if sigma.size != 2 or np.any(~np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError(f"noise_std must be two finite values >= 0, got {list(sigma)}")
    rng = np.random.default_rng(seed)
    return np.asarray(v_p, dtype=float) + rng.standard_normal(np.shape(v_p)) * sigma


def run_excitation(
    config_or_plant_name: RobotConfig | str,
    duration_s: float,
    seed: int,
    noise_std: Sequence[float] = (0.0, 0.0),
    excitation_params: ExcitationParams | None = None,
    sample_period_s: float = 0.01,
    q0: Sequence[float] | None = None,
) -> ExcitationData:
    """Drive a robot plant with the excitation of ``seed`` and log ``v_ref``, ``q``, ``v``.

    The plant is built by ``mmvs_drake.robot.plants.add_robot`` from a
    :class:`~mmvs_drake.robot.plants.RobotConfig` or a plant name
    (``"multibody"``, ``"reduced"``: default parameters), starts at rest at
    ``q0`` and runs for ``duration_s`` (s) under :class:`ExcitationSource`;
    :func:`~pydrake.systems.primitives.LogVectorOutput` samples every
    ``sample_period_s`` (s). The reduced (continuous) plant is integrated with
    Drake's default error-controlled integrator at accuracy 1e-8.

    Parameters
    ----------
    config_or_plant_name : the plant (config or name).
    duration_s : simulated time (s).
    seed : seed of the excitation; the measurement noise is seeded with
        ``seed + NOISE_SEED_OFFSET``.
    noise_std : (σ_u m/s, σ_ω rad/s) of the Gaussian noise added to the logged
        ``[u, ω]`` in ``v_p_measured``.
    excitation_params : shape of the excitation (default ``ExcitationParams()``).
    sample_period_s : logging period (s).
    q0 : initial ``[x, y, ψ, θ1, θ2, θ3]``; default the origin with the arm at
        its manipulability-optimal posture θd (``RobotKinematics.optimal_arm_angles``),
        the posture it holds while tracking.
    """
    if isinstance(config_or_plant_name, str):
        config = RobotConfig(plant=config_or_plant_name)
    else:
        config = config_or_plant_name
    config.validate()
    require_positive("duration_s", duration_s)
    require_positive("sample_period_s", sample_period_s)
    if duration_s < 2 * sample_period_s:
        raise ValueError(
            f"duration_s must be at least 2 sample periods ({2 * sample_period_s} s), "
            f"got {duration_s}"
        )
    noise_std = tuple(float(s) for s in noise_std)
    if len(noise_std) != 2 or any(not np.isfinite(s) or s < 0 for s in noise_std):
        raise ValueError(f"noise_std must be two finite values >= 0, got {list(noise_std)}")
    if q0 is None:
        q0 = np.concatenate([np.zeros(3), RobotKinematics().optimal_arm_angles()])
    q0 = require_size("q0", q0, NUM_Q)

    excitation = Excitation(seed, excitation_params)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = add_robot(builder, scene_graph, config)
    source = builder.AddSystem(ExcitationSource(excitation))
    source.set_name("excitation")
    builder.Connect(source.GetOutputPort("v_ref"), robot.v_ref)
    v_ref_log = LogVectorOutput(source.GetOutputPort("v_ref"), builder, sample_period_s)
    q_log = LogVectorOutput(robot.q, builder, sample_period_s)
    v_log = LogVectorOutput(robot.v, builder, sample_period_s)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    if config.plant == "reduced":
        simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    robot.set_initial_state(context, q0, np.zeros(NUM_V))
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)

    t = v_log.FindLog(context).sample_times().copy()
    v = v_log.FindLog(context).data().T.copy()
    v_ref = v_ref_log.FindLog(context).data().T.copy()
    q = q_log.FindLog(context).data().T.copy()
    v_p_measured = v[:, :2].copy()
    if any(s > 0 for s in noise_std):
        v_p_measured = add_measurement_noise(v_p_measured, noise_std, seed + NOISE_SEED_OFFSET)
    return ExcitationData(
        t=t,
        v_ref=v_ref,
        q=q,
        v=v,
        v_p_measured=v_p_measured,
        plant=config.plant,
        seed=int(seed),
        noise_std=noise_std,
        excitation=excitation,
    )


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# Command line: identify χ of the multibody robot
# ---------------------------------------------------------------------------


def chi_yaml_text(
    chi: np.ndarray,
    duration_s: float,
    seed: int,
    fit_u_percent: float,
    fit_w_percent: float,
    date: str,
    comment_lines: Sequence[str] = (),
) -> str:
    """The text of ``chi_identified.yaml``: ``chi`` and the metadata keys, comments first."""
    chi = validate_chi("chi", chi)
    mapping = {
        "chi": [float(f"{c:.6g}") for c in chi],
        "method": METHOD,
        "duration": float(duration_s),
        "seed": int(seed),
        "fit_u_percent": round(float(fit_u_percent), 2),
        "fit_w_percent": round(float(fit_w_percent), 2),
        "date": str(date),
    }
    header = "".join(f"# {line}\n" if line else "#\n" for line in comment_lines)
    return header + yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None)


def _format_row(name: str, values: Sequence[float], fmt: str = "{:>11.5g}") -> str:
    return f"{name:<22}" + "".join(fmt.format(float(x)) for x in values)


def main(argv: Sequence[str] | None = None) -> int:
    """Identify χ of the multibody robot, validate it on another run, write the YAML."""
    parser = argparse.ArgumentParser(
        prog="python -m mmvs_drake.robot.identification",
        description=(
            "Identify the Martins parameters χ of the MULTIBODY robot from an excitation run "
            "(state-variable-filter least squares), validate them on a run with another seed "
            "and write them to a YAML file."
        ),
    )
    parser.add_argument("--duration", type=float, default=90.0, help="excitation run, s")
    parser.add_argument("--seed", type=int, default=1, help="seed of the excitation run")
    parser.add_argument(
        "--validation-duration", type=float, default=40.0, help="validation run, s"
    )
    parser.add_argument("--validation-seed", type=int, default=2, help="seed of the validation")
    parser.add_argument("--noise-std-u", type=float, default=0.0, help="noise on u, m/s")
    parser.add_argument("--noise-std-w", type=float, default=0.0, help="noise on ω, rad/s")
    parser.add_argument(
        "--filter-bandwidth", type=float, default=10.0, help="λ of the state-variable filter"
    )
    parser.add_argument("--out", type=Path, default=CHI_IDENTIFIED_PATH, help="YAML file to write")
    args = parser.parse_args(argv)
    if args.seed == args.validation_seed:
        parser.error("--validation-seed must differ from --seed (the validation must be new data)")
    noise = (args.noise_std_u, args.noise_std_w)

    print(f"excitation run: multibody plant, {args.duration:g} s, seed {args.seed}")
    data = run_excitation("multibody", args.duration, args.seed, noise_std=noise)
    result = identify_chi(
        data.t, data.v_ref[:, :2], data.v_p_measured, filter_bandwidth_rad_s=args.filter_bandwidth
    )
    print(
        f"validation run: multibody plant, {args.validation_duration:g} s, "
        f"seed {args.validation_seed}"
    )
    validation = run_excitation(
        "multibody", args.validation_duration, args.validation_seed, noise_std=noise
    )
    metrics = validate_fit(result.chi, validation)
    published = validate_fit(ReducedPlantParams().chi_vector(), validation)

    print()
    print(_format_row("", [], "") + "".join(f"{n:>11}" for n in PARAMETER_NAMES))
    print(_format_row("chi", result.chi))
    print(_format_row("std error", result.std_errors))
    print(_format_row("relative std error", result.std_errors / np.abs(result.chi), "{:>11.2%}"))
    print(
        f"condition number {result.condition_number:.3g}, residual rms "
        f"u {result.residual_rms[0]:.3g} m/s, ω {result.residual_rms[1]:.3g} rad/s, "
        f"{result.num_samples} samples"
    )
    print(
        f"validation fit: u {metrics.fit_u_percent:.2f} %, ω {metrics.fit_w_percent:.2f} % "
        f"(rmse {metrics.rmse[0]:.3g} m/s, {metrics.rmse[1]:.3g} rad/s)"
    )
    print(
        f"default reduced-plant χ on the same run: u {published.fit_u_percent:.2f} %, "
        f"ω {published.fit_w_percent:.2f} %"
    )

    command = "python -m mmvs_drake.robot.identification " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    comments = [
        "Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot (mmvs_drake.robot.",
        "multibody_plant with default parameters), identified by",
        "mmvs_drake.robot.identification. Generated file: regenerate, do not edit.",
        f"command: {command.strip()}",
        f"filter bandwidth λ = {result.filter_bandwidth_rad_s:g} rad/s, "
        f"noise std (u, ω) = {noise}",
        "std errors (Newey-West): " + ", ".join(f"{s:.3g}" for s in result.std_errors),
        f"condition number {result.condition_number:.3g}",
        f"validation: seed {args.validation_seed}, {args.validation_duration:g} s "
        "(fit_*_percent are on this run)",
    ]
    text = chi_yaml_text(
        result.chi,
        args.duration,
        args.seed,
        metrics.fit_u_percent,
        metrics.fit_w_percent,
        datetime.date.today().isoformat(),
        comments,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
