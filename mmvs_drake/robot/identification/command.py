"""``mmvs identify``: identify χ of a robot's multibody plant, validate it, write a χ file.

:func:`identify` runs an excitation of the multibody plant of a differential
robot (``--robot NAME``, default :data:`~mmvs_drake.robot.description.DEFAULT_ROBOT`), fits χ
(:func:`~mmvs_drake.robot.identification.least_squares.identify_chi`),
scores it on a run with another seed, prints the report and writes a χ file:
``--out FILE.yaml`` (default ``results/identify/<the robot's χ file name>``,
:func:`default_out_path`). The robot's shipped χ file (its description's
``plants.reduced.chi``, :func:`chi_identified_path`, which every later run of the
reduced plant reads) is replaced only with ``--write-model``, and only in a
source checkout: an installed package's copy is refused, as is an ``--out``
inside the models folder. An omnidirectional robot is refused: it has no
Martins χ. :func:`add_arguments` declares the command's options and
:func:`identify_from_args` runs it from them.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import sysconfig
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from mmvs_drake.robot import package
from mmvs_drake.robot.description import DEFAULT_ROBOT, Robot, load_robot
from mmvs_drake.robot.identification.least_squares import (
    METHOD,
    PARAMETER_NAMES,
    IdentificationResult,
    identify_chi,
)
from mmvs_drake.robot.identification.runs import run_excitation
from mmvs_drake.robot.identification.validation import ValidationMetrics, validate_fit
from mmvs_drake.robot.martins import CHI_P3DX_WITHOUT_LASER, validate_chi
from mmvs_drake.robot.plant_params import MultibodyRobotParams, default_plant_config
from mmvs_drake.robot.plants import robot_plant_params


def chi_identified_path(robot: Robot) -> Path:
    """The file :func:`identify` writes for ``robot`` by default: its description's
    ``plants.reduced.chi`` (a ``package://mmvs_drake_models/`` URL of a χ file) in the
    models folder."""
    url = robot.description.plants.reduced.chi
    if not isinstance(url, str) or not url.startswith(package.PACKAGE_URL_PREFIX):
        raise ValueError(
            f"robot {robot.name!r}: plants.reduced.chi must be a URL "
            f"{package.PACKAGE_URL_PREFIX}<file>, got {url!r}"
        )
    return Path(package.MODELS_DIR) / url[len(package.PACKAGE_URL_PREFIX) :]


def identification_plant(robot: Robot) -> MultibodyRobotParams:
    """The multibody plant χ is identified on: the robot's, at 1 ms steps
    (``default_plant_config``), as the shipped χ files were identified."""
    params = robot_plant_params(robot, "multibody")
    return dataclasses.replace(params, plant_config=default_plant_config())


#: The folder :func:`identify` writes its χ file into by default (relative to the
#: current folder, as ``mmvs run`` writes ``results/SCENARIO``).
DEFAULT_OUT_DIR = Path("results") / "identify"


def default_out_path(robot: Robot | str | None = None) -> Path:
    """Where :func:`identify` writes ``robot``'s χ by default: ``results/identify/`` and
    the name of the robot's shipped χ file (e.g. ``mobile_manipulator_chi.yaml``)."""
    return DEFAULT_OUT_DIR / chi_identified_path(robot).name


def _installed_location(path: Path) -> Path | None:
    """The site-packages folder that holds ``path`` (an installed package), or None."""
    path = path.resolve()
    for key in ("purelib", "platlib"):
        site = Path(sysconfig.get_paths()[key]).resolve()
        if path.is_relative_to(site):
            return site
    for parent in path.parents:
        if parent.name in ("site-packages", "dist-packages"):
            return parent
    return None


def _destination(robot: Robot, out: Path | None, write_model: bool) -> Path:
    """The χ file :func:`identify` writes, checked before anything runs.

    Raises
    ------
    ValueError
        For ``out`` with ``write_model``, ``write_model`` on an installed
        package's file, or an ``out`` inside the shipped models folder.
    """
    shipped = chi_identified_path(robot)
    if write_model:
        if out is not None:
            raise ValueError(
                "--out and --write-model: give one (--write-model writes the "
                f"robot's χ file {shipped})"
            )
        site = _installed_location(shipped)
        if site is not None:
            raise ValueError(
                f"--write-model: {shipped} belongs to the package installed in {site}, "
                "which is not changed; write to --out and use that file with "
                "--plant reduced --set robot.plant.chi=FILE"
            )
        return shipped
    out = Path(out) if out is not None else default_out_path(robot)
    if out.resolve().is_relative_to(Path(package.MODELS_DIR).resolve()):
        raise ValueError(
            f"--out {out}: is in the shipped models folder {package.MODELS_DIR}; "
            f"--write-model (without --out) replaces the robot's χ file {shipped.name}"
        )
    return out


def _refuse_omnidirectional(robot: Robot) -> None:
    if robot.holonomic:
        raise ValueError(
            f"mmvs identify: robot {robot.name!r} is {robot.kind}; only a differential "
            "platform has a Martins χ to identify (an omnidirectional platform's "
            "parameters are its description's plants.reduced.chi)"
        )


DESCRIPTION = (
    "Identify the Martins parameters χ of the MULTIBODY robot from an excitation run "
    "(state-variable-filter least squares), validate them on a run with another seed "
    "and write them to a YAML file (--out; the robot's own χ file only with --write-model)."
)


def chi_yaml_text(
    chi: np.ndarray,
    duration_s: float,
    seed: int,
    fit_u_percent: float,
    fit_w_percent: float,
    date: str,
    comment_lines: Sequence[str] = (),
) -> str:
    """The text of a χ file (e.g. ``models/mobile_manipulator_chi.yaml``): ``chi`` and the
    metadata keys, comments first."""
    chi = validate_chi("chi", chi)
    mapping = {
        "chi": [float(f"{c:.6g}") for c in chi],
        "method": METHOD,
        "duration": float(duration_s),
        "seed": int(seed),
        "fit_u_percent": round(float(fit_u_percent), 2),
        "fit_w_percent": round(float(fit_w_percent), 2),
        "date": str(date),
    }
    header = "".join(f"# {line}\n" if line else "#\n" for line in comment_lines)
    return header + yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None)


def _format_row(name: str, values: Sequence[float], fmt: str = "{:>11.5g}") -> str:
    return f"{name:<22}" + "".join(fmt.format(float(x)) for x in values)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``mmvs identify`` on ``parser``."""
    parser.add_argument(
        "--robot",
        default=DEFAULT_ROBOT,
        metavar="NAME",
        help="the robot (models/robots/NAME.yaml, a differential one; default %(default)s)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=90.0,
        metavar="S",
        help="length of the excitation run that χ is fitted on (s; default %(default)g)",
    )
    parser.add_argument(
        "--seed", type=int, default=1, help="seed of the excitation run (default %(default)s)"
    )
    parser.add_argument(
        "--validation-duration",
        type=float,
        default=40.0,
        metavar="S",
        help="length of the validation run (s; default %(default)g)",
    )
    parser.add_argument(
        "--validation-seed",
        type=int,
        default=2,
        help="seed of the validation run, different from --seed (default %(default)s)",
    )
    parser.add_argument(
        "--noise-std-u",
        type=float,
        default=0.0,
        metavar="M_S",
        help="std of the Gaussian noise added to the measured u (m/s; default %(default)g)",
    )
    parser.add_argument(
        "--noise-std-w",
        type=float,
        default=0.0,
        metavar="RAD_S",
        help="std of the Gaussian noise added to the measured ω (rad/s; default %(default)g)",
    )
    parser.add_argument(
        "--filter-bandwidth",
        type=float,
        default=10.0,
        metavar="RAD_S",
        help="bandwidth λ of the state-variable filter (rad/s; default %(default)g)",
    )
    _add_output_arguments(parser)


def _add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """``--out`` and ``--write-model``: where ``mmvs identify`` writes χ."""
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.yaml",
        help=f"χ file to write (default {DEFAULT_OUT_DIR}/ and the name of the robot's χ "
        "file, e.g. mobile_manipulator_chi.yaml); a run reads it with "
        "--plant reduced --set robot.plant.chi=FILE.yaml",
    )
    parser.add_argument(
        "--write-model",
        action="store_true",
        help="replace the robot's shipped χ file instead (the file its description names, "
        "e.g. models/mobile_manipulator_chi.yaml, read by every later run of the reduced "
        "plant); refused for an installed package",
    )


def _print_report(
    result: IdentificationResult, metrics: ValidationMetrics, published: ValidationMetrics
) -> None:
    """Print χ, its standard errors and the validation fits."""
    print()
    print(_format_row("", [], "") + "".join(f"{n:>11}" for n in PARAMETER_NAMES))
    print(_format_row("chi", result.chi))
    print(_format_row("std error", result.std_errors))
    print(_format_row("relative std error", result.std_errors / np.abs(result.chi), "{:>11.2%}"))
    print(
        f"condition number {result.condition_number:.3g}, residual rms "
        f"u {result.residual_rms[0]:.3g} m/s, ω {result.residual_rms[1]:.3g} rad/s, "
        f"{result.num_samples} samples"
    )
    print(
        f"validation fit: u {metrics.fit_u_percent:.2f} %, ω {metrics.fit_w_percent:.2f} % "
        f"(rmse {metrics.rmse[0]:.3g} m/s, {metrics.rmse[1]:.3g} rad/s)"
    )
    print(
        f"published Pioneer 3DX χ (Martins et al.) on the same run: "
        f"u {published.fit_u_percent:.2f} %, ω {published.fit_w_percent:.2f} %"
    )


def _comment_lines(
    result: IdentificationResult,
    command: str,
    noise_std: tuple[float, float],
    validation_seed: int,
    validation_duration_s: float,
    robot: Robot,
) -> list[str]:
    """The comment header of the χ file: provenance and the fit's figures."""
    if robot.name == DEFAULT_ROBOT:  # the header of the committed file, unchanged
        head = [
            "Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot (mmvs_drake.robot.",
            "multibody_plant with default parameters), identified by",
        ]
    else:
        head = [
            f"Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot {robot.name!r}",
            "(mmvs_drake.robot.multibody_plant with its parameters), identified by",
        ]
    return [
        *head,
        "mmvs_drake.robot.identification. Generated file: regenerate, do not edit.",
        f"command: {command.strip()}",
        f"filter bandwidth λ = {result.filter_bandwidth_rad_s:g} rad/s, "
        f"noise std (u, ω) = {noise_std}",
        "std errors (Newey-West): " + ", ".join(f"{s:.3g}" for s in result.std_errors),
        f"condition number {result.condition_number:.3g}",
        f"validation: seed {validation_seed}, {validation_duration_s:g} s "
        "(fit_*_percent are on this run)",
    ]


def identify(
    duration_s: float = 90.0,
    seed: int = 1,
    validation_duration_s: float = 40.0,
    validation_seed: int = 2,
    noise_std: tuple[float, float] = (0.0, 0.0),
    filter_bandwidth_rad_s: float = 10.0,
    out: Path | None = None,
    command: str = "mmvs identify",
    robot: str = DEFAULT_ROBOT,
    write_model: bool = False,
) -> Path:
    """Identify χ of ``robot``'s multibody plant, validate it on another run, write it.

    ``robot`` is a robot's name (or the path of its description). The file
    written is ``out`` (default :func:`default_out_path`), or with
    ``write_model`` the robot's shipped χ file (:func:`chi_identified_path`).
    ``command`` is recorded in the file's header. Returns the file written.
    Raises ``ValueError``, before any run, if ``validation_seed`` equals
    ``seed`` (the validation must be new data), for an omnidirectional robot,
    for ``out`` with ``write_model``, for ``write_model`` on an installed
    package, or for an ``out`` in the models folder; and if the excitation
    exceeds the robot's velocity limits.
    """
    description = load_robot(robot)
    _refuse_omnidirectional(description)
    out = _destination(description, out, write_model)
    if seed == validation_seed:
        raise ValueError(
            "--validation-seed must differ from --seed (the validation must be new data)"
        )
    noise_std = (float(noise_std[0]), float(noise_std[1]))
    print(f"excitation run: {description.name} multibody plant, {duration_s:g} s, seed {seed}")
    plant = identification_plant(description)
    data = run_excitation(description, plant, duration_s, seed, noise_std=noise_std)
    result = identify_chi(
        data.t, data.v_ref[:, :2], data.v_p_measured, filter_bandwidth_rad_s=filter_bandwidth_rad_s
    )
    print(f"validation run: multibody plant, {validation_duration_s:g} s, seed {validation_seed}")
    validation = run_excitation(
        description, plant, validation_duration_s, validation_seed, noise_std=noise_std
    )
    metrics = validate_fit(result.chi, validation)
    published = validate_fit(CHI_P3DX_WITHOUT_LASER, validation)
    _print_report(result, metrics, published)

    comments = _comment_lines(
        result, command, noise_std, validation_seed, validation_duration_s, description
    )
    text = chi_yaml_text(
        result.chi,
        duration_s,
        seed,
        metrics.fit_u_percent,
        metrics.fit_w_percent,
        datetime.date.today().isoformat(),
        comments,
    )
    _write(out, text, None if write_model else chi_identified_path(description))
    return out


def _write(out: Path, text: str, shipped: Path | None) -> None:
    """Write ``text`` to ``out`` and say so; with ``shipped`` (``out`` is not the robot's
    χ file), how a run reads ``out`` and how to replace ``shipped`` instead."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    if shipped is not None:
        print(
            f"  a run reads it with --plant reduced --set robot.plant.chi={out}; --write-model "
            f"replaces the robot's χ file {shipped.name} instead"
        )


def _command_line(args: argparse.Namespace) -> str:
    """The ``mmvs identify`` command that reproduces ``args``, every option spelled out."""
    robot = getattr(args, "robot", DEFAULT_ROBOT)
    words = [
        "mmvs identify",
        *([f"--robot {robot}"] if robot != DEFAULT_ROBOT else []),
        f"--duration {args.duration:g}",
        f"--seed {args.seed}",
        f"--validation-duration {args.validation_duration:g}",
        f"--validation-seed {args.validation_seed}",
        f"--noise-std-u {args.noise_std_u:g}",
        f"--noise-std-w {args.noise_std_w:g}",
        f"--filter-bandwidth {args.filter_bandwidth:g}",
    ]
    if getattr(args, "write_model", False):
        words.append("--write-model")
    elif args.out is not None:
        words.append(f"--out {args.out}")
    return " ".join(words)


def identify_from_args(args: argparse.Namespace) -> int:
    """Run :func:`identify` with the options of :func:`add_arguments`; return the exit code."""
    identify(
        duration_s=args.duration,
        seed=args.seed,
        validation_duration_s=args.validation_duration,
        validation_seed=args.validation_seed,
        noise_std=(args.noise_std_u, args.noise_std_w),
        filter_bandwidth_rad_s=args.filter_bandwidth,
        out=args.out,
        command=_command_line(args),
        robot=getattr(args, "robot", DEFAULT_ROBOT),
        write_model=getattr(args, "write_model", False),
    )
    return 0
