"""Marker positions and depths from the image of a vertical mast of known length.

The target carries two markers on a vertical mast at the centre of its
platform: marker 1 is exactly ``Δh = marker_separation_m`` above marker 2
along W's +z. One image of both markers and the camera pose then give their
depths ᶜz_i (needed by the image Jacobian) and their world positions (whose
velocity the α-β estimator tracks), with no ground truth.

With pixels ``(u_i, v_i)`` (from the principal point, u right, v down) and the
pinhole ``ξ_i = f·[ᶜx/ᶜz, ᶜy/ᶜz]``, the point of marker i is
``p_Ci = ᶜz_i·[u_i/f, v_i/f, 1]``, so with the ray ``r_i = R_WC·[u_i/f, v_i/f, 1]``::

    p_Wi = p_WC + ᶜz_i r_i,     p_W1 − p_W2 = Δh·e_z
    ⇒  ᶜz_1 r_1 − ᶜz_2 r_2 = [0, 0, Δh]

three equations in the two depths, solved by least squares (exact for
noise-free features). The geometry degenerates when the two rays are
(nearly) parallel — the mast seen end-on, or both features at the same
pixel — or when the solution puts a marker behind the camera;
:class:`DegenerateReconstructionError` is raised then.

:func:`reconstruct_markers_closed_form` solves the 3×2 least squares by its 2×2
normal equations, with the degeneracy test ``|r̂1 × r̂2| / (1 + |r̂1 · r̂2|)`` (the
tangent of half the rays' angle; accuracy: docs/paper.md#reconstruction-accuracy);
:class:`TargetReconstructor` is its thin Drake adapter.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from mmvs_drake.checks import require_positive
from mmvs_drake.robot.models import MARKER_SEPARATION_M

#: Smallest ratio of the singular values of [r̂1, −r̂2] (unit rays) accepted: it
#: equals tan(angle between the rays / 2), so 1e-6 rejects rays closer than
#: 2e-6 rad (0.001 px at f = 550 px) — the rays of coincident features.
MIN_RAY_SINGULAR_RATIO = 1e-6


class DegenerateReconstructionError(ValueError):
    """The features do not determine the markers' depths."""


@dataclass
class ReconstructionParams:
    """Parameters of the marker reconstruction.

    Attributes
    ----------
    marker_separation_m : Δh, height of marker 1 above marker 2 (m), > 0; default the
        target model's ``MARKER_SEPARATION_M``, the paper's controller passes the
        station's (``StationInfo.marker_separation_m``).
    """

    marker_separation_m: float = MARKER_SEPARATION_M

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "reconstruction") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_positive(f"{prefix}.marker_separation_m", self.marker_separation_m)


def reconstruct_markers_closed_form(
    features_px: np.ndarray, f_px: float, R_WC: np.ndarray, p_WC: np.ndarray, separation_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """World positions and depths of the two markers of a vertical mast (module docstring).

    Parameters
    ----------
    features_px : (4,) ``[u1, v1, u2, v2]`` (px), marker 1 (upper) first.
    f_px : focal length (px), > 0.
    R_WC : (3, 3) rotation of C in W; p_WC : (3,) position of C in W (m).
    separation_m : Δh, height of marker 1 above marker 2 (m), > 0.

    Returns
    -------
    p_WM : (2, 3) world positions of marker 1 and marker 2 (m).
    depths_m : (2,) depths ``[ᶜz_1, ᶜz_2]`` (m), both > 0.

    Raises
    ------
    DegenerateReconstructionError
        Non-finite features, (nearly) parallel rays, or a solution with a
        marker at or behind the camera plane.
    """
    u1, v1, u2, v2 = (float(x) for x in features_px)
    if not all(map(math.isfinite, (u1, v1, u2, v2))):
        raise DegenerateReconstructionError(f"features_px are not finite: {[u1, v1, u2, v2]}")
    r1 = R_WC @ np.array([u1 / f_px, v1 / f_px, 1.0])  # the rays R_WC [u/f, v/f, 1]
    r2 = R_WC @ np.array([u2 / f_px, v2 / f_px, 1.0])
    (x1, y1, z1), (x2, y2, z2) = r1.tolist(), r2.tolist()
    a11, a22, a12 = (
        x1 * x1 + y1 * y1 + z1 * z1,
        x2 * x2 + y2 * y2 + z2 * z2,
        x1 * x2 + y1 * y2 + z1 * z2,
    )
    cross_sq = (y1 * z2 - z1 * y2) ** 2 + (z1 * x2 - x1 * z2) ** 2 + (x1 * y2 - y1 * x2) ** 2
    norms = math.sqrt(a11 * a22)
    if math.sqrt(cross_sq) / (norms + abs(a12)) < MIN_RAY_SINGULAR_RATIO:  # |r̂1×r̂2|/(1+|r̂1·r̂2|)
        raise DegenerateReconstructionError(
            "the rays of the two markers are parallel (mast seen end-on or coincident features)"
        )
    # Normal equations of [r1, −r2] [ᶜz_1, ᶜz_2]ᵀ = [0, 0, Δh] (z1, z2 here: the rays' z).
    b1, b2 = separation_m * z1, -separation_m * z2
    det = a11 * a22 - a12 * a12
    depth1, depth2 = (a22 * b1 + a12 * b2) / det, (a12 * b1 + a11 * b2) / det
    if not (depth1 > 0 and depth2 > 0):
        raise DegenerateReconstructionError(
            f"reconstructed depths {[depth1, depth2]} put a marker behind the camera"
        )
    px, py, pz = (float(c) for c in p_WC)  # p_WC + ᶜz_i r_i, entry by entry
    p_WM = np.array(
        [
            [px + depth1 * x1, py + depth1 * y1, pz + depth1 * z1],
            [px + depth2 * x2, py + depth2 * y2, pz + depth2 * z2],
        ]
    )
    return p_WM, np.array([depth1, depth2])


def target_point(p_WM: np.ndarray) -> np.ndarray:
    """The point of the target that the estimator tracks: the midpoint of the markers (m, W).

    Every point of the mast's axis moves with the target's velocity; the midpoint
    averages the two markers' reconstruction noise.
    """
    return np.asarray(p_WM, dtype=float).reshape(2, 3).mean(axis=0)


def target_point_noise_std_m(
    depth_m: float, noise_std_px: float, f_px: float, separation_m: float
) -> tuple[float, float]:
    """The noise of the reconstructed target point (:func:`target_point`) from pixel noise:
    ``(σ along the line of sight, σ across it)`` (m), to first order, for a mast facing the
    camera at ``depth_m`` with independent noise ``noise_std_px`` on every coordinate::

        σ_z = √2 z² σ / (f Δh)     the depth follows from the separation v2 − v1 = f Δh / z
        σ_⊥ = z σ / (√2 f)         the midpoint of two rays, each off by z σ / f

    (docs/paper.md#alpha-beta-noise).
    """
    z, sigma = float(depth_m), float(noise_std_px)
    along = math.sqrt(2.0) * z * z * sigma / (f_px * separation_m)
    return along, z * sigma / (math.sqrt(2.0) * f_px)


class TargetReconstructor(LeafSystem):
    """Stateless adapter of :func:`reconstruct_markers_closed_form` (direct feedthrough).

    Input ports
    -----------
    features_px : (4) ``[u1, v1, u2, v2]`` (px), from a camera.
    valid : (2) 1.0 / 0.0 per marker, from the same camera.
    X_WC : abstract ``RigidTransform``, pose of the camera frame C in W *at the
        time the features were taken*.

    Output ports
    ------------
    p_WM : (6) world positions of marker 1 then marker 2 (m).
    depths_m : (2) ``[ᶜz_1, ᶜz_2]`` (m).
    target_p_W : (3) midpoint of the two markers in W (m), see :func:`target_point`.
    valid : (1) 1.0 if both markers were valid and the geometry is not
        degenerate, else 0.0 — and then every other output is NaN.
    """

    def __init__(self, params: ReconstructionParams | None = None, focal_px: float = 550.0):
        super().__init__()
        self._params = params if params is not None else ReconstructionParams()
        self._params.validate()
        require_positive("camera.focal_px", focal_px)
        self._f = float(focal_px)
        self._features_port = self.DeclareVectorInputPort("features_px", 4)
        self._valid_port = self.DeclareVectorInputPort("valid", 2)
        self._X_WC_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform())
        )
        # One solve per change of the inputs, shared by the four outputs.
        self._solution = self.DeclareCacheEntry(
            "solution",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros(9)).Clone, calc=self._calc_solution
            ),
            {self.all_input_ports_ticket()},
        )
        ticket = {self._solution.ticket()}
        self.DeclareVectorOutputPort("p_WM", 6, self._calc_p_WM, ticket)
        self.DeclareVectorOutputPort("depths_m", 2, self._calc_depths, ticket)
        self.DeclareVectorOutputPort("target_p_W", 3, self._calc_target, ticket)
        self.DeclareVectorOutputPort("valid", 1, self._calc_valid, ticket)

    def _calc_solution(self, context: Context, value: AbstractValue) -> None:
        p_WM, depths, ok = self._solve_now(context)
        value.set_value(np.concatenate([p_WM.reshape(-1), depths, [1.0 if ok else 0.0]]))

    def _solve_now(self, context: Context) -> tuple[np.ndarray, np.ndarray, bool]:
        nan = (np.full((2, 3), np.nan), np.full(2, np.nan), False)
        if not all(x > 0.5 for x in self._valid_port.Eval(context).tolist()):
            return nan
        X_WC = self._X_WC_port.Eval(context)
        try:
            p_WM, depths = reconstruct_markers_closed_form(
                self._features_port.Eval(context),
                self._f,
                X_WC.rotation().matrix(),
                X_WC.translation(),
                self._params.marker_separation_m,
            )
        except DegenerateReconstructionError:
            return nan
        return p_WM, depths, True

    # The outputs are parts of the cached solution [p_WM (6), depths (2), valid (1)].
    def _calc_p_WM(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._solution.Eval(context)[:6])

    def _calc_depths(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._solution.Eval(context)[6:8])

    def _calc_target(self, context: Context, output: BasicVector) -> None:
        x = self._solution.Eval(context)  # target_point of p_WM, the mean of its two rows
        output.SetFromVector((x[:3] + x[3:6]) / 2.0)

    def _calc_valid(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self._solution.Eval(context)[8] > 0.5 else 0.0)
