"""Validation of user-given parameters with errors that name the offending field.

Every ``...Params`` dataclass of the toolkit calls these from its ``validate()``
method, so that a bad value in a scenario file fails at load time with the
dotted name of the field (``"controller.kinematic.K"``), never deep inside Drake.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def shown(value) -> str:
    """``value`` as a message prints it: plain numbers and lists (``[0.1, -0.1]``), never
    ``np.float64(0.1)``; strings quoted (``'fast'``)."""
    if isinstance(value, (np.ndarray, np.generic)):
        value = value.tolist()
    elif isinstance(value, (list, tuple)):
        value = [v.tolist() if isinstance(v, (np.ndarray, np.generic)) else v for v in value]
    return repr(value)


def require_positive(name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number > 0."""
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be > 0, got {shown(value)}")


def require_nonnegative(name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number >= 0."""
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be >= 0, got {shown(value)}")


def require_at_most(name: str, value: float, upper: float) -> None:
    """Raise ``ValueError`` unless ``value`` <= ``upper`` (with the other checks for a range)."""
    if not value <= upper:
        raise ValueError(f"{name} must be <= {shown(upper)}, got {shown(value)}")


def require_offset(name: str, offset_s: float, rate_hz: float) -> None:
    """Raise ``ValueError`` unless 0 <= ``offset_s`` < 1/``rate_hz`` (a periodic offset)."""
    if not np.isfinite(offset_s) or offset_s < 0 or offset_s >= 1.0 / rate_hz:
        raise ValueError(
            f"{name} must be in [0, 1/rate_hz = {1.0 / rate_hz:.6g}), got {shown(offset_s)}"
        )


def require_in(name: str, value: str, allowed: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {shown(value)}")


def require_size(name: str, values: Sequence[float], size: int) -> np.ndarray:
    """Return ``values`` as a float array, raising ``ValueError`` if its length is not ``size``."""
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.size != size:
        raise ValueError(f"{name} must have {size} entries, got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {shown(array)}")
    return array


def require_positive_diagonal(name: str, diagonal: Sequence[float], size: int) -> np.ndarray:
    """Check the diagonal of a diagonal gain matrix: ``size`` entries, all > 0.

    Returns the diagonal as a float array. A diagonal matrix is positive
    definite exactly when every entry is positive, so this is the positive
    definiteness check for the paper's diagonal gains.
    """
    array = require_size(name, diagonal, size)
    if np.any(array <= 0):
        raise ValueError(
            f"{name} must be positive definite (all diagonal entries > 0), got {shown(array)}"
        )
    return array


def require_nonnegative_diagonal(name: str, diagonal: Sequence[float], size: int) -> np.ndarray:
    """Like :func:`require_positive_diagonal` but allows zeros (e.g. σ-modification Γ = 0)."""
    array = require_size(name, diagonal, size)
    if np.any(array < 0):
        raise ValueError(f"{name} must have all diagonal entries >= 0, got {shown(array)}")
    return array


def require_positive_definite(name: str, matrix: np.ndarray, size: int) -> np.ndarray:
    """Check a full matrix: shape ``(size, size)``, symmetric and positive definite."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (size, size):
        raise ValueError(f"{name} must be {size}×{size}, got shape {m.shape}")
    if not np.allclose(m, m.T, rtol=1e-10, atol=1e-12):
        raise ValueError(f"{name} must be symmetric")
    if np.min(np.linalg.eigvalsh(0.5 * (m + m.T))) <= 0:
        raise ValueError(f"{name} must be positive definite")
    return m
