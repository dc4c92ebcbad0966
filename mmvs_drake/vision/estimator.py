"""α-β estimator of the target's position and velocity in W (the paper's ref. [24]).

Eq. (9) needs the target's velocity ʷṗ, which the paper estimates "by an α-β filter"
from the visual position of the target. Each axis of W (m, m/s) is filtered on its own,
with period ``T = 1/rate_hz``::

    predict:  x⁻ = x̂ + T v̂,   v⁻ = v̂
    correct:  x̂ = x⁻ + α (z − x⁻),   v̂ = v⁻ + (β/T)(z − x⁻)

- Track start: the first valid measurement sets p̂ = z, v̂ = 0. With
  ``growing_memory_start`` the gains are ``max(α, α_n)``, ``max(β, β_n)`` with the
  least-squares line fit's ``α_n = 2(2n+1)/((n+1)(n+2))``, ``β_n = 6/((n+1)(n+2))``
  for the (n+1)-th measurement.
- Invalid measurements (``valid`` = 0 or non-finite): the estimate coasts,
  ``p̂ += T v̂``, v̂ unchanged, ``coasting`` = 1. After ``max_coast_s`` of consecutive
  coasting the track is dropped: p̂ is NaN, v̂ = 0, and the next valid measurement
  starts a new track.
- Timing: a discrete update reads the values from before the updates of its instant,
  so ``offset_s`` places the estimator just after the camera's frame (the loop's
  stage, :mod:`mmvs_drake.control.timing`); its rate must equal the camera's.

The filter's properties are in docs/paper.md#alpha-beta-design. The paper's controller
derives α, β from the camera's noise and the target's manoeuvre (:func:`derived_gains`,
docs/paper.md#alpha-beta-noise); the defaults here are the fixed gains of Kalata's design
for Λ = 1/21 (α = 13/49, β = 2/49), the ablation.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mmvs_drake.checks import require_nonnegative, require_positive

# Layout of the discrete state.
_P = slice(0, 3)
_V = slice(3, 6)
_COASTING = 6
_INITIALIZED = 7
_COUNT = 8
_COASTED = 9
STATE_SIZE = 10

#: The fixed (hand-set) gains: Kalata's design for Λ = 1/21, 13/49 and 2/49 to 4 digits
#: (docs/paper.md#alpha-beta-design); the ablation of the derived ones.
FIXED_GAINS = (0.2653, 0.0408)


@dataclass
class AlphaBetaParams:
    """Gains and timing of the α-β estimator (design: docs/paper.md#alpha-beta-design).

    Attributes
    ----------
    alpha : position gain α, 0 < α ≤ 1 (the paper's controller derives it from the noise).
    beta : velocity gain β (velocity correction β/T per metre), 0 < β < 4 − 2α (derived
        with α).
    rate_hz : update rate (Hz); must equal the camera's frame rate.
    offset_s : time of the first update (s), 0 <= offset_s < 1/rate_hz; a small
        positive offset puts each update just after the camera's frame.
    growing_memory_start : start the track with least-squares (growing-memory)
        gains until they fall to α, β.
    max_coast_s : longest run of invalid measurements (s) the estimate coasts
        through; after it the track is dropped.
    """

    alpha: float = FIXED_GAINS[0]
    beta: float = FIXED_GAINS[1]
    rate_hz: float = 30.0
    offset_s: float = 0.001
    growing_memory_start: bool = True
    max_coast_s: float = 4.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "estimator") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_positive(f"{prefix}.alpha", self.alpha)
        if self.alpha > 1.0:
            raise ValueError(f"{prefix}.alpha must be <= 1, got {self.alpha!r}")
        require_positive(f"{prefix}.beta", self.beta)
        if self.beta >= 4.0 - 2.0 * self.alpha:
            raise ValueError(
                f"{prefix}.beta must be < 4 − 2·alpha = {4.0 - 2.0 * self.alpha} for stability, "
                f"got {self.beta!r}"
            )
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_nonnegative(f"{prefix}.offset_s", self.offset_s)
        if self.offset_s >= 1.0 / self.rate_hz:
            raise ValueError(
                f"{prefix}.offset_s must be < 1/rate_hz = {1.0 / self.rate_hz}, "
                f"got {self.offset_s!r}"
            )
        require_positive(f"{prefix}.max_coast_s", self.max_coast_s)
        if not isinstance(self.growing_memory_start, bool):
            raise ValueError(
                f"{prefix}.growing_memory_start must be a bool, got {self.growing_memory_start!r}"
            )

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


def alpha_beta_step(
    x: np.ndarray, v: np.ndarray, z: np.ndarray, T: float, alpha: float, beta: float
) -> tuple[np.ndarray, np.ndarray]:
    """One α-β update (predict then correct) of position x and velocity v with measurement z.

    Works per component on arrays of any (equal) shape. Units: x, z in m,
    v in m/s, T in s.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    x_pred = x + T * v
    residual = np.asarray(z, dtype=float) - x_pred
    return x_pred + alpha * residual, v + (beta / T) * residual


def alpha_beta_predict(x: np.ndarray, v: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Coasting: the prediction ``x + T v`` with v unchanged."""
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    return x + T * v, v.copy()


def growing_memory_gains(n: int) -> tuple[float, float]:
    """Gains that make the (n+1)-th measurement's update the least-squares line fit.

    ``α_n = 2(2n+1)/((n+1)(n+2))``, ``β_n = 6/((n+1)(n+2))``, n >= 1 (n = 1:
    the second measurement, α = β = 1, velocity from the two points).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    d = (n + 1.0) * (n + 2.0)
    return 2.0 * (2.0 * n + 1.0) / d, 6.0 / d


def kalata_gains(tracking_index: float) -> tuple[float, float]:
    """Steady-state α-β gains of Kalata's tracking index ``Λ = σ_a T²/σ_n``.

    They are the steady Kalman gains ``[α, β/T]`` of the piecewise-constant
    white acceleration model (σ_a: acceleration std, σ_n: measurement std)::

        r = (4 + Λ − sqrt(8Λ + Λ²)) / 4,   α = 1 − r²,   β = 2(2 − α) − 4 sqrt(1 − α)
    """
    require_positive("tracking_index", tracking_index)
    lam = float(tracking_index)
    r = (4.0 + lam - np.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    return alpha, 2.0 * (2.0 - alpha) - 4.0 * np.sqrt(1.0 - alpha)


def tracking_index(accel_std_mps2: float, noise_std_m: float, period_s: float) -> float:
    """Kalata's tracking index ``Λ = σ_w T² / σ_v`` of a target whose acceleration is white
    and piecewise constant over each period, of std ``accel_std_mps2`` (σ_w), measured every
    ``period_s`` (T) with noise of std ``noise_std_m`` (σ_v)."""
    require_positive("accel_std_mps2", accel_std_mps2)
    require_positive("noise_std_m", noise_std_m)
    require_positive("period_s", period_s)
    return float(accel_std_mps2) * float(period_s) ** 2 / float(noise_std_m)


def derived_gains(
    accel_std_mps2: float, noise_std_m: float, period_s: float
) -> tuple[float, float]:
    """The α-β gains of the steady-state Kalman filter for that target and noise:
    :func:`kalata_gains` of :func:`tracking_index` (docs/paper.md#alpha-beta-noise)."""
    return kalata_gains(tracking_index(accel_std_mps2, noise_std_m, period_s))


def noise_variance_ratios(alpha: float, beta: float, T: float) -> tuple[float, float]:
    """Steady ``(σ_x²/σ², σ_v²/σ²)`` of the estimates under white noise σ² (σ_v²/σ² in 1/s²)."""
    d = alpha * (4.0 - 2.0 * alpha - beta)
    return (2.0 * alpha**2 + 2.0 * beta - 3.0 * alpha * beta) / d, 2.0 * beta**2 / (T * T * d)


def acceleration_lag(alpha: float, beta: float, T: float, a: float) -> tuple[float, float]:
    """Steady ``(x − x̂, ẋ − v̂)`` after the update for a constant acceleration a (m/s²)."""
    return a * T * T * (1.0 - alpha) / beta, a * T * (alpha / beta - 0.5)


def estimator_update(state: np.ndarray, z: np.ndarray, valid: bool, params: AlphaBetaParams):
    """Next discrete state of :class:`AlphaBetaEstimator` (see the module docstring).

    ``state`` = [p̂ (3), v̂ (3), coasting, initialized, number of valid
    measurements used, number of consecutive coasted updates]; returns a new
    array. A track coasted for more than ``max_coast_s`` is dropped
    (initialized = 0, v̂ = 0).
    """
    s = np.array(state, dtype=float)
    z = np.asarray(z, dtype=float).reshape(3)
    T = params.period_s
    valid = bool(valid) and bool(np.all(np.isfinite(z)))
    initialized = s[_INITIALIZED] > 0.5
    if not valid:
        s[_COASTING] = 1.0
        if initialized:
            s[_COASTED] += 1.0
            s[_P], s[_V] = alpha_beta_predict(s[_P], s[_V], T)
            if s[_COASTED] * T > params.max_coast_s * (1.0 + 1e-9):
                s[_V], s[_INITIALIZED], s[_COUNT] = 0.0, 0.0, 0.0
        return s
    s[_COASTED] = 0.0
    if not initialized:
        s[_P], s[_V] = z, 0.0
        s[_INITIALIZED], s[_COUNT] = 1.0, 1.0
    else:
        alpha, beta = params.alpha, params.beta
        if params.growing_memory_start:
            alpha_n, beta_n = growing_memory_gains(int(s[_COUNT]))
            alpha, beta = max(alpha, alpha_n), max(beta, beta_n)
        s[_P], s[_V] = alpha_beta_step(s[_P], s[_V], z, T, alpha, beta)
        s[_COUNT] += 1.0
    s[_COASTING] = 0.0
    return s


class AlphaBetaEstimator(LeafSystem):
    """Discrete α-β estimator of the target's position and velocity in W.

    Input ports
    -----------
    p_W_measured : (3) measured target position in W (m), e.g. the
        ``target_p_W`` output of ``TargetReconstructor``.
    valid : (1) 1.0 if the measurement is valid.

    Output ports (functions of the discrete state only)
    ------------
    p_W_hat : (3) estimated position (m); NaN before the first valid measurement.
    v_W_hat : (3) estimated velocity (m/s); 0 before the first valid measurement.
    coasting : (1) 1.0 while the last update had no valid measurement (or none
        has come yet), else 0.0.

    p_W_hat is NaN again (and v_W_hat 0) once a coast has lasted more than
    ``max_coast_s`` (the track is dropped).

    Discrete state (one group, size 10): [p̂ (3), v̂ (3), coasting, initialized,
    number of valid measurements used, consecutive coasted updates], updated
    periodically at ``rate_hz`` with offset ``offset_s``.
    """

    def __init__(self, params: AlphaBetaParams | None = None):
        super().__init__()
        self._params = params if params is not None else AlphaBetaParams()
        self._params.validate()
        self._z_port = self.DeclareVectorInputPort("p_W_measured", 3)
        self._valid_port = self.DeclareVectorInputPort("valid", 1)
        x0 = np.zeros(STATE_SIZE)
        x0[_COASTING] = 1.0
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._params.period_s, self._params.offset_s, self._update
        )
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort("p_W_hat", 3, self._calc_p, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("v_W_hat", 3, self._calc_v, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "coasting", 1, self._calc_coasting, prerequisites_of_calc=state_only
        )

    @property
    def params(self) -> AlphaBetaParams:
        return self._params

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        s = context.get_discrete_state(self._state).get_value()
        valid = self._valid_port.Eval(context)[0] > 0.5
        discrete_state.set_value(
            self._state, estimator_update(s, self._z_port.Eval(context), valid, self._params)
        )

    def _s(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _calc_p(self, context: Context, output: BasicVector) -> None:
        s = self._s(context)
        output.SetFromVector(s[_P] if s[_INITIALIZED] > 0.5 else np.full(3, np.nan))

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._s(context)[_V])

    def _calc_coasting(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._s(context)[_COASTING])
