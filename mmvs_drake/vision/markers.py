"""The target's markers as scenario data: the paper's spheres, or two fiducial tags.

``target.markers`` is a tagged variant (docs/vision.md#fiducial-targets):

- ``spheres`` (:class:`SphereMarkers`, the default): the paper's red and blue spheres;
- ``apriltag`` (:class:`AprilTagMarkers`): two AprilTags, tag36h11 by default;
- ``aruco`` (:class:`ArucoMarkers`): two ArUco markers of an OpenCV dictionary.

Either way marker 1 is 0.30 m above marker 2 on the target's vertical mast
(:data:`~mmvs_drake.robot.models.MARKER_SEPARATION_M`), so the paper's features
``ξ = [u1, v1, v2]`` are the two markers' centres and every controller's law is unchanged.
A tag is a square of side ``size_m`` (its black border included, OpenCV's marker length)
printed with a white margin of one cell on a plate of side :func:`plate_side_m`, its
centre on the mast's axis, facing the target's back (−x of the target frame T): what a
follower behind the target sees.

The tag frame G is OpenCV's marker frame (``cv2.solvePnP`` with ``SOLVEPNP_IPPE_SQUARE``):
origin at the tag's centre, +x to the right and +y up as the tag is seen from the front,
+z out of the tag towards its viewer. In T: ``x_G = −y_T``, ``y_G = z_T``, ``z_G = −x_T``
(:data:`R_TG`). Its corners, in the order ``cv2.aruco`` detects them (top-left, top-right,
bottom-right, bottom-left as seen), are :func:`tag_corners_G`.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from mmvs_drake.checks import require_positive
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.vision.projection import NUM_MARKERS

#: OpenCV's predefined dictionaries: name → (data bits per side, number of markers).
DICTIONARIES = {
    **{f"DICT_{n}X{n}_{k}": (n, k) for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": (5, 1024),
    "DICT_ARUCO_MIP_36h12": (6, 250),
    "DICT_APRILTAG_16h5": (4, 30),
    "DICT_APRILTAG_25h9": (5, 35),
    "DICT_APRILTAG_36h10": (6, 2320),
    "DICT_APRILTAG_36h11": (6, 587),
}
#: The AprilTag families of ``cv2.aruco``: family → its dictionary.
APRILTAG_FAMILIES = {
    "tag16h5": "DICT_APRILTAG_16h5",
    "tag25h9": "DICT_APRILTAG_25h9",
    "tag36h10": "DICT_APRILTAG_36h10",
    "tag36h11": "DICT_APRILTAG_36h11",
}

#: Rotation from the tag frame G to the target frame T (columns: x_G, y_G, z_G in T).
R_TG = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass
class SphereMarkers:
    """The paper's markers (``!Spheres``): a red and a blue sphere of radius 0.03 m on the
    mast (models/target.sdf), found by the colour detector (vision/detector.py)."""


@dataclass
class AprilTagMarkers:
    """Two AprilTags on the mast (``!Apriltag``), detected by ``cv2.aruco``.

    Attributes
    ----------
    family : ``tag36h11`` (default), ``tag36h10``, ``tag25h9`` or ``tag16h5``.
    ids : the ids of marker 1 (upper) and marker 2.
    size_m : the side of each tag's black square (m), its border included.
    """

    family: str = "tag36h11"
    ids: list[int] = field(default_factory=lambda: [0, 1])
    size_m: float = 0.12


@dataclass
class ArucoMarkers:
    """Two ArUco markers on the mast (``!Aruco``), detected by ``cv2.aruco``.

    Attributes
    ----------
    dictionary : an OpenCV dictionary, ``DICT_4X4_50`` (default) … ``DICT_7X7_1000``,
        ``DICT_ARUCO_ORIGINAL``, ``DICT_ARUCO_MIP_36h12`` (:data:`DICTIONARIES`).
    ids : the ids of marker 1 (upper) and marker 2.
    size_m : the side of each marker's black square (m), its border included.
    """

    dictionary: str = "DICT_4X4_50"
    ids: list[int] = field(default_factory=lambda: [0, 1])
    size_m: float = 0.12


TagMarkers = Union[AprilTagMarkers, ArucoMarkers]
Markers = Union[SphereMarkers, AprilTagMarkers, ArucoMarkers]

#: The marker kinds by name (``target.markers: NAME`` or ``!Name {…}``).
MARKER_KINDS = {"spheres": SphereMarkers, "apriltag": AprilTagMarkers, "aruco": ArucoMarkers}


def marker_kind(markers: Markers) -> str:
    """``"spheres"``, ``"apriltag"`` or ``"aruco"``."""
    return next(name for name, kind in MARKER_KINDS.items() if isinstance(markers, kind))


def is_tag(markers: Markers | None) -> bool:
    """Whether the markers are fiducial tags (AprilTag or ArUco)."""
    return isinstance(markers, (AprilTagMarkers, ArucoMarkers))


def dictionary_name(markers: TagMarkers) -> str:
    """The OpenCV dictionary of the tags (``DICT_APRILTAG_36h11`` for tag36h11)."""
    if isinstance(markers, AprilTagMarkers):
        return APRILTAG_FAMILIES[markers.family]
    return markers.dictionary


def plate_side_m(markers: TagMarkers) -> float:
    """Side (m) of a tag's plate: the black square and a white margin of one cell."""
    bits, _ = DICTIONARIES[dictionary_name(markers)]
    return float(markers.size_m) * (bits + 4) / (bits + 2)


def validate_markers(markers: Markers, prefix: str = "target.markers") -> None:
    """Raise ``ValueError`` naming the first invalid field of ``markers``."""
    if isinstance(markers, SphereMarkers):
        return
    if isinstance(markers, AprilTagMarkers):
        if markers.family not in APRILTAG_FAMILIES:
            raise ValueError(
                f"{prefix}.family must be one of {list(APRILTAG_FAMILIES)}, got {markers.family!r}"
            )
    elif markers.dictionary not in DICTIONARIES or "APRILTAG" in markers.dictionary:
        known = [name for name in DICTIONARIES if "APRILTAG" not in name]
        raise ValueError(
            f"{prefix}.dictionary must be one of {known} (AprilTags: target.markers: "
            f"apriltag), got {markers.dictionary!r}"
        )
    _, count = DICTIONARIES[dictionary_name(markers)]
    ids = list(markers.ids)
    if len(ids) != NUM_MARKERS or len(set(ids)) != NUM_MARKERS:
        raise ValueError(f"{prefix}.ids must be {NUM_MARKERS} different ids, got {ids}")
    for i, tag_id in enumerate(ids):
        if isinstance(tag_id, bool) or not isinstance(tag_id, int) or not 0 <= tag_id < count:
            raise ValueError(
                f"{prefix}.ids[{i}] must be an integer in [0, {count}) for "
                f"{dictionary_name(markers)}, got {tag_id!r}"
            )
    require_positive(f"{prefix}.size_m", markers.size_m)
    plate = plate_side_m(markers)
    if plate >= MARKER_SEPARATION_M:
        raise ValueError(
            f"{prefix}.size_m ({markers.size_m:g} m) is too large: the two plates "
            f"({plate:.3g} m with their white margin) must fit in the markers' separation "
            f"{MARKER_SEPARATION_M:g} m"
        )


def tag_corners_G(size_m: float) -> np.ndarray:
    """(4, 3) corners of a tag of side ``size_m`` in its frame G (m): top-left, top-right,
    bottom-right, bottom-left as seen (the order of ``cv2.aruco`` and of
    ``SOLVEPNP_IPPE_SQUARE``)."""
    h = 0.5 * float(size_m)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def tag_rotations_W(psi_rad: float) -> np.ndarray:
    """R_WG (3, 3) of the tags of a target whose heading is ``psi_rad``."""
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    R_WT = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R_WT @ R_TG


def tag_corners_W(p_WM: np.ndarray, psi_rad: float, size_m: float) -> np.ndarray:
    """(r, 4, 3) world positions (m) of the tags' corners, marker 1 first.

    ``p_WM`` (r, 3) or (3r,) are the tags' centres (the markers' positions), ``psi_rad``
    the target's heading.
    """
    centres = np.asarray(p_WM, dtype=float).reshape(-1, 3)
    corners_W = tag_corners_G(size_m) @ tag_rotations_W(psi_rad).T
    return centres[:, None, :] + corners_W[None, :, :]
