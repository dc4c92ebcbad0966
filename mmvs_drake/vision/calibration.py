"""A calibrated camera: K and the plumb-bob lens distortion of a standard calibration file.

A camera is described by the file a calibration writes (docs/vision.md#calibrated-cameras):

- OpenCV's calibration YAML (``%YAML:1.0``, ``camera_matrix`` and
  ``distortion_coefficients`` as ``!!opencv-matrix``, ``image_width``, ``image_height``:
  what ``cv2.FileStorage`` writes), or
- ROS's ``camera_info`` YAML (``camera_calibration``'s output: ``image_width``,
  ``image_height``, ``camera_matrix: {rows, cols, data}``, ``distortion_model:
  plumb_bob``, ``distortion_coefficients: {rows, cols, data}``).

The model is OpenCV's (Brown–Conrady, "plumb_bob"): a point at normalized coordinates
(x, y) = (ᶜx/ᶜz, ᶜy/ᶜz), r² = x² + y², is seen at pixel ``K·[x_d, y_d, 1]`` with

    x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y

and D = [k1, k2, p1, p2, k3]. Pixels are OpenCV's: the centre of pixel (row i, column j)
is (j, i), the detector's convention, half a pixel from Drake's ``CameraInfo`` (whose
principal point is measured from the image corner: ``center_x = cx + 0.5``).

The controller's features are those of the *ideal* camera: the pinhole of focal length
f (the scenario's ``camera.config.focal``) with its principal point at the image centre,
``u = f·ᶜx/ᶜz``, ``v = f·ᶜy/ᶜz`` (the coordinates of ``features_true_px``):
:func:`pixels_to_features` takes a measured pixel there (``cv2.undistortPoints``), and
:func:`project_pixels` takes a point of C to the distorted pixel (``cv2.projectPoints``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mmvs_drake.robot.package import MODELS_DIR, PACKAGE_URL_PREFIX, resolve_url

#: The folder of the shipped calibrations in the model package.
CALIBRATIONS_DIR = "cameras"
#: Iterations and tolerance of the iterative undistortion (``cv2.undistortPointsIter``).
UNDISTORT_ITERATIONS, UNDISTORT_EPS = 100, 1e-12


@dataclass(frozen=True)
class CameraCalibration:
    """A camera's intrinsics and lens distortion (OpenCV's conventions).

    Attributes
    ----------
    width_px, height_px : the image size the calibration is for (px).
    K : (3, 3) camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (px; cx, cy in
        OpenCV's pixel coordinates, the centre of pixel (0, 0) at (0, 0)).
    D : (5,) plumb-bob coefficients ``[k1, k2, p1, p2, k3]``.
    name : the camera's name in the file (``camera_name``), or the file's stem.
    path : the file it was read from.
    """

    width_px: int
    height_px: int
    K: np.ndarray
    D: np.ndarray
    name: str = ""
    path: str = ""

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def corner_radial_distortion(self) -> float:
        """The largest relative radial distortion ``(r_d − r)/r`` at the image's four
        corners (k1, k2, k3 only): the usual "distortion at the corners" figure."""
        corners = np.array(
            [[-0.5, -0.5], [self.width_px - 0.5, -0.5], [-0.5, self.height_px - 0.5],
             [self.width_px - 0.5, self.height_px - 0.5]]
        )  # fmt: skip
        x = (corners[:, 0] - self.cx) / self.fx
        y = (corners[:, 1] - self.cy) / self.fy
        r2 = x * x + y * y
        k1, k2, _, _, k3 = self.D
        radial = k1 * r2 + k2 * r2**2 + k3 * r2**3
        return float(radial[np.argmax(np.abs(radial))])


def _matrix(value, rows: int, cols: int, name: str, source: str) -> np.ndarray:
    if isinstance(value, dict):
        value = value.get("data")
    array = np.asarray(value, dtype=float).reshape(-1) if value is not None else np.zeros(0)
    if array.size != rows * cols or not np.all(np.isfinite(array)):
        raise ValueError(f"{source}: {name} must hold {rows}×{cols} finite numbers")
    return array.reshape(rows, cols)


def _distortion(value, source: str, name: str = "distortion_coefficients") -> np.ndarray:
    if isinstance(value, dict):
        value = value.get("data")
    d = np.asarray(value if value is not None else [], dtype=float).reshape(-1)
    if d.size == 4:
        d = np.append(d, 0.0)
    if d.size != 5 or not np.all(np.isfinite(d)):
        raise ValueError(
            f"{source}: {name} must be the plumb_bob [k1, k2, p1, p2, k3] (4 or 5 finite "
            f"numbers), got {d.size}"
        )
    return d


def _calibration(fields: dict, path: Path) -> CameraCalibration:
    source = str(path)
    for key in ("image_width", "image_height", "camera_matrix", "distortion_coefficients"):
        if fields.get(key) is None:
            raise ValueError(
                f"{source}: no {key}; a camera calibration file has image_width, "
                "image_height, camera_matrix and distortion_coefficients"
            )
    model = fields.get("distortion_model", "plumb_bob")
    if model != "plumb_bob":
        raise ValueError(f"{source}: distortion_model must be plumb_bob, got {model!r}")
    width, height = fields["image_width"], fields["image_height"]
    for key, value in (("image_width", width), ("image_height", height)):
        if isinstance(value, bool) or not float(value).is_integer() or value <= 0:
            raise ValueError(f"{source}: {key} must be a positive integer, got {value!r}")
    K = _matrix(fields["camera_matrix"], 3, 3, "camera_matrix", source)
    if not (K[0, 0] > 0 and K[1, 1] > 0 and K[0, 1] == 0 and np.array_equal(K[2], [0, 0, 1])):
        raise ValueError(
            f"{source}: camera_matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], fx, fy > 0"
        )
    D = _distortion(fields["distortion_coefficients"], source)
    name = str(fields.get("camera_name") or path.stem)
    return CameraCalibration(int(width), int(height), K, D, name, source)


def _read_opencv(path: Path) -> dict:
    """The fields of an OpenCV calibration YAML (``cv2.FileStorage``)."""
    import cv2

    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        fields = {}
        for key in ("image_width", "image_height", "camera_name", "distortion_model"):
            node = storage.getNode(key)
            if node.isNone():
                continue
            fields[key] = node.string() if node.isString() else node.real()
        for key in ("camera_matrix", "distortion_coefficients"):
            node = storage.getNode(key)
            fields[key] = None if node.isNone() else node.mat()
        return fields
    finally:
        storage.release()


def calibration_path(name: str) -> Path:
    """The file of a calibration named by a path, a ``package://mmvs_drake_models/…`` URL or
    the name of a shipped one (``webcam_640x480``: ``models/cameras/webcam_640x480.yaml``).

    Raises
    ------
    FileNotFoundError
        Naming the file, and the shipped calibrations, when there is none.
    """
    if name.startswith(PACKAGE_URL_PREFIX):
        return resolve_url(name)
    path = Path(name).expanduser()
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise FileNotFoundError(f"camera calibration file not found: {path}")
        return path
    shipped = MODELS_DIR / CALIBRATIONS_DIR / f"{name}.yaml"
    if not shipped.is_file():
        raise FileNotFoundError(
            f"unknown camera calibration {name!r}; give a .yaml file or one of "
            f"{available_calibrations()}"
        )
    return shipped


def available_calibrations() -> list[str]:
    """The names of the shipped calibrations (``models/cameras/*.yaml``)."""
    return sorted(p.stem for p in (MODELS_DIR / CALIBRATIONS_DIR).glob("*.yaml"))


@functools.lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int) -> CameraCalibration:
    file = Path(path)
    text = file.read_text(encoding="utf-8")
    if text.lstrip().startswith("%YAML") or "!!opencv-matrix" in text:
        fields = _read_opencv(file)
    else:
        try:
            fields = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ValueError(f"{file}: not a YAML file ({' '.join(str(err).split())})") from None
        if not isinstance(fields, dict):
            raise ValueError(f"{file}: a camera calibration file is a mapping of fields")
    return _calibration(fields, file)


def load_calibration(name: str) -> CameraCalibration:
    """The calibration of the file ``name`` names (:func:`calibration_path`), OpenCV's or
    ROS's format (read once per file version).

    Raises
    ------
    FileNotFoundError, ValueError
        A missing file; a field missing or malformed, named with the file.
    """
    path = calibration_path(name).resolve()
    return _load(str(path), path.stat().st_mtime_ns)


def _undistort(points: np.ndarray, K: np.ndarray, D: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``cv2.undistortPoints`` iterated to convergence (N, 1, 2 in, N, 2 out): OpenCV 4's
    ``undistortPointsIter``, OpenCV 5's ``undistortPoints`` with criteria."""
    import cv2

    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, UNDISTORT_ITERATIONS,
                UNDISTORT_EPS)  # fmt: skip
    points = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    iterate = getattr(cv2, "undistortPointsIter", None)
    if iterate is not None:
        out = iterate(points, K, D, None, P, criteria)
    else:
        out = cv2.undistortPoints(points, K, D, R=None, P=P, criteria=criteria)
    return out.reshape(-1, 2)


def ideal_matrix(f_px: float) -> np.ndarray:
    """The projection of the ideal camera onto features: ``diag(f, f, 1)`` (features are
    pixels from the principal point)."""
    return np.diag([float(f_px), float(f_px), 1.0])


def project_pixels(p_CP: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
    """(N, 2) distorted pixels (OpenCV's coordinates) of points ``p_CP`` (N, 3) of the
    camera frame C (m): ``cv2.projectPoints``. The points must be in front (ᶜz > 0)."""
    import cv2

    p = np.asarray(p_CP, dtype=np.float64).reshape(-1, 1, 3)
    zero = np.zeros(3)
    pixels, _ = cv2.projectPoints(p, zero, zero, calibration.K, calibration.D)
    return pixels.reshape(-1, 2)


def pixels_to_features(
    pixels: np.ndarray, calibration: CameraCalibration, f_px: float, undistort: bool = True
) -> np.ndarray:
    """(N, 2) features ``[u, v]`` of the ideal camera (:func:`ideal_matrix`) of measured
    pixels (N, 2, OpenCV's coordinates): ``cv2.undistortPointsIter`` through K and D.

    ``undistort=False`` leaves the lens distortion in (D taken as zero, K still removed):
    what a pipeline that ignores the distortion hands its controller. NaN pixels stay NaN.
    """
    x = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    out = np.full_like(x, np.nan)
    ok = np.all(np.isfinite(x), axis=1)
    if np.any(ok):
        D = calibration.D if undistort else np.zeros(5)
        out[ok] = _undistort(x[ok], calibration.K, D, ideal_matrix(f_px))
    return out


def features_to_pixels(
    features_px: np.ndarray, calibration: CameraCalibration, f_px: float
) -> np.ndarray:
    """(N, 2) distorted pixels (OpenCV's coordinates) of ideal features ``[u, v]`` (N, 2):
    the inverse of :func:`pixels_to_features`."""
    uv = np.asarray(features_px, dtype=np.float64).reshape(-1, 2) / float(f_px)
    return project_pixels(np.column_stack([uv, np.ones(len(uv))]), calibration)


def render_margin_px(calibration: CameraCalibration) -> int:
    """Pixels to add on each side of the pinhole render so that :func:`distortion_maps`
    never samples outside it (barrel distortion looks beyond the image's border)."""
    w, h = calibration.width_px, calibration.height_px
    border = np.concatenate(
        [
            np.column_stack([np.arange(w), np.zeros(w)]),
            np.column_stack([np.arange(w), np.full(w, h - 1)]),
            np.column_stack([np.zeros(h), np.arange(h)]),
            np.column_stack([np.full(h, w - 1), np.arange(h)]),
        ]
    )
    source = _undistorted_pixels(border, calibration)
    x, y = source[:, 0], source[:, 1]
    beyond = np.max(np.concatenate([-x, x - (w - 1), -y, y - (h - 1)]))
    return int(np.ceil(max(beyond, 0.0))) + 2


def _undistorted_pixels(pixels: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
    """Where the pinhole camera of matrix K sees what the lens shows at ``pixels``."""
    return _undistort(pixels, calibration.K, calibration.D, calibration.K)


def distortion_maps(
    calibration: CameraCalibration, margin_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``cv2.remap`` maps (H, W float32 each) that turn a pinhole render into the
    lens's image: output pixel (j, i) samples the render at ``map[i, j]``.

    The render is that of the pinhole camera of matrix K grown by ``margin_px`` on each
    side (principal point ``(cx + m, cy + m)``, size ``(W + 2m) × (H + 2m)``).
    """
    w, h = calibration.width_px, calibration.height_px
    jj, ii = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    source = _undistorted_pixels(np.column_stack([jj.ravel(), ii.ravel()]), calibration)
    source += margin_px
    return (
        source[:, 0].reshape(h, w).astype(np.float32),
        source[:, 1].reshape(h, w).astype(np.float32),
    )
