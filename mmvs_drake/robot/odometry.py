"""Odometry faults: the q and v the robot reports, with seeded noise and a bias.

The controller reads the robot's pose and velocities from its odometry; a
real one is noisy and biased. :func:`odometry_reading` is the mathematics
(plain numpy); :class:`Odometry` is its Drake adapter, which the station puts
between the plant and the ``q`` / ``v`` it exports to the controller when
:class:`OdometryParams` is active (the truth stays on ``q_true`` / ``v_true``).

The noise of sample k (k = round(t / sample_period_s)) is drawn from
``np.random.default_rng([seed, k, ODOMETRY_STREAM])``: a pure function of the
seed and the time, so an output port can compute it and runs are reproducible.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mmvs_drake.checks import require_nonnegative_diagonal, require_positive, require_size
from mmvs_drake.robot.dimensions import NUM_Q, NUM_V

#: Third entry of the seed of the odometry noise.
ODOMETRY_STREAM = 3


@dataclass
class OdometryParams:
    """Bias and noise of the reported q and v (all zero: the truth, the default).

    Attributes
    ----------
    q_bias : (6) added to ``[x, y, ψ, θ1, θ2, θ3]`` (m, rad).
    q_noise_std : (6) standard deviations of the Gaussian noise of q (m, rad).
    v_bias : (5) added to ``[u, ω, θ̇1, θ̇2, θ̇3]`` (m/s, rad/s).
    v_noise_std : (5) standard deviations of the Gaussian noise of v (m/s, rad/s).
    """

    q_bias: list[float] = field(default_factory=lambda: [0.0] * NUM_Q)
    q_noise_std: list[float] = field(default_factory=lambda: [0.0] * NUM_Q)
    v_bias: list[float] = field(default_factory=lambda: [0.0] * NUM_V)
    v_noise_std: list[float] = field(default_factory=lambda: [0.0] * NUM_V)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "robot_faults.odometry") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_size(f"{prefix}.q_bias", self.q_bias, NUM_Q)
        require_nonnegative_diagonal(f"{prefix}.q_noise_std", self.q_noise_std, NUM_Q)
        require_size(f"{prefix}.v_bias", self.v_bias, NUM_V)
        require_nonnegative_diagonal(f"{prefix}.v_noise_std", self.v_noise_std, NUM_V)

    @property
    def active(self) -> bool:
        """Whether any bias or noise is set."""
        return any(
            np.any(np.asarray(x) != 0.0)
            for x in (self.q_bias, self.q_noise_std, self.v_bias, self.v_noise_std)
        )


def odometry_reading(
    q: np.ndarray, v: np.ndarray, params: OdometryParams, seed: int, sample_index: int
) -> tuple[np.ndarray, np.ndarray]:
    """The reported (q (6), v (5)): truth + bias + noise of sample ``sample_index``."""
    rng = np.random.default_rng([int(seed), int(sample_index), ODOMETRY_STREAM])
    noise = rng.normal(0.0, 1.0, NUM_Q + NUM_V)
    q_meas = np.asarray(q, float) + params.q_bias + noise[:NUM_Q] * params.q_noise_std
    v_meas = np.asarray(v, float) + params.v_bias + noise[NUM_Q:] * params.v_noise_std
    return q_meas, v_meas


class Odometry(LeafSystem):
    """The robot's odometry (:func:`odometry_reading`), no state.

    Input ports ``q_true`` (6), ``v_true`` (5); output ports ``q`` (6), ``v`` (5),
    with direct feedthrough. The noise is held over each ``sample_period_s``
    (the plant step): sample k = round(t / sample_period_s).
    """

    def __init__(self, params: OdometryParams, seed: int, sample_period_s: float):
        super().__init__()
        params.validate()
        require_positive("sample_period_s", sample_period_s)
        self._params, self._seed, self._period = params, int(seed), float(sample_period_s)
        self._q = self.DeclareVectorInputPort("q_true", NUM_Q)
        self._v = self.DeclareVectorInputPort("v_true", NUM_V)
        self.DeclareVectorOutputPort("q", NUM_Q, self._calc_q)
        self.DeclareVectorOutputPort("v", NUM_V, self._calc_v)

    def _reading(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        k = round(context.get_time() / self._period)
        return odometry_reading(
            self._q.Eval(context), self._v.Eval(context), self._params, self._seed, k
        )

    def _calc_q(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._reading(context)[0])

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._reading(context)[1])
