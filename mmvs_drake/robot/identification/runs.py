"""Excitation runs: either robot plant driven by the multisine excitation, logged.

The Drake shell of the identification: :class:`ExcitationSource` plays an
:class:`~mmvs_drake.robot.identification.excitation.Excitation` into the
plant of :func:`mmvs_drake.robot.plants.add_robot`, and :func:`run_excitation`
returns the record (:class:`ExcitationData`) that
:func:`~mmvs_drake.robot.identification.least_squares.identify_chi` fits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from mmvs_drake.checks import require_positive, require_size
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.identification.excitation import Excitation, ExcitationParams
from mmvs_drake.robot.kinematics import optimal_arm_angles
from mmvs_drake.robot.plant_params import MultibodyRobotParams, ReducedPlantParams
from mmvs_drake.robot.plants import add_robot, plant_name, robot_plant_params


class ExcitationSource(LeafSystem):
    """Source of the excitation velocity reference (a function of time only).

    Ports
    -----
    output ``v_ref`` (num_v): ``[u_ref, ω_ref, 0 …]`` (m/s, rad/s) of
    :class:`Excitation` at the context's time.
    """

    def __init__(self, excitation: Excitation):
        super().__init__()
        self._excitation = excitation
        self.DeclareVectorOutputPort(
            "v_ref", excitation.num_v, self._calc_v_ref, prerequisites_of_calc={self.time_ticket()}
        )

    def _calc_v_ref(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._excitation(context.get_time()))


@dataclass
class ExcitationData:
    """The record of an excitation run (:func:`run_excitation`).

    Attributes
    ----------
    t : (N,) sample times (s), uniformly spaced, from 0.
    v_ref : (N, num_v) the reference sent to the robot ``[u_ref, ω_ref, θ̇ref…]``.
    q : (N, num_q) ``[x, y, ψ, θ1 … θn]`` (m, rad).
    v : (N, num_v) the true ``[u, ω, θ̇1 … θ̇n]`` (m/s, rad/s).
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


def _check_run_args(
    duration_s: float, sample_period_s: float, noise_std: Sequence[float], q0, robot: Robot
) -> tuple[tuple[float, float], np.ndarray]:
    """Validated ``noise_std`` and ``q0`` (default the origin, arm at θd) of an excitation run."""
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
        q0 = np.concatenate([np.zeros(3), optimal_arm_angles(robot)])
    return noise_std, require_size("q0", q0, robot.num_q)


def _simulate_excitation(
    robot: Robot,
    plant: MultibodyRobotParams | ReducedPlantParams,
    excitation: Excitation,
    duration_s: float,
    sample_period_s: float,
    q0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Build the plant driven by ``excitation``, run it from rest at ``q0``: (t, v_ref, q, v)."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    ports = add_robot(builder, scene_graph, robot, plant)
    source = builder.AddSystem(ExcitationSource(excitation))
    source.set_name("excitation")
    builder.Connect(source.GetOutputPort("v_ref"), ports.v_ref)
    v_ref_log = LogVectorOutput(source.GetOutputPort("v_ref"), builder, sample_period_s)
    q_log = LogVectorOutput(ports.q, builder, sample_period_s)
    v_log = LogVectorOutput(ports.v, builder, sample_period_s)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    if isinstance(plant, ReducedPlantParams):
        simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    ports.set_initial_state(context, q0, np.zeros(robot.num_v))
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)

    t = v_log.FindLog(context).sample_times().copy()
    v = v_log.FindLog(context).data().T.copy()
    v_ref = v_ref_log.FindLog(context).data().T.copy()
    q = q_log.FindLog(context).data().T.copy()
    return t, v_ref, q, v


def run_excitation(
    robot: Robot,
    plant: MultibodyRobotParams | ReducedPlantParams | str,
    duration_s: float,
    seed: int,
    noise_std: Sequence[float] = (0.0, 0.0),
    excitation_params: ExcitationParams | None = None,
    sample_period_s: float = 0.01,
    q0: Sequence[float] | None = None,
) -> ExcitationData:
    """Drive a robot plant with the excitation of ``seed`` and log ``v_ref``, ``q``, ``v``.

    The plant is built by ``mmvs_drake.robot.plants.add_robot`` from its parameters or
    a plant name (``"multibody"``, ``"reduced"``: the robot's own), starts at rest at
    ``q0`` and runs for ``duration_s`` (s) under :class:`ExcitationSource`;
    :func:`~pydrake.systems.primitives.LogVectorOutput` samples every
    ``sample_period_s`` (s). The reduced (continuous) plant is integrated with
    Drake's default error-controlled integrator at accuracy 1e-8.

    Parameters
    ----------
    robot : the robot.
    plant : the plant (its parameters, or its name).
    duration_s : simulated time (s).
    seed : seed of the excitation; the measurement noise is seeded with
        ``seed + NOISE_SEED_OFFSET``.
    noise_std : (σ_u m/s, σ_ω rad/s) of the Gaussian noise added to the logged
        ``[u, ω]`` in ``v_p_measured``.
    excitation_params : shape of the excitation (default ``ExcitationParams.for_robot(robot)``).
    sample_period_s : logging period (s).
    q0 : initial ``[x, y, ψ, θ1 … θn]``; default the origin with the arm at
        its manipulability-optimal posture θd (``RobotKinematics.optimal_arm_angles``),
        the posture it holds while tracking.
    """
    if isinstance(plant, str):
        plant = robot_plant_params(robot, plant)
    excitation = Excitation(seed, excitation_params, robot=robot)
    excitation.params.check_robot(robot)
    noise_std, q0 = _check_run_args(duration_s, sample_period_s, noise_std, q0, robot)

    t, v_ref, q, v = _simulate_excitation(
        robot, plant, excitation, duration_s, sample_period_s, q0
    )
    v_p_measured = v[:, :2].copy()
    if any(s > 0 for s in noise_std):
        v_p_measured = add_measurement_noise(v_p_measured, noise_std, seed + NOISE_SEED_OFFSET)
    return ExcitationData(
        t=t, v_ref=v_ref, q=q, v=v, v_p_measured=v_p_measured, plant=plant_name(plant),
        seed=int(seed), noise_std=noise_std, excitation=excitation,
    )  # fmt: skip
