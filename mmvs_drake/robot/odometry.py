"""Odometry faults: the q and v the robot reports, with seeded noise and a bias.

The controller reads the robot's pose and velocities from its odometry; a
real one is noisy and biased. :func:`odometry_reading` is the mathematics
(plain numpy); :class:`Odometry` is its Drake adapter, which the station puts
between the plant and the ``q`` / ``v`` it exports to the controller (the
truth stays on ``q_true`` / ``v_true``); with :class:`OdometryParams` inactive
it reports the truth exactly.

The noise of sample k (k = round(t / sample_period_s)) is drawn from
``np.random.default_rng([seed, k, ODOMETRY_STREAM])``: a pure function of the
seed and the time, so an output port can compute it and runs are reproducible.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mmvs_drake.checks import require_nonnegative_diagonal, require_positive, require_size
from mmvs_drake.robot.description import Robot

#: Third entry of the seed of the odometry noise.
ODOMETRY_STREAM = 3


@dataclass
class OdometryParams:
    """Bias and noise of the reported q and v (empty or all zero: the truth, the default).

    Each list is empty (zero) or has one entry per entry of q (num_q) or v (num_v) of
    the robot.

    Attributes
    ----------
    q_bias : (num_q) added to ``[x, y, ψ, θ1 … θn]`` (m, rad).
    q_noise_std : (num_q) standard deviations of the Gaussian noise of q (m, rad).
    v_bias : (num_v) added to v, e.g. ``[u, ω, θ̇1 … θ̇n]`` (m/s, rad/s).
    v_noise_std : (num_v) standard deviations of the Gaussian noise of v (m/s, rad/s).
    """

    q_bias: list[float] = field(default_factory=list)
    q_noise_std: list[float] = field(default_factory=list)
    v_bias: list[float] = field(default_factory=list)
    v_noise_std: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "robot_faults.odometry", robot: Robot | None = None) -> None:
        """Raise ``ValueError`` naming the first invalid field (sizes: ``robot``'s if given)."""
        for name, size_name in (
            ("q_bias", "num_q"),
            ("q_noise_std", "num_q"),
            ("v_bias", "num_v"),
            ("v_noise_std", "num_v"),
        ):
            values = getattr(self, name)
            if not values:
                continue
            size = getattr(robot, size_name) if robot is not None else len(values)
            if name.endswith("noise_std"):
                require_nonnegative_diagonal(f"{prefix}.{name}", values, size)
            else:
                require_size(f"{prefix}.{name}", values, size)

    @property
    def active(self) -> bool:
        """Whether any bias or noise is set."""
        return any(
            np.any(np.asarray(x) != 0.0)
            for x in (self.q_bias, self.q_noise_std, self.v_bias, self.v_noise_std)
        )


def _or_zeros(values: list[float], size: int) -> np.ndarray:
    return np.asarray(values, dtype=float) if values else np.zeros(size)


def odometry_reading(
    q: np.ndarray, v: np.ndarray, params: OdometryParams, seed: int, sample_index: int
) -> tuple[np.ndarray, np.ndarray]:
    """The reported (q (num_q), v (num_v)): truth + bias + noise of sample ``sample_index``."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    nq, nv = q.size, v.size
    rng = np.random.default_rng([int(seed), int(sample_index), ODOMETRY_STREAM])
    noise = rng.normal(0.0, 1.0, nq + nv)
    q_meas = q + _or_zeros(params.q_bias, nq) + noise[:nq] * _or_zeros(params.q_noise_std, nq)
    v_meas = v + _or_zeros(params.v_bias, nv) + noise[nq:] * _or_zeros(params.v_noise_std, nv)
    return q_meas, v_meas


class Odometry(LeafSystem):
    """The robot's odometry (:func:`odometry_reading`), no state.

    Input ports ``q_true`` (num_q), ``v_true`` (num_v); output ports ``q`` (num_q),
    ``v`` (num_v), with direct feedthrough, sized by ``robot``. The noise is held over each
    ``sample_period_s`` (the plant step): sample k = round(t / sample_period_s).
    """

    def __init__(
        self,
        params: OdometryParams,
        seed: int,
        sample_period_s: float,
        robot: Robot,
    ):
        super().__init__()
        params.validate(robot=robot)
        require_positive("sample_period_s", sample_period_s)
        self._params, self._seed, self._period = params, int(seed), float(sample_period_s)
        self._active = params.active
        self._q = self.DeclareVectorInputPort("q_true", robot.num_q)
        self._v = self.DeclareVectorInputPort("v_true", robot.num_v)
        self.DeclareVectorOutputPort("q", robot.num_q, self._calc_q)
        self.DeclareVectorOutputPort("v", robot.num_v, self._calc_v)

    def _reading(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        if not self._active:
            return self._q.Eval(context), self._v.Eval(context)
        k = round(context.get_time() / self._period)
        return odometry_reading(
            self._q.Eval(context), self._v.Eval(context), self._params, self._seed, k
        )

    def _calc_q(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._reading(context)[0])

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._reading(context)[1])
