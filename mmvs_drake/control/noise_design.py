"""The paper's controller's settings that follow from the camera's noise: the α-β gains and
the adaptation's dead zone (docs/paper.md#noise-design).

From what the station states (no ground truth): the camera's pixel noise σ (its data
sheet's ``noise_std_px``), its focal length f, the markers' separation Δh, the task's ξd
(so the depth the loop settles at, ``z_d = f Δh / (v2d − v1d)``), the frame period T and
the largest acceleration a_max of the target's model:

1. the noise of the reconstructed target point at z_d, along the line of sight and across
   it: ``σ_∥ = √2 z² σ / (f Δh)``, ``σ_⊥ = z σ / (√2 f)``
   (:func:`~mmvs_drake.vision.reconstruction.target_point_noise_std_m`);
2. the α-β gains of the steady Kalman filter of a target whose acceleration is white of
   std ``σ_w = a_max / manoeuvre_sigmas`` (a_max its 3σ bound), measured with the noise
   of its noisiest axis, σ_∥ (:func:`~mmvs_drake.vision.estimator.derived_gains`; every
   axis of W takes them);
3. the noise those gains leave on the velocity estimate, ``σ_v̂ = √r_v σ`` per direction
   (:func:`~mmvs_drake.vision.estimator.noise_variance_ratios`), and on the kinematic
   command of each compensated channel, the feed-forward's and the feedback's together
   (:func:`command_noise_std`);
4. the dead zone of each compensated channel, ``δ = κ ε a σ_(v_c) / K_v``: κ standard
   deviations of the ṽ that the command's noise drives through a relative model error ε
   (eq. 21 for noise slower than the velocity loop, a the channel's pole in the model;
   :func:`dead_zone_width`).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import math
from dataclasses import dataclass

import numpy as np

from mmvs_drake.checks import require_in, require_positive
from mmvs_drake.vision.estimator import FIXED_GAINS, derived_gains, noise_variance_ratios
from mmvs_drake.vision.reconstruction import target_point_noise_std_m

#: ``NoiseDesign.estimator_gains``: derived by Kalata's rule, or the fixed ones (ablation).
ESTIMATOR_GAINS = ("kalata", "fixed")


@dataclass
class NoiseDesign:
    """How the controller derives its noise-dependent settings (module docstring).

    Attributes
    ----------
    estimator_gains : ``"kalata"`` (α, β derived from the noise and the target's manoeuvre)
        or ``"fixed"`` (the hand-set :data:`~mmvs_drake.vision.estimator.FIXED_GAINS`: the
        ablation).
    manoeuvre_sigmas : a_max / σ_w, the target's largest acceleration in standard
        deviations of the white acceleration of the tracker's model (3: a_max is its 3σ
        bound; > 0).
    dead_zone : give the adaptation its dead zone (false: the paper's law, the ablation).
    dead_zone_sigmas : κ, the zone's half-width in standard deviations of the ṽ that the
        command's noise drives (> 0; :func:`dead_zone_width`).
    dead_zone_model_error : ε, the relative error of the model (2) through which that
        noise is counted (> 0; 0.25: the paper's initial error of χ̂).
    """

    estimator_gains: str = "kalata"
    manoeuvre_sigmas: float = 3.0
    dead_zone: bool = True
    dead_zone_sigmas: float = 3.0
    dead_zone_model_error: float = 0.25

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "noise_design") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_in(f"{prefix}.estimator_gains", self.estimator_gains, ESTIMATOR_GAINS)
        require_positive(f"{prefix}.manoeuvre_sigmas", self.manoeuvre_sigmas)
        if not isinstance(self.dead_zone, bool):
            raise ValueError(f"{prefix}.dead_zone must be true or false, got {self.dead_zone!r}")
        require_positive(f"{prefix}.dead_zone_sigmas", self.dead_zone_sigmas)
        require_positive(f"{prefix}.dead_zone_model_error", self.dead_zone_model_error)


def desired_depth_m(xi_d_px, f_px: float, separation_m: float) -> float:
    """The depth (m) at which the markers, Δh apart on a vertical mast facing the camera,
    show the desired separation ``v2d − v1d`` of ``xi_d_px = [u1, v1, v2]``: f Δh/(v2d − v1d)."""
    separation_px = float(xi_d_px[2]) - float(xi_d_px[1])
    require_positive("xi_d_px: v2 − v1", separation_px)
    return f_px * separation_m / separation_px


@dataclass(frozen=True)
class NoiseFigures:
    """What the design computes (module docstring), for the record and the tests.

    Attributes
    ----------
    depth_m : z_d. along_m, across_m : σ_∥, σ_⊥ of the target point (m).
    accel_std_mps2 : σ_w. period_s : T. alpha, beta : the estimator's gains.
    velocity_along_mps, velocity_across_mps : σ_v̂ along and across the line of sight.
    """

    depth_m: float
    along_m: float
    across_m: float
    accel_std_mps2: float
    period_s: float
    alpha: float
    beta: float
    velocity_along_mps: float
    velocity_across_mps: float


def noise_figures(
    design: NoiseDesign,
    noise_std_px: float,
    f_px: float,
    separation_m: float,
    xi_d_px,
    period_s: float,
    target_max_accel_mps2: float,
) -> NoiseFigures:
    """Steps 1–3 of the module docstring. With no noise (σ = 0) the filter trusts the
    measurement: α = β = 1 would be its limit, and the fixed gains are taken instead."""
    z = desired_depth_m(xi_d_px, f_px, separation_m)
    along, across = target_point_noise_std_m(z, noise_std_px, f_px, separation_m)
    sigma_w = float(target_max_accel_mps2) / design.manoeuvre_sigmas
    if design.estimator_gains == "fixed" or along <= 0 or sigma_w <= 0:
        alpha, beta = FIXED_GAINS
    else:
        alpha, beta = derived_gains(sigma_w, along, period_s)
    ratio = math.sqrt(noise_variance_ratios(alpha, beta, period_s)[1])
    return NoiseFigures(
        z, along, across, sigma_w, period_s, alpha, beta, ratio * along, ratio * across
    )


def command_noise_std(
    figures: NoiseFigures, noise_std_px: float, f_px: float, K, num_platform_v: int,
    num_channels: int,
) -> np.ndarray:  # fmt: skip
    """The noise (std) the camera leaves on the kinematic command v_c of each compensated
    channel, for the platform facing the target at z_d along its heading (m/s, rad/s).

    The feed-forward's velocity estimate and the feedback see the same pixels: the
    estimate takes the frame's noise n with the gain β/T, so the two add with the
    covariance (β/T)·Cov. With K_z the larger of the gains of v1, v2 and K_u that of u1:

    - u: ``σ_∥ √(r_v + K_z² + 2 K_z β/T)``, the estimate along the line of sight and the
      depth's feedback (r_v: the α-β's velocity variance per measurement variance);
    - ω (and each arm joint, which turns the camera as ω does):
      ``(σ/f) √(r_v/2 + K_u² + K_u β/T)``, the estimate across it over z and the feedback
      of u1 (one of the two markers the midpoint averages);
    - v_y of an omnidirectional base: z times ω's.

    Parameters
    ----------
    K : the kinematic controller's feature gains [K_u1, K_v1, K_v2] (1/s, on ξ/f).
    num_platform_v : 2 (u, ω) or 3 (u, v_y, ω). num_channels : the compensated ones.
    """
    K = np.asarray(K, dtype=float).reshape(3)
    z, period = figures.depth_m, figures.period_s
    r_v = noise_variance_ratios(figures.alpha, figures.beta, period)[1]
    gain = figures.beta / period
    k_z, k_u = float(max(K[1], K[2])), float(K[0])
    u = figures.along_m * math.sqrt(r_v + k_z * k_z + 2.0 * k_z * gain)
    rotation = noise_std_px / f_px * math.sqrt(0.5 * r_v + k_u * k_u + k_u * gain)
    platform = [u, rotation] if num_platform_v == 2 else [u, z * rotation, rotation]
    return np.array(platform + [rotation] * (num_channels - num_platform_v))


def velocity_poles(chi: np.ndarray, adaptation: str, robot) -> np.ndarray:
    """The pole a_i (1/s) of each compensated channel's velocity response in the model
    (2): the diagonal of M̄⁻¹ C̄(0) for the parameters χ (θ4/θ1 and θ6/θ2 for Martins'
    model, b_i/a_i for a joint of the ``full`` adaptation)."""
    from mmvs_drake.control.adaptive_compensator import (
        control_regressor,
        inertia_matrix,
        num_channels,
    )

    n = num_channels(adaptation, robot)
    zero = np.zeros(robot.num_v)
    C = np.column_stack(
        [control_regressor(zero, zero, np.eye(robot.num_v)[i], adaptation, robot) @ chi
         for i in range(n)]
    )  # fmt: skip
    return np.diag(np.linalg.solve(inertia_matrix(chi, adaptation, robot), C))


def dead_zone_width(
    design: NoiseDesign, command_noise: np.ndarray, poles: np.ndarray, K_v: np.ndarray
) -> list[float]:
    """δ per compensated channel, ``κ ε a_i σ_i / K_v,i`` (κ = ``dead_zone_sigmas``,
    ε = ``dead_zone_model_error``, a_i the channel's pole, σ_i the command's noise): the ṽ
    that the command's noise drives through a relative model error ε, by eq. (21), for noise
    slower than the velocity loop (docs/paper.md#compensator-dead-zone). None when the
    design has no dead zone."""
    if not design.dead_zone:
        return []
    sigma, a, k = (np.asarray(x, dtype=float).reshape(-1) for x in (command_noise, poles, K_v))
    width = design.dead_zone_sigmas * design.dead_zone_model_error * a * sigma / k
    return [float(x) for x in width]


def noise_settings(design: NoiseDesign, station, K, adaptive) -> tuple[float, float, list[float]]:
    """``(α, β, dead_zone_width)`` for a :class:`~mmvs_drake.control.interface.StationInfo`
    (the camera, the task, the loop's timing, the target's manoeuvre, the reference χ), the
    kinematic controller's K and the compensator's parameters (``adaptation``, K_v)."""
    from mmvs_drake.control.adaptive_compensator import num_channels, reference_chi

    camera, robot = station.camera, station.robot
    figures = noise_figures(
        design, camera.noise_std_px, camera.focal_px, station.marker_separation_m,
        station.xi_d_px, station.timing.frame_period_s, station.target_max_accel_mps2,
    )  # fmt: skip
    noise = command_noise_std(
        figures, camera.noise_std_px, camera.focal_px, K, robot.num_platform_v,
        num_channels(adaptive.adaptation, robot),
    )  # fmt: skip
    chi = reference_chi(robot, station.chi_reference, adaptive.adaptation)
    poles = velocity_poles(chi, adaptive.adaptation, robot)
    return figures.alpha, figures.beta, dead_zone_width(design, noise, poles, adaptive.K_v)
