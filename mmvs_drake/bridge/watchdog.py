"""The link's watchdogs: the station stops the robot when commands stop, the control node
stops commanding motion when the sensors stop, and a resumed command starts bumplessly.

- Station (:func:`latched_v_ref`): each part of v_ref (the platform's from ``/cmd_vel``,
  the arm's from ``/arm_controller/commands``) is the last one received while it is at
  most ``timeout_s`` old, else zero, as a base's ``cmd_vel`` timeout does.
- Control node (:class:`CommandGate`): while the newest camera frame or odometry is older
  than ``stale_s``, the command ramps to zero at the robot's acceleration limits; when
  they are fresh again, or when the node starts, it ramps from where the robot is (its
  measured v) to the controller's command at those limits for ``transfer_s`` at least,
  then passes it through.
"""

from __future__ import annotations

import numpy as np


def latched_state(num_v: int) -> np.ndarray:
    """The station's latch before any command: ``[v_ref (num_v), t_base, t_arm]``, the
    times NaN (never received)."""
    return np.concatenate([np.zeros(num_v), [np.nan, np.nan]])


def latch(state: np.ndarray, num_platform_v: int, t_s: float, base=None, arm=None) -> np.ndarray:
    """The latch after receiving, at ``t_s``, a platform command ``base`` and/or an arm
    command ``arm`` (None: none received)."""
    new = state.copy()
    num_v = state.size - 2
    if base is not None:
        new[:num_platform_v] = base
        new[num_v] = t_s
    if arm is not None:
        new[num_platform_v:num_v] = arm
        new[num_v + 1] = t_s
    return new


def latched_v_ref(
    state: np.ndarray, num_platform_v: int, t_s: float, timeout_s: float
) -> tuple[np.ndarray, bool]:
    """(v_ref at ``t_s``, whether a part timed out): each part as latched while its last
    command is at most ``timeout_s`` old, else zero."""
    num_v = state.size - 2
    v_ref = state[:num_v].copy()
    stale = False
    for part, received in ((slice(0, num_platform_v), state[num_v]),
                           (slice(num_platform_v, num_v), state[num_v + 1])):  # fmt: skip
        if part.stop > part.start and not (t_s - received <= timeout_s + 1e-9):
            v_ref[part] = 0.0
            stale = True
    return v_ref, stale


def ramp_toward(
    current: np.ndarray, target: np.ndarray, acceleration: np.ndarray, dt_s: float
) -> np.ndarray:
    """``current`` moved towards ``target`` by at most ``acceleration · dt_s`` per entry
    (exactly ``target`` where it is within reach)."""
    step = np.asarray(acceleration, dtype=float) * max(float(dt_s), 0.0)
    difference = np.asarray(target, dtype=float) - current
    within = np.abs(difference) <= step
    return np.where(within, target, current + np.sign(difference) * step)


class CommandGate:
    """The control node's last stage before the link (see the module docstring).

    Parameters
    ----------
    acceleration : the robot's bounds of dv_ref/dt (num_v; ``StationInfo.limits``).
    stale_s : the age (s) of the newest camera frame or odometry beyond which the sensors
        are stale.
    transfer_s : how long after a start or a resumption every command is ramped (a
        controller may first hold zero, then jump when its first frame comes); after
        it, once caught up, the controller's commands pass unchanged.

    Attributes
    ----------
    stops : how many times the sensors went stale.
    resumes : how many times the command caught up with the controller's after a start
        or a stop (its first pass-through); ``resumed_at_s`` when.
    """

    def __init__(self, acceleration: np.ndarray, stale_s: float, transfer_s: float = 1.0):
        self.acceleration = np.asarray(acceleration, dtype=float)
        self.stale_s, self.transfer_s = float(stale_s), float(transfer_s)
        self.command: np.ndarray | None = None
        self.t_s = self.since_s = 0.0
        self.passing = False
        self.stale = False
        self.stops = self.resumes = 0
        self.resumed_at_s: list[float] = []

    def restart(self, t_s: float, command: np.ndarray) -> None:
        """Ramp again from ``command`` at ``t_s`` (a start, or a zero sent in a silence)."""
        self.command, self.t_s, self.since_s = np.array(command, dtype=float), t_s, t_s
        self.passing = False

    def step(
        self, t_s: float, v_ref: np.ndarray, v_measured: np.ndarray, ages_s: np.ndarray
    ) -> np.ndarray:
        """The command to send at ``t_s``, given the controller's ``v_ref``, the measured
        ``v`` and the ages (s) of the newest camera frame and odometry."""
        stale = not bool(np.all(np.asarray(ages_s) <= self.stale_s))
        if self.command is None:
            self.restart(t_s, np.where(np.isfinite(v_measured), v_measured, 0.0))
        if stale and not self.stale:
            self.stops += 1
        if self.stale and not stale:
            self.since_s, self.passing = t_s, False  # fresh again: a new transfer
        self.stale = stale
        target = np.zeros_like(self.command) if stale else np.asarray(v_ref, dtype=float)
        if self.passing:
            command = target.copy()
        else:
            command = ramp_toward(self.command, target, self.acceleration, t_s - self.t_s)
            settled = t_s - self.since_s >= self.transfer_s
            if not stale and settled and np.array_equal(command, target):
                self.passing = True
                self.resumes += 1
                self.resumed_at_s.append(float(t_s))
        self.command, self.t_s = command, t_s
        return command.copy()
