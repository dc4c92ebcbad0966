"""Multisine excitation of the platform's velocity reference ``[u_ref, ω_ref]``.

A numpy core with no Drake: :class:`ExcitationParams` (the shape),
:class:`Excitation` (the signal of one seed, as a callable) and
:func:`excitation_signal`. The Drake source that plays it is
:class:`mmvs_drake.robot.identification.runs.ExcitationSource`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmvs_drake.checks import require_nonnegative, require_positive
from mmvs_drake.robot.description import Robot


@dataclass
class ExcitationParams:
    """A periodic multisine excitation for the platform's ``[u_ref, ω_ref]``.

    ``u_ref`` and ``ω_ref`` are each a sum of ``num_sines`` sinusoids at
    distinct harmonics of ``base_frequency_hz`` in [``base_frequency_hz``,
    ``max_frequency_hz``], the two channels on disjoint harmonics (so they are
    uncorrelated), with seeded random phases. Each channel is scaled so its
    peak over one period is its amplitude, then multiplied by a smooth ramp
    ``(1 − cos(π t / ramp_s)) / 2`` over the first ``ramp_s`` seconds, so the
    record starts at rest. The arm joint references are 0. The defaults' reasons:
    docs/paper.md#excitation.

    Attributes
    ----------
    u_amplitude_m_s : float  Peak |u_ref| (m/s), within the robot's limit (:meth:`check_robot`).
    w_amplitude_rad_s : float  Peak |ω_ref| (rad/s), within the robot's limit.
    base_frequency_hz : float  Fundamental f₀ (Hz); the signal has period 1/f₀.
    max_frequency_hz : float  Highest harmonic (Hz).
    num_sines : int  Sinusoids per channel.
    ramp_s : float  Duration of the start-up ramp (s).
    """

    u_amplitude_m_s: float = 0.5
    w_amplitude_rad_s: float = 1.5
    base_frequency_hz: float = 0.05
    max_frequency_hz: float = 1.2
    num_sines: int = 6
    ramp_s: float = 2.0

    def __post_init__(self) -> None:
        self.validate()

    @staticmethod
    def for_robot(robot: Robot) -> ExcitationParams:
        """The defaults, each amplitude capped at 80 % of the robot's velocity limit where
        the default would exceed it (a slow robot; the shipped faster ones keep 0.5 m/s
        and 1.5 rad/s)."""
        params = ExcitationParams()
        limits = robot.description.platform_velocity_limits
        if len(limits) >= 2:
            if params.u_amplitude_m_s > limits[0]:
                params.u_amplitude_m_s = 0.8 * float(limits[0])
            if params.w_amplitude_rad_s > limits[-1]:
                params.w_amplitude_rad_s = 0.8 * float(limits[-1])
        return params

    def check_robot(self, robot: Robot, prefix: str = "excitation") -> None:
        """Raise ``ValueError`` unless ``robot`` is differential and the amplitudes are
        within its velocity limits (its description's ``platform_velocity_limits``)."""
        if robot.holonomic:
            raise ValueError(
                f"{prefix}: robot {robot.name!r} is {robot.kind}; the Martins χ (and its "
                "excitation) is of a differential platform"
            )
        limits = robot.description.platform_velocity_limits
        for name, amplitude, limit in (
            ("u_amplitude_m_s", self.u_amplitude_m_s, limits[0]),
            ("w_amplitude_rad_s", self.w_amplitude_rad_s, limits[1]),
        ):
            if amplitude > limit:
                raise ValueError(
                    f"{prefix}.{name} = {amplitude:g} exceeds the velocity limit {limit:g} of "
                    f"robot {robot.name!r} ({robot.path})"
                )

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
    ``excitation_signal(t, seed, params)``. The output has one entry per entry of
    ``robot``'s v; the joints' are 0.
    """

    def __init__(self, seed: int, params: ExcitationParams | None = None, *, robot: Robot):
        self.seed = int(seed)
        self.params = params if params is not None else ExcitationParams.for_robot(robot)
        self.params.validate()
        self.num_v = robot.num_v
        self._u_sine, self._w_sine = _multisines(self.seed, self.params)

    @property
    def frequencies_hz(self) -> tuple[np.ndarray, np.ndarray]:
        """Frequencies (Hz) of the sinusoids of u_ref and of ω_ref."""
        return self._u_sine.frequencies_hz.copy(), self._w_sine.frequencies_hz.copy()

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """(num_v,) or (N, num_v) ``v_ref`` at time(s) ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        ramp = _ramp(t, self.params.ramp_s)
        out = np.zeros((*t.shape, self.num_v))
        out[..., 0] = ramp * self._u_sine(t)
        out[..., 1] = ramp * self._w_sine(t)
        return out


def excitation_signal(
    t: float | np.ndarray,
    seed: int,
    params: ExcitationParams | None = None,
    *,
    robot: Robot,
) -> np.ndarray:
    """Persistently exciting velocity reference ``v_ref(t)`` (see :class:`ExcitationParams`).

    Parameters
    ----------
    t : float or (N,) time (s) from the start of the run, ≥ 0.
    seed : seed of the harmonic allotment and of the phases.
    params : the excitation's shape; default ``ExcitationParams.for_robot(robot)``.
    robot : the robot (its size of v).

    Returns
    -------
    (num_v,) or (N, num_v) ``[u_ref (m/s), ω_ref (rad/s), 0 …]``; the arm joints are
    held at zero rate. ``|u_ref| ≤ u_amplitude_m_s`` and
    ``|ω_ref| ≤ w_amplitude_rad_s`` everywhere.
    """
    return Excitation(seed, params, robot=robot)(t)
