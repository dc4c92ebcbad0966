"""``mmvs identify``: identify χ of the multibody robot, validate it, write the χ file.

:func:`identify` runs an excitation of the multibody plant, fits χ
(:func:`~mmvs_drake.robot.identification.least_squares.identify_chi`),
scores it on a run with another seed, prints the report and writes
:data:`CHI_IDENTIFIED_PATH` (read by the scenarios and
``ReducedPlantParams.chi_file``). :func:`add_arguments` declares the
command's options and :func:`identify_from_args` runs it from them.
"""

from __future__ import annotations

import argparse
import datetime
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from mmvs_drake.robot.identification.least_squares import (
    METHOD,
    PARAMETER_NAMES,
    IdentificationResult,
    identify_chi,
)
from mmvs_drake.robot.identification.runs import run_excitation
from mmvs_drake.robot.identification.validation import ValidationMetrics, validate_fit
from mmvs_drake.robot.martins import validate_chi
from mmvs_drake.robot.models import MODELS_DIR, ROBOT_CHI_FILE
from mmvs_drake.robot.reduced_plant import ReducedPlantParams

#: Where :func:`identify` writes the identified χ by default (read by scenarios
#: and ``ReducedPlantParams.chi_file``).
CHI_IDENTIFIED_PATH = Path(MODELS_DIR) / ROBOT_CHI_FILE

DESCRIPTION = (
    "Identify the Martins parameters χ of the MULTIBODY robot from an excitation run "
    "(state-variable-filter least squares), validate them on a run with another seed "
    "and write them to a YAML file."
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
    """The text of the χ file (``models/mobile_manipulator_chi.yaml``): ``chi`` and the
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
    parser.add_argument(
        "--out",
        type=Path,
        default=CHI_IDENTIFIED_PATH,
        metavar="FILE.yaml",
        help="χ file to write (default models/mobile_manipulator_chi.yaml, the robot model's)",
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
        f"default reduced-plant χ on the same run: u {published.fit_u_percent:.2f} %, "
        f"ω {published.fit_w_percent:.2f} %"
    )


def _comment_lines(
    result: IdentificationResult,
    command: str,
    noise_std: tuple[float, float],
    validation_seed: int,
    validation_duration_s: float,
) -> list[str]:
    """The comment header of the χ file: provenance and the fit's figures."""
    return [
        "Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot (mmvs_drake.robot.",
        "multibody_plant with default parameters), identified by",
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
    out: Path = CHI_IDENTIFIED_PATH,
    command: str = "mmvs identify",
) -> Path:
    """Identify χ of the multibody robot, validate it on another run, write it to ``out``.

    ``command`` is recorded in the file's header. Returns ``out``. Raises
    ``ValueError`` if ``validation_seed`` equals ``seed`` (the validation
    must be new data).
    """
    if seed == validation_seed:
        raise ValueError(
            "--validation-seed must differ from --seed (the validation must be new data)"
        )
    noise_std = (float(noise_std[0]), float(noise_std[1]))
    print(f"excitation run: multibody plant, {duration_s:g} s, seed {seed}")
    data = run_excitation("multibody", duration_s, seed, noise_std=noise_std)
    result = identify_chi(
        data.t, data.v_ref[:, :2], data.v_p_measured, filter_bandwidth_rad_s=filter_bandwidth_rad_s
    )
    print(f"validation run: multibody plant, {validation_duration_s:g} s, seed {validation_seed}")
    validation = run_excitation(
        "multibody", validation_duration_s, validation_seed, noise_std=noise_std
    )
    metrics = validate_fit(result.chi, validation)
    published = validate_fit(ReducedPlantParams().chi_vector(), validation)
    _print_report(result, metrics, published)

    comments = _comment_lines(result, command, noise_std, validation_seed, validation_duration_s)
    text = chi_yaml_text(
        result.chi,
        duration_s,
        seed,
        metrics.fit_u_percent,
        metrics.fit_w_percent,
        datetime.date.today().isoformat(),
        comments,
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return out


def _command_line(args: argparse.Namespace) -> str:
    """The ``mmvs identify`` command that reproduces ``args``, every option spelled out."""
    words = [
        "mmvs identify",
        f"--duration {args.duration:g}",
        f"--seed {args.seed}",
        f"--validation-duration {args.validation_duration:g}",
        f"--validation-seed {args.validation_seed}",
        f"--noise-std-u {args.noise_std_u:g}",
        f"--noise-std-w {args.noise_std_w:g}",
        f"--filter-bandwidth {args.filter_bandwidth:g}",
    ]
    if Path(args.out).resolve() != CHI_IDENTIFIED_PATH.resolve():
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
    )
    return 0
