"""The wheel: what pyproject.toml puts in it, and an experiment run from an installed wheel.

The slow test builds the wheel of this repository offline (``pip wheel
--no-build-isolation`` with this interpreter's setuptools), installs it with
``--no-deps`` into a fresh venv whose dependencies are this interpreter's
site-packages (through a ``.pth`` file, so nothing is downloaded), and runs
``mmvs run experiment1`` (3 s) from a directory outside the repository: the models
and the χ file must come from the installed package.
"""

from __future__ import annotations

import fnmatch
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Not copied into the source tree that the wheel is built from.
NOT_SOURCES = shutil.ignore_patterns(
    ".git",
    ".venv",
    "results",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    ".ipynb_checkpoints",
)


def _pyproject() -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    with (REPO / "pyproject.toml").open("rb") as stream:
        return tomllib.load(stream)


def _folders(root: Path) -> list[Path]:
    """``root`` and the folders under it, less caches and hidden folders."""
    below = [
        p
        for p in root.rglob("*")
        if p.is_dir()
        and not any(part == "__pycache__" or part.startswith(".") for part in p.parts)
    ]
    return [root, *below]


def _package_of(folder: Path) -> str:
    """The package a folder of the source tree installs as (``models/`` as mmvs_drake.models)."""
    models = REPO / "models"
    if folder.is_relative_to(models):
        return ".".join(("mmvs_drake", "models", *folder.relative_to(models).parts))
    return ".".join(folder.relative_to(REPO).parts)


def test_pyproject_lists_every_folder_and_its_data_files():
    # A folder left out of `packages` is not installed, and setuptools prints a 40-line
    # "Package would be ignored" banner for it (Python imports any folder as a package).
    setuptools_config = _pyproject()["tool"]["setuptools"]
    assert setuptools_config["package-dir"] == {"mmvs_drake.models": "models"}
    folders = {
        _package_of(folder): folder
        for folder in _folders(REPO / "mmvs_drake") + _folders(REPO / "models")
    }
    assert sorted(setuptools_config["packages"]) == sorted(folders)
    assert {"mmvs_drake.models.robots", "mmvs_drake.scenarios.catalogues"} <= set(folders)
    data = setuptools_config["package-data"]
    for package, folder in folders.items():
        for path in folder.iterdir():
            if path.is_file() and path.suffix not in (".py", ".pyc"):
                patterns = data.get(package, [])
                assert any(fnmatch.fnmatch(path.name, p) for p in patterns), (package, path.name)
    assert (REPO / "models" / "package.xml").is_file()


def _cannot_build_wheels() -> str:
    """Why this interpreter cannot build a wheel without downloading, or ''."""
    try:
        import setuptools
    except ModuleNotFoundError:
        return "setuptools is not installed"
    version = tuple(int(part) for part in setuptools.__version__.split(".")[:2])
    if version >= (70, 1):
        return ""  # bdist_wheel is part of setuptools
    try:
        import wheel  # noqa: F401
    except ModuleNotFoundError:
        return (
            f"setuptools {setuptools.__version__} needs the `wheel` package to build wheels; "
            "the dev extra installs setuptools>=70.1 (make)"
        )
    return ""


def _run(args: list, cwd: Path, env: dict, timeout_s: float) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [str(a) for a in args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    assert result.returncode == 0, (
        f"{args} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
    )
    return result


def _site_dirs() -> list[Path]:
    """The folders of ``sys.path`` that hold installed distributions, in import order."""
    dirs = []
    for entry in sys.path:
        path = Path(entry or ".").resolve()
        if path.is_dir() and path != REPO and path not in dirs and any(path.glob("*.dist-info")):
            dirs.append(path)
    return dirs


def _dependencies_view(folder: Path) -> Path:
    """``folder`` filled with links to this interpreter's site-packages, less mmvs_drake.

    Without the mmvs_drake entries (an editable install of the repository and
    its metadata), pip sees no installed mmvs_drake and Python cannot import
    another copy of it.
    """
    folder.mkdir()
    for site_dir in _site_dirs():
        for entry in site_dir.iterdir():
            skip = entry.name.startswith(("mmvs_drake", "__editable__")) or entry.suffix == ".pth"
            if not skip and not (folder / entry.name).exists():
                (folder / entry.name).symlink_to(entry)
    return folder


@pytest.mark.slow
def test_installed_wheel_runs_experiment1_from_another_directory(tmp_path):
    reason = _cannot_build_wheels()
    if reason:
        pytest.skip(reason)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MMVS_MODELS_DIR")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    timings = {}

    start = time.perf_counter()
    source = tmp_path / "source"  # a copy: building in place would leave build/ in the repo
    shutil.copytree(REPO, source, ignore=NOT_SOURCES, symlinks=True)
    dist = tmp_path / "dist"
    pip = [sys.executable, "-m", "pip"]
    offline = ["--quiet", "--no-deps", "--no-index"]
    build = _run(
        [*pip, "wheel", *offline, "--no-build-isolation", "-w", dist, source], tmp_path, env, 300
    )
    assert "would be ignored" not in build.stdout + build.stderr  # a folder left unlisted
    (wheel,) = dist.glob("mmvs_drake-*.whl")
    timings["build_s"] = time.perf_counter() - start

    start = time.perf_counter()
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp_path, env, 120)
    python = venv / "bin" / "python"
    site_packages = _run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        tmp_path,
        env,
        60,
    ).stdout.strip()
    dependencies = _dependencies_view(tmp_path / "dependencies")
    (Path(site_packages) / "mmvs_dependencies.pth").write_text(f"{dependencies}\n")
    _run([*pip, "--python", python, "install", *offline, wheel], tmp_path, env, 300)
    timings["install_s"] = time.perf_counter() - start

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run(
        [
            python,
            "-c",
            "import mmvs_drake, mmvs_drake.robot.package as m; "
            "print(mmvs_drake.__file__); print(m.MODELS_DIR)",
        ],
        elsewhere,
        env,
        120,
    ).stdout.split()
    assert all(Path(p).is_relative_to(venv) for p in where), where
    assert Path(where[1]) == Path(where[0]).parent / "models"

    # 3 s, not 2: final_max_abs_feature_error_px is over the last 2 s and is NaN (null)
    # while a feature is unseen, as before the first camera frame at t = 0.
    start = time.perf_counter()
    out = tmp_path / "out"
    _run(
        [venv / "bin" / "mmvs", "run", "experiment1", "--duration", "3", "--out", out],
        elsewhere,
        env,
        600,
    )
    timings["run_s"] = time.perf_counter() - start
    metrics = json.loads((out / "metrics.json").read_text())
    assert math.isfinite(metrics["final_max_abs_feature_error_px"])
    assert not (elsewhere / "results").exists()  # --out was honoured
    print("wheel test timings:", {k: round(v, 1) for k, v in timings.items()})
