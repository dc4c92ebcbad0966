"""The model package ``mmvs_drake_models``: where its files are and how URLs resolve.

The models live in the repository's top-level ``models/`` folder, the ROS package
``mmvs_drake_models`` of ``models/package.xml``, installed with the Python package as
``mmvs_drake.models``. Drake's parser loads them by ``package://mmvs_drake_models/<file>``
URLs through :func:`make_parser`.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant

#: Name of the package of the models (``models/package.xml``).
PACKAGE_NAME = "mmvs_drake_models"
#: Prefix of the URLs of the model files: ``package://mmvs_drake_models/``.
PACKAGE_URL_PREFIX = f"package://{PACKAGE_NAME}/"


def _default_models_dir() -> Path:
    """The installed ``mmvs_drake.models`` folder, or ``models/`` of a source tree.

    The source tree is the fallback for a checkout put on ``sys.path`` without an
    install, or an editable install that does not map ``models/``.
    """
    try:
        return Path(str(importlib.resources.files("mmvs_drake.models")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "models"


#: Folder of the package ``mmvs_drake_models`` (its ``package.xml`` and the model
#: files); ``MMVS_MODELS_DIR`` overrides it with another such folder.
MODELS_DIR = Path(os.environ.get("MMVS_MODELS_DIR") or _default_models_dir())


def model_url(name: str) -> str:
    """The ``package://mmvs_drake_models/<name>`` URL of the model file ``name``."""
    return PACKAGE_URL_PREFIX + name


def model_path(name: str) -> Path:
    """Absolute path of the model file ``name`` in :data:`MODELS_DIR`.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (the message names the full path).
    """
    path = Path(name) if Path(name).is_absolute() else MODELS_DIR / name
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    return path


def package_map() -> PackageMap:
    """A PackageMap holding only the package ``mmvs_drake_models`` at :data:`MODELS_DIR`.

    Raises
    ------
    FileNotFoundError
        If ``MODELS_DIR/package.xml`` does not exist.
    ValueError
        If that ``package.xml`` names another package.
    """
    package_xml = MODELS_DIR / "package.xml"
    if not package_xml.is_file():
        raise FileNotFoundError(f"package file not found: {package_xml}")
    packages = PackageMap.MakeEmpty()
    packages.AddPackageXml(package_xml)
    if not packages.Contains(PACKAGE_NAME):
        raise ValueError(
            f"{package_xml} must name the package {PACKAGE_NAME!r}, "
            f"got {packages.GetPackageNames()}"
        )
    return packages


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser of ``plant`` that resolves ``package://mmvs_drake_models/`` URLs."""
    parser = Parser(plant)
    parser.package_map().AddMap(package_map())
    return parser


def resolve_url(url: str) -> Path:
    """The file of a ``package://mmvs_drake_models/...`` URL (as Drake's parser resolves it).

    Raises
    ------
    ValueError
        If ``url`` is not a URL of the package ``mmvs_drake_models``.
    FileNotFoundError
        If the file does not exist (the message names the URL and the path).
    """
    if not url.startswith(PACKAGE_URL_PREFIX):
        raise ValueError(f"{url!r} is not a URL of the form {PACKAGE_URL_PREFIX}<file>")
    path = MODELS_DIR / url[len(PACKAGE_URL_PREFIX) :]
    if not path.is_file():
        raise FileNotFoundError(f"{url}: no such file {path}")
    return Path(package_map().ResolveUrl(url))
