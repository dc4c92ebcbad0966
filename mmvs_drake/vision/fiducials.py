"""The tag target's geometry: tag textures from ``cv2.aruco`` and the target's SDF with them.

A tag is drawn by OpenCV's ``cv2.aruco.generateImageMarker`` (OpenCV is Apache-2.0; the
images are generated, not shipped) with a white margin of one cell, and mapped onto a
unit quad (an OBJ with texture coordinates and an MTL naming the PNG). The files are
written once per (dictionary, id) into a cache folder outside the package
(:func:`~mmvs_drake.cache.cache_dir`), each written to a temporary name and renamed, so
that processes that build stations at the same time never read a partial file.

:func:`tag_target_sdf` is ``models/target.sdf`` with the two spheres replaced by the
tags: each marker link holds a textured quad (its tag, facing the target's back, centred
on the mast's axis, vertices ordered so that the tag is neither mirrored nor rotated as
seen: docs/vision.md#fiducial-targets) in front of a thin white plate, and the mast's pole
moves behind the plates (its visual only: the markers' positions do not change).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from mmvs_drake.cache import cache_dir
from mmvs_drake.robot.models import MARKER_BODIES, TARGET_MODEL
from mmvs_drake.robot.package import model_path
from mmvs_drake.vision.markers import (
    DICTIONARIES,
    R_TG,
    TagMarkers,
    dictionary_name,
    plate_side_m,
)

#: Texture pixels per cell of a tag's image.
CELL_PX = 10
#: Thickness (m) of a tag's plate, and the gap between its front face and the tag's quad.
PLATE_THICKNESS_M = 0.004
QUAD_GAP_M = 0.0005
#: How far (m) behind the tags' plane the pole's axis moves (behind the plates).
POLE_OFFSET_M = 0.013

_QUAD_OBJ = """\
# A unit quad in the x-y plane facing +z, texture upright as seen from +z.
mtllib {mtl}
v -0.5 -0.5 0
v 0.5 -0.5 0
v 0.5 0.5 0
v -0.5 0.5 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
usemtl tag
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
"""

_MTL = """\
newmtl tag
Ka 1 1 1
Kd 1 1 1
Ks 0 0 0
map_Kd {png}
"""


def tag_image(dictionary: str, tag_id: int, cell_px: int = CELL_PX) -> np.ndarray:
    """The tag's image (uint8 grey, 255 white): ``generateImageMarker`` of
    ``bits + 2`` cells of ``cell_px`` pixels, in a white margin of one cell."""
    import cv2

    bits, _ = DICTIONARIES[dictionary]
    aruco_dict = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    marker = cv2.aruco.generateImageMarker(aruco_dict, int(tag_id), (bits + 2) * cell_px, 1)
    return cv2.copyMakeBorder(
        marker, cell_px, cell_px, cell_px, cell_px, cv2.BORDER_CONSTANT, value=255
    )


def _write_atomically(path: Path, data: bytes) -> None:
    if path.is_file() and path.read_bytes() == data:
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as file:
            file.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def tag_mesh(dictionary: str, tag_id: int, folder: Path | None = None) -> Path:
    """The OBJ of the textured unit quad of one tag (written with its MTL and PNG into
    ``folder``, default :func:`~mmvs_drake.cache.cache_dir`, unless they are there already)."""
    import cv2

    folder = Path(folder) if folder is not None else cache_dir("tags")
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"{dictionary.lower()}_{int(tag_id):05d}_c{CELL_PX}_rgb"
    # RGB, not grey: RenderEngineGl ignores a grey texture (VTK takes either).
    rgb = cv2.cvtColor(tag_image(dictionary, tag_id), cv2.COLOR_GRAY2BGR)
    ok, png = cv2.imencode(".png", rgb)
    if not ok:
        raise RuntimeError(f"cannot encode the image of tag {tag_id} of {dictionary}")
    _write_atomically(folder / f"{stem}.png", png.tobytes())
    _write_atomically(folder / f"{stem}.mtl", _MTL.format(png=f"{stem}.png").encode())
    _write_atomically(folder / f"{stem}.obj", _QUAD_OBJ.format(mtl=f"{stem}.mtl").encode())
    return folder / f"{stem}.obj"


def _pose_text(position: np.ndarray, rotation: np.ndarray) -> str:
    rpy = RollPitchYaw(RotationMatrix(rotation)).vector()
    return " ".join(f"{x:.12g}" for x in (*position, *rpy))


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    element = ET.SubElement(parent, tag)
    if text is not None:
        element.text = text
    return element


def _tag_visuals(link: ET.Element, name: str, mesh: Path, markers: TagMarkers) -> None:
    """The quad of the tag and its plate, in the marker link's frame (on the mast axis)."""
    plate = plate_side_m(markers)
    z_G = R_TG[:, 2]  # the tag's outward normal in T (−x_T)
    quad = _sub(link, "visual", None)
    quad.set("name", f"{name}_tag")
    _sub(quad, "pose", _pose_text(np.zeros(3), R_TG))
    mesh_element = _sub(_sub(quad, "geometry"), "mesh")
    _sub(mesh_element, "uri", mesh.resolve().as_uri())
    _sub(mesh_element, "scale", f"{plate:.12g} {plate:.12g} 1")
    backing = _sub(link, "visual")
    backing.set("name", f"{name}_plate")
    centre = -(QUAD_GAP_M + 0.5 * PLATE_THICKNESS_M) * z_G
    _sub(backing, "pose", _pose_text(centre, R_TG))
    box = _sub(_sub(backing, "geometry"), "box")
    _sub(box, "size", f"{plate:.12g} {plate:.12g} {PLATE_THICKNESS_M:.12g}")
    _sub(_sub(backing, "material"), "diffuse", "0.9 0.9 0.9 1")


def tag_target_sdf(markers: TagMarkers, folder: Path | None = None) -> str:
    """The SDF text of the target with ``markers`` (tags) instead of the spheres.

    The tags' files are :func:`tag_mesh`'s (in ``folder``, default the cache's ``tags``
    folder, :func:`~mmvs_drake.cache.cache_dir`).
    """
    tree = ET.parse(model_path(TARGET_MODEL))
    model = tree.getroot().find("model")
    dictionary = dictionary_name(markers)
    for body, tag_id in zip(MARKER_BODIES, markers.ids, strict=True):
        link = model.find(f"link[@name='{body}']")
        for visual in link.findall("visual"):
            link.remove(visual)
        _tag_visuals(link, body, tag_mesh(dictionary, tag_id, folder), markers)
    pole_pose = model.find("link[@name='mast']/visual[@name='pole']/pose")
    x, y, z, *rpy = (float(v) for v in pole_pose.text.split())
    pole_pose.text = " ".join(f"{v:.12g}" for v in (x + POLE_OFFSET_M, y, z, *rpy))
    return ET.tostring(tree.getroot(), encoding="unicode")
