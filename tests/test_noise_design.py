"""The controller's noise design: the estimator's gains and the dead zone from the camera's
noise, against closed forms and a simulation of the estimator on noise."""

import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.control.noise_design import (
    NoiseDesign,
    command_noise_std,
    dead_zone_width,
    desired_depth_m,
    noise_figures,
    velocity_poles,
)
from mmvs_drake.robot.martins import CHI_P3DX_WITH_LASER as CHI
from mmvs_drake.vision.estimator import FIXED_GAINS, alpha_beta_step, derived_gains

F, DH, T = 550.0, 0.30, 0.04
XI_D = [0.0, -50.0, 50.0]  # Experiment II: the markers 100 px apart, at 1.65 m
K = [0.12, 0.12, 0.12]


def _figures(noise_px=2.0, design=None, accel=0.1):
    return noise_figures(design or NoiseDesign(), noise_px, F, DH, XI_D, T, accel)


def test_the_gains_are_kalatas_for_the_noise_at_the_desired_depth():
    """z_d = f Δh/(v2d − v1d); σ_∥ = √2 z² σ/(f Δh); α, β of σ_w = a_max/3 and σ_∥; the
    fixed gains with estimator_gains=fixed or without noise."""
    assert desired_depth_m(XI_D, F, DH) == pytest.approx(1.65)
    fig = _figures(2.0)
    assert fig.along_m == pytest.approx(np.sqrt(2) * 1.65**2 * 2.0 / (F * DH))
    assert fig.across_m == pytest.approx(1.65 * 2.0 / (np.sqrt(2) * F))
    assert fig.accel_std_mps2 == pytest.approx(0.1 / 3)
    assert (fig.alpha, fig.beta) == pytest.approx(derived_gains(0.1 / 3, fig.along_m, T))
    assert _figures(0.5).alpha > fig.alpha > _figures(5.0).alpha  # more noise, slower
    fixed = _figures(2.0, NoiseDesign(estimator_gains="fixed"))
    assert (fixed.alpha, fixed.beta) == FIXED_GAINS
    assert (_figures(0.0).alpha, _figures(0.0).beta) == FIXED_GAINS
    with pytest.raises(ValueError, match="estimator_gains"):
        NoiseDesign(estimator_gains="paper")


def _simulated_command_noise(fig, sigma_px: float, steps: int = 20000, seed: int = 4):
    """Std of the command's noise from the α-β on the reconstruction's noise plus the
    feedback on the same pixels: u (depth along the line of sight) and ω (across it)."""
    rng = np.random.default_rng(seed)
    n = rng.normal(0.0, sigma_px, (steps, 4))  # [u1, v1, u2, v2] pixel noise
    z = fig.depth_m
    depth = z * z / (F * DH) * (n[:, 3] - n[:, 1])  # δz from the separation (farther: +)
    lateral = z * (n[:, 0] + n[:, 2]) / (2 * F)  # the midpoint's offset to the right
    est = np.zeros((2, 2))  # [x̂, v̂] along, across
    u, w = [], []
    for k in range(steps):
        for axis, meas in enumerate((depth[k], lateral[k])):
            est[axis] = alpha_beta_step(est[axis, 0], est[axis, 1], meas, T, fig.alpha, fig.beta)
        u.append(est[0, 1] + K[1] * depth[k])
        w.append(est[1, 1] / z + K[0] * n[k, 0] / F)
    return np.std(u[500:]), np.std(w[500:])


@pytest.mark.parametrize("sigma_px", [0.5, 5.0])
def test_the_command_noise_matches_a_simulation_of_the_estimator_and_the_feedback(sigma_px):
    fig = _figures(sigma_px)
    u, w = command_noise_std(fig, sigma_px, F, K, 2, 2)
    sim_u, sim_w = _simulated_command_noise(fig, sigma_px)
    assert u == pytest.approx(sim_u, rel=0.05)
    assert w == pytest.approx(sim_w, rel=0.05)
    # An omnidirectional base: v_y is z times ω's; an arm joint gets ω's.
    np.testing.assert_allclose(
        command_noise_std(fig, sigma_px, F, K, 3, 5), [u, fig.depth_m * w, w, w, w]
    )


def test_the_dead_zone_is_the_noise_through_the_model_error():
    """δ = κ ε a σ/K_v with a the channel's pole θ4/θ1, θ6/θ2 (1/τ for a joint); none when
    the design has no dead zone."""
    poles = velocity_poles(CHI, "platform", PIONEER)
    np.testing.assert_allclose(poles, [CHI[3] / CHI[0], CHI[5] / CHI[1]], rtol=1e-12)
    full = np.concatenate([CHI, [0.05, 1.0, 0.1, 1.0, 0.2, 1.0]])
    np.testing.assert_allclose(velocity_poles(full, "full", PIONEER)[2:], [20.0, 10.0, 5.0])
    design = NoiseDesign(dead_zone_sigmas=3.0, dead_zone_model_error=0.25)
    width = dead_zone_width(design, [0.004, 0.0002], poles, [10.0, 8.0])
    np.testing.assert_allclose(width, 0.75 * poles * np.array([0.004, 0.0002]) / [10.0, 8.0])
    assert dead_zone_width(NoiseDesign(dead_zone=False), [0.004, 0.0002], poles, [10, 8]) == []
