"""The paper's controller of Fig. 3, and its two baselines, as controllers of the station.

:class:`VisualServoController` is one Diagram of five blocks, wired to the station by
port name (:class:`~mmvs_drake.control.interface.Controller`)::

    features_px, valid, X_WC_frame ─► TargetReconstructor ─► AlphaBetaEstimator
    range_distance_m, range_incidence_rad ─► ObstacleAvoidance (eqs. 11–12)
    q, reconstruction, estimate, avoidance ─► KinematicController (eq. 9) ─► v_c
    v_c, v ─► AdaptiveCompensator (eqs. 16–18, 24) ─► v_ref
    KinematicController.stopped ─► AdaptiveCompensator.hold (freeze, ramp v_ref to 0)

Its three implementations differ in the primary law of the kinematic controller:
:class:`PaperController` (eq. 9), :class:`NoFeedforwardController` (eq. 9 without the
target-velocity term J_o ʷṗ̂) and :class:`IbvsController` (classic IBVS, J# K ξ̃ on the
whole body). Each keeps the null-space objectives, the velocity bound, the target search
and the stops, and runs its compensator in the mode ``adaptive.mode`` (``adaptive``,
``fixed``, ``none``: the variants ``paper+fixed`` …). The blocks' rates and offsets, the
focal length and the desired features are the station's (:attr:`VisualServoController.derived`).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from mmvs_drake.control.adaptive_compensator import (
    MODES,
    AdaptiveCompensator,
    AdaptiveParams,
    reference_chi,
)
from mmvs_drake.control.interface import Controller
from mmvs_drake.control.kinematic_controller import KinematicController, KinematicControllerParams
from mmvs_drake.control.noise_design import NoiseDesign, noise_settings
from mmvs_drake.control.obstacle_avoidance import ObstacleAvoidance, ObstacleAvoidanceParams
from mmvs_drake.robot.description import Robot
from mmvs_drake.vision.estimator import AlphaBetaEstimator, AlphaBetaParams
from mmvs_drake.vision.reconstruction import ReconstructionParams, TargetReconstructor

#: The station's outputs the controller reads.
INPUTS = (
    "q",
    "v",
    "X_WC_frame",
    "features_px",
    "valid",
    "range_distance_m",
    "range_incidence_rad",
)

#: Its outputs: name → (block, port of the block); v_ref and the signals it offers.
OUTPUTS = {
    "v_ref": ("adaptive_compensator", "v_ref"),
    "chi_hat": ("adaptive_compensator", "chi_hat"),
    "v_c": ("kinematic_controller", "v_c"),
    "xi_px": ("kinematic_controller", "xi_px"),
    "arm_manipulability": ("kinematic_controller", "arm_manipulability"),
    "visual_manipulability": ("kinematic_controller", "manipulability"),
    "condition_number": ("kinematic_controller", "condition_number"),
    "stopped": ("kinematic_controller", "stopped"),
    "searching": ("kinematic_controller", "searching"),
    "v_c_scale": ("kinematic_controller", "v_c_scale"),
    "target_p_W_hat": ("alpha_beta_estimator", "p_W_hat"),
    "target_v_W_hat": ("alpha_beta_estimator", "v_W_hat"),
    "coasting": ("alpha_beta_estimator", "coasting"),
    "depths_m": ("target_reconstructor", "depths_m"),
    "obstacle_v": ("obstacle_avoidance", "obstacle_v"),
}

_TIMING = "the loop timing (camera.config.fps and the plant step; docs/architecture.md)"
_NOISE = "camera.noise_std_px and the target's manoeuvre (docs/paper.md#noise-design)"


@dataclass
class VisualServoConfig:
    """The parameters of the paper's controller: one section per block.

    Attributes
    ----------
    estimator : the α-β estimator of the target's motion.
    kinematic : eq. (9) and its null-space objectives, bound, search and stops.
    avoidance : eqs. (11)–(12).
    adaptive : eqs. (16)–(18), (24).
    initial_chi_error : the relative error e of χ̂(0) for the platform's parameters:
        χ̂(0) = (1 + e)·χ, χ the station's reference (``StationInfo.chi_reference``); the
        paper's experiments: 0.25. ``null``: ``adaptive.chi_hat0`` as given (empty: χ).
    noise_design : how the estimator's gains and the adaptation's dead zone follow from
        the camera's noise (:mod:`mmvs_drake.control.noise_design`), and their ablations.
    """

    estimator: AlphaBetaParams = field(default_factory=AlphaBetaParams)
    kinematic: KinematicControllerParams = field(default_factory=KinematicControllerParams)
    avoidance: ObstacleAvoidanceParams = field(default_factory=ObstacleAvoidanceParams)
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    initial_chi_error: Optional[float] = 0.25
    noise_design: NoiseDesign = field(default_factory=NoiseDesign)

    def __post_init__(self) -> None:
        e = self.initial_chi_error
        if e is not None and not (np.isfinite(e) and e > -1):
            raise ValueError(f"initial_chi_error must be > -1, got {e!r}")


def initial_chi(
    adaptive: AdaptiveParams, error: float | None, robot: Robot, chi_reference: np.ndarray
) -> list[float]:
    """χ̂(0): ``adaptive.chi_hat0`` (empty: the reference χ of its adaptation), its platform
    part replaced by (1 + ``error``)·``chi_reference`` when ``error`` is given."""
    chi0 = np.array(adaptive.chi_hat0, dtype=float)
    if chi0.size == 0:
        chi0 = reference_chi(robot, chi_reference, adaptive.adaptation)
    if error is not None:
        platform = np.asarray(chi_reference, dtype=float)
        chi0[: platform.size] = (1.0 + error) * platform
    return [float(x) for x in chi0]


class VisualServoController(Controller):
    """Fig. 3: reconstruction, α-β estimator, obstacle avoidance, eq. (9), compensator.

    Subclasses set :attr:`law` (``KinematicControllerParams.law``).
    """

    Config = VisualServoConfig
    law = "paper"
    signals: ClassVar = {
        "xi": "xi_px",
        "v_c": "v_c",
        "chi_hat": "chi_hat",
        "arm_manipulability": "arm_manipulability",
        "visual_manipulability": "visual_manipulability",
        "condition_number": "condition_number",
        "stopped": "stopped",
        "searching": "searching",
        "v_c_scale": "v_c_scale",
        "target_p_hat": "target_p_W_hat",
        "target_v_hat": "target_v_W_hat",
        "coasting": "coasting",
        "depths": "depths_m",
        "obstacle_v": "obstacle_v",
    }
    derived: ClassVar = {
        "kinematic.xi_d": "the scenario's xi_d_px (the task)",
        "kinematic.focal_px": "camera.config.focal",
        "kinematic.law": "the controller (paper, no_feedforward or ibvs)",
        "kinematic.rate_hz": "camera.config.fps (the controller runs once per frame)",
        "kinematic.offset_s": _TIMING,
        "estimator.rate_hz": "camera.config.fps (the estimator runs once per frame)",
        "estimator.offset_s": _TIMING,
        "avoidance.rate_hz": "camera.config.fps (the avoidance runs once per frame)",
        "avoidance.offset_s": _TIMING,
        "adaptive.offset_s": _TIMING,
        "estimator.alpha": f"{_NOISE}; noise_design.estimator_gains=fixed for the fixed ones",
        "estimator.beta": f"{_NOISE}; noise_design.estimator_gains=fixed for the fixed ones",
        "adaptive.dead_zone_width": f"{_NOISE}; noise_design.dead_zone=false for none",
    }
    variants: ClassVar = {mode: {"adaptive": {"mode": mode}} for mode in MODES}

    @classmethod
    def label(cls, name: str, config: VisualServoConfig) -> str:
        """``LAW+MODE``, e.g. ``paper+adaptive``."""
        return f"{name.partition('+')[0]}+{config.adaptive.mode}"

    @classmethod
    def validate_config(
        cls, config: VisualServoConfig, robot: Robot | None, prefix: str = "controller"
    ) -> None:
        """Every block's parameters; with ``robot`` the sizes of the robot-sized gains (W, D,
        L_D, θd, k_v; H, K_v, L_v, γ⁻¹, Γ, the box of χ̂), χ̂(0) from its identified χ."""
        config.__post_init__()
        config.noise_design.validate(f"{prefix}.noise_design")
        config.estimator.validate(f"{prefix}.estimator")
        config.avoidance.validate(f"{prefix}.avoidance")
        config.kinematic.validate(f"{prefix}.kinematic", robot)
        if robot is None:
            config.adaptive.validate(f"{prefix}.adaptive")
            return
        chi0 = initial_chi(config.adaptive, config.initial_chi_error, robot, robot.reference_chi())
        adaptive = dataclasses.replace(config.adaptive, chi_hat0=chi0)
        adaptive.validate(f"{prefix}.adaptive", robot)

    def block_params(self) -> VisualServoConfig:
        """The config with the values the station gives (:attr:`derived`) filled in."""
        c, s = self.config, self.station
        timing, replace = s.timing, dataclasses.replace
        if not c.avoidance.d_o_m < s.range_sensor.max_range_m:
            raise ValueError(
                f"controller.avoidance.d_o_m ({c.avoidance.d_o_m:g} m) must be less than the "
                f"laser's range_sensor.max_range_m ({s.range_sensor.max_range_m:g} m)"
            )
        alpha, beta, dead_zone = noise_settings(c.noise_design, s, c.kinematic.K, c.adaptive)
        adaptive = replace(
            c.adaptive,
            offset_s=timing.compensator_offset_s(c.adaptive.rate_hz),
            chi_hat0=initial_chi(c.adaptive, c.initial_chi_error, s.robot, s.chi_reference),
            dead_zone_width=dead_zone,
        )
        return replace(
            c,
            estimator=replace(
                c.estimator,
                alpha=alpha,
                beta=beta,
                rate_hz=timing.rate_hz,
                offset_s=timing.offset_s("alpha_beta_estimator"),
            ),
            kinematic=replace(
                c.kinematic,
                rate_hz=timing.rate_hz,
                offset_s=timing.offset_s("kinematic_controller"),
                focal_px=s.camera.focal_px,
                xi_d=[float(x) for x in s.xi_d_px],
                law=self.law,
            ),
            avoidance=replace(
                c.avoidance,
                rate_hz=timing.rate_hz,
                offset_s=timing.offset_s("obstacle_avoidance"),
            ),
            adaptive=adaptive,
        )

    def _add_blocks(self, builder: DiagramBuilder, params: VisualServoConfig) -> dict:
        s = self.station
        separation = s.marker_separation_m
        blocks = {
            "target_reconstructor": TargetReconstructor(
                ReconstructionParams(separation), params.kinematic.focal_px
            ),
            "alpha_beta_estimator": AlphaBetaEstimator(params.estimator),
            "obstacle_avoidance": ObstacleAvoidance(params.avoidance),
            "kinematic_controller": KinematicController(
                params.kinematic,
                s.kinematics,
                velocity_limits=s.limits.velocity,
                marker_separation_m=separation,
            ),
            "adaptive_compensator": AdaptiveCompensator(
                params.adaptive,
                velocity_limits=s.limits.velocity,
                acceleration_limits=s.limits.acceleration,
                robot=s.robot,
            ),
        }
        return {name: builder.AddNamedSystem(name, block) for name, block in blocks.items()}

    def make_system(self) -> Diagram:
        """The Diagram of Fig. 3 (inputs :data:`INPUTS`, outputs :data:`OUTPUTS`)."""
        builder = DiagramBuilder()
        b = self._add_blocks(builder, self.block_params())
        reconstructor, estimator = b["target_reconstructor"], b["alpha_beta_estimator"]
        avoidance, controller = b["obstacle_avoidance"], b["kinematic_controller"]
        compensator = b["adaptive_compensator"]
        inputs = {
            "q": [controller.GetInputPort("q")],
            "v": [compensator.GetInputPort("v")],
            "X_WC_frame": [reconstructor.GetInputPort("X_WC")],
            "features_px": [
                reconstructor.GetInputPort("features_px"),
                controller.GetInputPort("features_px"),
            ],
            "valid": [reconstructor.GetInputPort("valid"), controller.GetInputPort("valid")],
            "range_distance_m": [avoidance.GetInputPort("distance_m")],
            "range_incidence_rad": [avoidance.GetInputPort("incidence_rad")],
        }
        for name in INPUTS:
            first, *others = inputs[name]
            builder.ExportInput(first, name)
            for port in others:
                builder.ConnectInput(name, port)
        connect = builder.Connect
        connect(reconstructor.GetOutputPort("target_p_W"), estimator.GetInputPort("p_W_measured"))
        connect(reconstructor.GetOutputPort("valid"), estimator.GetInputPort("valid"))
        connect(reconstructor.GetOutputPort("depths_m"), controller.GetInputPort("depths_m"))
        connect(estimator.GetOutputPort("v_W_hat"), controller.GetInputPort("target_v_W_hat"))
        connect(estimator.GetOutputPort("p_W_hat"), controller.GetInputPort("target_p_W_hat"))
        connect(avoidance.GetOutputPort("obstacle_v"), controller.GetInputPort("obstacle_v"))
        connect(controller.GetOutputPort("v_c"), compensator.GetInputPort("v_c"))
        # The safe stop (features invalid) holds the compensator: no wind-up on v_c = 0.
        connect(controller.GetOutputPort("stopped"), compensator.GetInputPort("hold"))
        for name, (block, port) in OUTPUTS.items():
            builder.ExportOutput(b[block].GetOutputPort(port), name)
        return builder.Build()


class PaperController(VisualServoController):
    """The paper's controller: eq. (9) cascaded with the adaptive compensator."""

    description = "the paper's law, eq. (9), with adaptive dynamic compensation"
    law = "paper"


class NoFeedforwardController(VisualServoController):
    """A baseline: eq. (9) without the target-velocity term J_o ʷṗ̂ (left to the feedback)."""

    description = "eq. (9) without the target-velocity term J_o p_dot (a baseline)"
    law = "no_feedforward"


class IbvsController(VisualServoController):
    """A baseline: classic IBVS, J# K ξ̃ on the whole body (no tanh, no feed-forward)."""

    description = "classic IBVS J# K xi~ on the whole body (a baseline)"
    law = "ibvs"
