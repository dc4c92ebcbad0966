"""A robot's model file as a vendor publishes it: packages, meshes and joints, fixed at load.

A published URDF names its meshes by ``package://<vendor>_description/…`` URLs or by paths
relative to itself, in formats Drake may not take (STL or COLLADA for a collision hull:
Drake's convex hull reads OBJ, VTK and glTF only), and its actuators by ``<transmission>``
elements or not at all. The vendor's files stay byte-identical; :func:`prepare_urdf`
rewrites the URDF's text in memory before ``Parser.AddModelsFromString``:

- every mesh URL becomes the ``file://`` URL of a file Drake takes: ``package://`` URLs
  resolve through :func:`model_package_map` (the ``package.xml`` files above the model and
  beside it, ``ROS_PACKAGE_PATH`` where set, and ``mmvs_drake_models``), relative paths
  against the model's folder;
- a mesh in another format is converted to OBJ with trimesh, once, into
  :func:`~mmvs_drake.cache.cache_dir` (outside the package), keyed by its bytes' SHA-256;
- a visual mesh that is missing or cannot be read is dropped (one warning per model
  lists them); a collision mesh that is missing or cannot be read is refused, naming
  the link and the file.

A joint's ``<dynamics friction>`` is set to 0 in memory: MultibodyPlant does not model
joint friction (its parser would warn on every load and ignore it). It also reads each
joint's ``<limit effort>``: Drake's parser keeps the effort only
on the actuator of a ``<transmission>``, and ``add_mobile_manipulator`` creates the
missing actuators from it (docs/robots.md#bring-your-own-robot).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

from pydrake.multibody.parsing import PackageMap

from mmvs_drake.cache import cache_dir

#: Mesh formats Drake's proximity geometry (a convex hull) takes, by extension.
COLLISION_MESH_FORMATS = (".obj", ".vtk", ".gltf")
#: Mesh formats every visual consumer (Meshcat, RenderEngineVtk) takes.
VISUAL_MESH_FORMATS = (".obj", ".gltf")

_LOG = logging.getLogger("mmvs_drake.robot")


def convert_mesh(path: Path) -> Path:
    """An OBJ copy of the mesh ``path`` (any format trimesh reads), in the cache's
    ``meshes`` folder (:func:`~mmvs_drake.cache.cache_dir`).

    The copy is named by the SHA-256 of the source's bytes, written once (atomically) and
    reused. Raises ``ValueError`` naming the file if trimesh cannot read it as one mesh.
    """
    data = path.read_bytes()
    target = cache_dir("meshes") / f"{hashlib.sha256(data).hexdigest()}.obj"
    if target.is_file():
        return target
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many types (format plugins)
        raise ValueError(f"{path}: cannot read the mesh ({' '.join(str(err).split())})") from None
    if len(getattr(mesh, "faces", ())) == 0:
        raise ValueError(f"{path}: the mesh has no faces")
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_suffix(f".{os.getpid()}.tmp")
    partial.write_text(trimesh.exchange.obj.export_obj(mesh, include_texture=False))
    partial.replace(target)
    return target


def model_package_map(model: Path, base: PackageMap | None = None) -> PackageMap:
    """The packages that ``package://`` URLs of the model file ``model`` resolve through.

    ``base`` (e.g. the toolkit's own ``mmvs_drake_models``), then every ``package.xml``
    in the model's folder and the folders above it (the model's own package and the
    ones it sits in), the packages under the folder of the nearest such package (its
    siblings, as in a ROS workspace), and ``ROS_PACKAGE_PATH`` where set. The first
    definition of a name wins.
    """
    packages = PackageMap.MakeEmpty()
    if base is not None:
        packages.AddMap(base)
    folder = model.resolve().parent
    nearest = None
    for candidate in (folder, *folder.parents):
        xml = candidate / "package.xml"
        if xml.is_file():
            _add_package_xml(packages, xml)
            nearest = nearest or candidate
    if nearest is not None:
        siblings = PackageMap.MakeEmpty()
        siblings.PopulateFromFolder(str(nearest.parent))
        _add_missing(packages, siblings)
    if os.environ.get("ROS_PACKAGE_PATH"):
        ros = PackageMap.MakeEmpty()
        ros.PopulateFromRosPackagePath()
        _add_missing(packages, ros)
    return packages


def _add_package_xml(packages: PackageMap, xml: Path) -> None:
    one = PackageMap.MakeEmpty()
    one.AddPackageXml(str(xml))
    _add_missing(packages, one)


def _add_missing(packages: PackageMap, more: PackageMap) -> None:
    for name in more.GetPackageNames():
        if not packages.Contains(name):
            packages.Add(name, more.GetPath(name))


@dataclass
class PreparedUrdf:
    """A URDF ready for ``Parser.AddModelsFromString(text, "urdf")``.

    Attributes
    ----------
    text : the URDF with every mesh URL a ``file://`` URL of a file Drake takes.
    effort_limits : ``<limit effort>`` of each joint that gives one (N or N·m).
    joint_types : the URDF type of each joint (``revolute``, ``continuous``, ``prismatic``…).
    converted : (source, OBJ) of each converted mesh.
    dropped : ``file (reason)`` of each visual left out.
    """

    text: str
    effort_limits: dict[str, float] = field(default_factory=dict)
    joint_types: dict[str, str] = field(default_factory=dict)
    converted: list[tuple[Path, Path]] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)


def _mesh_path(url: str, model: Path, packages: PackageMap) -> Path:
    """The file of a mesh URL of ``model``: ``package://``, ``file://`` or a path."""
    parsed = urlparse(url)
    if parsed.scheme == "package":
        name = parsed.netloc
        if not packages.Contains(name):
            raise ValueError(
                f"{model}: mesh {url!r} refers to the unknown package {name!r} (known: "
                f"{sorted(packages.GetPackageNames())}); put that package's package.xml "
                "beside the model's, or set ROS_PACKAGE_PATH to the folder that holds it"
            )
        return Path(packages.GetPath(name)) / unquote(parsed.path).lstrip("/")
    if parsed.scheme == "file":
        return Path(unquote(parsed.path))
    if parsed.scheme:
        raise ValueError(f"{model}: mesh {url!r}: unsupported URL scheme {parsed.scheme!r}")
    path = Path(url)
    return path if path.is_absolute() else model.parent / path


def _usable_mesh(path: Path, formats: tuple[str, ...]) -> Path:
    """``path`` if Drake takes its format, else its OBJ conversion (ValueError if none)."""
    if not path.is_file():
        raise ValueError(f"no such file {path}")
    if path.suffix.lower() in formats:
        return path
    return convert_mesh(path)


def prepare_urdf(model: Path, packages: PackageMap) -> PreparedUrdf:
    """The URDF ``model`` with its meshes resolved and converted (module docstring).

    Raises
    ------
    ValueError
        Not a URDF (the parse error), an unknown package, or a collision mesh that is
        missing or unreadable (the link and the file named).
    """
    try:
        root = ElementTree.fromstring(model.read_bytes())
    except ElementTree.ParseError as err:
        raise ValueError(f"{model}: not a readable URDF ({err})") from None
    prepared = PreparedUrdf(text="")
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        prepared.joint_types[name] = joint.get("type", "")
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            prepared.effort_limits[name] = float(limit.get("effort"))
        dynamics = joint.find("dynamics")
        if dynamics is not None and float(dynamics.get("friction", 0.0) or 0.0) != 0.0:
            dynamics.set("friction", "0")
    for link in root.iter("link"):
        for role, formats in (
            ("visual", VISUAL_MESH_FORMATS),
            ("collision", COLLISION_MESH_FORMATS),
        ):
            for element in list(link.findall(role)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                url = mesh.get("filename", "")
                try:
                    source = _mesh_path(url, model, packages)
                    usable = _usable_mesh(source, formats)
                except ValueError as err:
                    if "unknown package" in str(err):
                        raise
                    if role == "collision":
                        raise ValueError(
                            f"{model}: link {link.get('name')!r}: collision mesh {url!r}: {err}"
                        ) from None
                    link.remove(element)
                    reason = "not shipped" if "no such file" in str(err) else str(err)
                    prepared.dropped.append(f"{Path(url).name} ({reason})")
                    continue
                if usable != source:
                    prepared.converted.append((source, usable))
                mesh.set("filename", usable.resolve().as_uri())
    prepared.text = ElementTree.tostring(root, encoding="unicode")
    return prepared


@functools.cache
def prepared_urdf(model: str, package_names: tuple[str, ...], package_paths: tuple[str, ...]):
    """:func:`prepare_urdf`, once per model and package set; the dropped visuals are
    logged once (a warning)."""
    packages = PackageMap.MakeEmpty()
    for name, path in zip(package_names, package_paths, strict=True):
        packages.Add(name, path)
    prepared = prepare_urdf(Path(model), packages)
    if prepared.dropped:
        _LOG.warning(
            "%s: %d visual mesh(es) left out (visual only; the dynamics and collision "
            "geometry are complete): %s",
            Path(model).name,
            len(prepared.dropped),
            "; ".join(prepared.dropped),
        )
    return prepared


def sha256_of(path: Path) -> str:
    """The SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()
