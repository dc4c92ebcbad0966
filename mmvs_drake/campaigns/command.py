"""``mmvs sweep`` and ``mmvs report``: the campaign subcommands of the ``mmvs`` command.

::

    mmvs sweep SCENARIO --runs N --vary KEY=DIST [--vary ...] --out DIR
               [--controllers A,B,...] [--seed S] [--save-signals]
               [--workers N [--dashboard] | --scheduler ADDRESS
                [--tls-ca-file CA --tls-cert CERT --tls-key KEY]]
               [--plant P] [--robot NAME] [--camera C] [--duration S]
               [--set KEY=VALUE ...] [--bound-px B]
    mmvs report DIR [--replay-check K]

This module imports nothing heavy: Dask, pandas and pyarrow load when a command runs.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING

from mmvs_drake.control.registry import split_choice, variant_layer

if TYPE_CHECKING:
    from mmvs_drake.campaigns.runner import CampaignSpec


def _controllers(text: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller in {text!r}")
    for name in names:
        try:
            variant_layer(*split_choice(name))
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return names


def _add_cluster_arguments(sweep: argparse.ArgumentParser) -> None:
    """Where the runs go: a local cluster (its size, its dashboard) or a scheduler (TLS)."""
    cluster = sweep.add_mutually_exclusive_group()
    cluster.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler: tls://HOST:8786 with the --tls-* files, or "
        "tcp://HOST:8786 unencrypted (on a network you trust)",
    )
    cluster.add_argument(
        "--workers", type=int, metavar="N", help="worker processes of the local cluster (cores)"
    )
    sweep.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the local cluster's Dask dashboard on 127.0.0.1 and print its URL "
        "(needs bokeh)",
    )
    for flag, what, key in (
        ("--tls-ca-file", "the CA that signed the cluster's certificates", "ca-file"),
        ("--tls-cert", "this client's certificate", "client.cert"),
        ("--tls-key", "this client's private key (if not in --tls-cert)", "client.key"),
    ):
        sweep.add_argument(
            flag,
            metavar="FILE",
            help=f"with --scheduler tls://…: {what}, PEM (default: Dask's config key "
            f"distributed.comm.tls.{key})",
        )


def _add_sweep_arguments(sweep: argparse.ArgumentParser) -> None:
    sweep.add_argument("scenario", help="scenario name (e.g. experiment2) or YAML path")
    sweep.add_argument("--runs", type=int, required=True, metavar="N", help="sampled cases")
    sweep.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="a scenario field (as --set takes it, q0[2] for a list's entry) and its "
        "distribution: uniform(a,b), normal(m,s), choice(a,b,...) or a list [a,b,...]",
    )
    sweep.add_argument("--out", required=True, metavar="DIR", help="the campaign's folder")
    sweep.add_argument(
        "--controllers",
        type=_controllers,
        default=["paper+adaptive"],
        metavar="A,B,...",
        help="controllers run on the same cases (mmvs list; default paper+adaptive)",
    )
    _add_cluster_arguments(sweep)
    sweep.add_argument("--seed", type=int, default=0, metavar="S", help="the campaign seed")
    sweep.add_argument(
        "--save-signals", action="store_true", help="save each run's signals (DIR/signals/)"
    )
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field in every run",
    )
    sweep.add_argument("--plant", choices=("multibody", "reduced"), help="robot plant")
    sweep.add_argument("--robot", metavar="NAME", help="the robot (mmvs list names them)")
    sweep.add_argument("--camera", choices=("geometric", "rendered"), help="camera model")
    sweep.add_argument("--duration", type=float, metavar="S", help="simulated time (s)")
    sweep.add_argument(
        "--bound-px",
        type=float,
        metavar="B",
        help="the pass rule's final-error bound before the noise allowance (default: the "
        "fault catalogue's)",
    )


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """An unencrypted scheduler's warning as one ``mmvs: warning: …`` line on stderr."""
    from mmvs_drake.campaigns.cluster import UnencryptedSchedulerWarning

    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, *rest, **kwargs):
            if issubclass(category, UnencryptedSchedulerWarning):
                print(f"mmvs: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, *rest, **kwargs)

        warnings.showwarning = show
        yield


def campaign_spec_from_args(args: argparse.Namespace) -> CampaignSpec:
    """The :class:`~mmvs_drake.campaigns.runner.CampaignSpec` of ``mmvs sweep``'s
    arguments."""
    from mmvs_drake.campaigns.runner import CampaignSpec

    return CampaignSpec(
        scenario=args.scenario,
        runs=args.runs,
        vary=list(args.vary),
        controllers=list(args.controllers),
        seed=args.seed,
        sets=list(args.set),
        plant=args.plant,
        robot=args.robot,
        camera=args.camera,
        duration_s=args.duration,
        bound_px=args.bound_px,
        save_signals=args.save_signals,
    )


def cmd_sweep(args) -> int:
    """``mmvs sweep``: runs (or resumes) the campaign, prints each controller's pass count."""
    from mmvs_drake.campaigns.cluster import scheduler_security
    from mmvs_drake.campaigns.report import summary_rows
    from mmvs_drake.campaigns.runner import run_campaign
    from mmvs_drake.campaigns.table import read_table

    if args.dashboard and args.scheduler:
        raise ValueError("--dashboard: for the local cluster only, not with --scheduler")
    security = scheduler_security(args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key)
    spec = campaign_spec_from_args(args)
    print(
        f"mmvs sweep {spec.scenario}: {spec.runs} cases x {len(spec.controllers)} "
        f"controller(s) -> {args.out}"
    )
    with _one_line_warnings():
        result = run_campaign(
            spec,
            args.out,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=True,
            security=security,
            dashboard=args.dashboard,
        )
    print(
        f"  ran {result.ran} run(s), {result.skipped} already done, in {result.wall_time_s:.1f} s"
    )
    for row in summary_rows(read_table(result.out_dir)):
        print(f"  {row['controller']:24s} passed {row['passed']}/{row['runs']}")
    print(f"  wrote {result.out_dir}/runs.parquet; next: mmvs report {result.out_dir}")
    return 0


def cmd_report(args) -> int:
    """``mmvs report``: report.md and the figures of a campaign's folder."""
    from mmvs_drake.campaigns.report import write_report

    path = write_report(args.dir, replay_check=args.replay_check)
    print(f"wrote {path} and its figures (fig_*.png)")
    return 0


def add_campaign_parsers(sub) -> None:
    """The ``sweep`` and ``report`` subcommands (added to ``mmvs``'s subparsers ``sub``)."""
    sweep = sub.add_parser(
        "sweep",
        help="run a Monte-Carlo campaign on Dask (resumable), one Parquet row per run",
        description="Sample --runs cases of --vary keys from --seed and run each with each of "
        "--controllers on a Dask cluster; a rerun skips the runs DIR/runs.parquet has.",
    )
    _add_sweep_arguments(sweep)
    sweep.set_defaults(func=cmd_sweep)
    report = sub.add_parser("report", help="report.md and figures of a campaign's table")
    report.add_argument("dir", metavar="DIR", help="the campaign's folder (mmvs sweep --out)")
    report.add_argument(
        "--replay-check",
        type=int,
        default=0,
        metavar="K",
        help="replay the K worst runs of each controller and show their metric beside the row's",
    )
    report.set_defaults(func=cmd_report)
