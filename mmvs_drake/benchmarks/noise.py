"""``mmvs bench noise``: the true error against the chatter of the commands, at each camera
noise, for the noise-robust design and each of its ablations (docs/paper.md#noise-tradeoff).

``mmvs bench noise [--scenario NAME] [--noise PX ...] [--ablations NAME ...]
[--duration S] [--seed N] [--out DIR]``

Each (ablation, noise) pair is one run of the scenario (Experiment II, multibody plant,
60 s from the paper's ξ(0) by default), one after the other in this process. The table
(printed, and ``DIR/tradeoff.md``) gives the true final error
(``true_final_max_abs_feature_error_px``), the measured one, the chatter of v_c, v_ref and
the measured v of the forward channel u (docs/paper.md#chatter-metric), the fraction of the
run v_ref[u]'s rate sits at its acceleration limit, and the fraction χ̂ spends on its box's
edge;
``DIR/tradeoff.png`` plots the true error against the chatter of v_ref[u], one line per
ablation through its noise levels; ``DIR/tradeoff.json`` holds the rows.
"""

import argparse
import json
from pathlib import Path

import numpy as np

#: The ablations: name → (what it is, its ``--set`` overrides). "derived" is the design
#: itself; the next three remove one part of it each; "dead_zone_only" keeps only the dead
#: zone; "paper" removes all three (the loop before).
ABLATIONS = {
    "derived": ("derived α-β gains, dead zone, second-order filter (the design)", []),
    "fixed_gains": (
        "the fixed α-β gains 0.2653, 0.0408",
        ["controller.noise_design.estimator_gains=fixed"],
    ),
    "no_dead_zone": ("no dead zone", ["controller.noise_design.dead_zone=false"]),
    "first_order": (
        "first-order reference filter, τ_f = 0.1 s",
        [
            "controller.adaptive.reference_filter_order=1",
            "controller.adaptive.reference_filter_s=0.1",
        ],
    ),
    "dead_zone_only": (
        "the dead zone alone: fixed gains, first-order filter",
        [
            "controller.noise_design.estimator_gains=fixed",
            "controller.adaptive.reference_filter_order=1",
            "controller.adaptive.reference_filter_s=0.1",
        ],
    ),
    "paper": (
        "none of the three: fixed gains, no dead zone, first-order filter",
        [
            "controller.noise_design.estimator_gains=fixed",
            "controller.noise_design.dead_zone=false",
            "controller.adaptive.reference_filter_order=1",
            "controller.adaptive.reference_filter_s=0.1",
        ],
    ),
}
NOISE_LEVELS_PX = (0.5, 1.0, 2.0, 5.0)
#: χ̂ is on its box's edge when within this fraction of the box's width of a bound.
EDGE_FRACTION = 1e-3


def edge_fraction(chi_hat: np.ndarray, lower, upper) -> float:
    """The fraction of the samples of χ̂ (N×l) with an entry on its box's edge (within
    :data:`EDGE_FRACTION` of the box's width of a bound)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    tolerance = EDGE_FRACTION * (upper - lower)
    chi = np.atleast_2d(np.asarray(chi_hat, dtype=float))
    return float(np.mean(np.any((chi <= lower + tolerance) | (chi >= upper - tolerance), axis=1)))


def run_one(scenario: str, ablation: str, noise_px: float, duration_s=None, seed=None) -> dict:
    """One run's row (module docstring)."""
    from mmvs_drake.experiments.run import RunSpec, run_scenario

    overrides = [f"camera.noise_std_px={noise_px!r}", *ABLATIONS[ablation][1]]
    loaded = RunSpec(scenario, overrides, duration_s=duration_s, seed=seed).load()
    result = run_scenario(loaded, None, figures=False, replay=False)
    m = result.metrics
    row = {
        "ablation": ablation,
        "noise_px": float(noise_px),
        "true_error_px": m["true_final_max_abs_feature_error_px"],
        "measured_error_px": m["final_max_abs_feature_error_px"],
        "chatter_v_c_u": None if m["chatter_v_c"] is None else m["chatter_v_c"][0],
        "chatter_v_ref_u": m["chatter_v_ref"][0],
        "chatter_v_u": m["chatter_v"][0],
        "rate_at_limit_u": m["v_ref_rate_at_limit_fraction"][0],
        "chi_hat_final": m["chi_hat_final"],
        "chi_hat_on_edge": None,
    }
    adaptive = getattr(result.experiment.scenario.controller.config, "adaptive", None)
    if "chi_hat" in result.signals and adaptive is not None:
        row["chi_hat_on_edge"] = edge_fraction(
            result.signals["chi_hat"], adaptive.chi_min, adaptive.chi_max
        )
    return row


def run_grid(
    scenario: str = "experiment2",
    noises=NOISE_LEVELS_PX,
    ablations=tuple(ABLATIONS),
    duration_s=None,
    seed=None,
    progress: bool = False,
) -> list[dict]:
    """Every (ablation, noise) run, one after the other: their rows."""
    rows = []
    for ablation in ablations:
        for noise in noises:
            row = run_one(scenario, ablation, noise, duration_s, seed)
            if progress:
                true, chatter = row["true_error_px"], row["chatter_v_ref_u"]
                print(f"  {ablation:13s} {noise:4g} px: true {true:.3g} px, "
                      f"chatter v_ref[u] {chatter:.3g} m/s", flush=True)  # fmt: skip
            rows.append(row)
    return rows


def _cell(value, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}"


def _percent(fraction) -> str:
    return "—" if fraction is None else f"{100 * fraction:.1f} %"


def tradeoff_markdown(rows: list[dict]) -> str:
    """The table of the rows: one line per (ablation, noise)."""
    from mmvs_drake.experiments.markdown import markdown_table

    header = [
        "ablation", "noise (px)", "true error (px)", "measured error (px)",
        "chatter v_c[u] (m/s)", "chatter v_ref[u] (m/s)", "chatter u (m/s)",
        "v_ref[u] rate at its limit", "χ̂ on its box's edge",
    ]  # fmt: skip
    cells = [
        [
            r["ablation"], _cell(r["noise_px"]), _cell(r["true_error_px"]),
            _cell(r["measured_error_px"]), _cell(r["chatter_v_c_u"], 2),
            _cell(r["chatter_v_ref_u"], 2), _cell(r["chatter_v_u"], 2),
            _percent(r["rate_at_limit_u"]), _percent(r["chi_hat_on_edge"]),
        ]
        for r in rows
    ]  # fmt: skip
    return markdown_table(header, cells) + "\n"


def tradeoff_figure(rows: list[dict]):
    """True final error against the chatter of v_ref[u] (log-log), one line per ablation
    through its noise levels, each point labelled with its noise."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    markers = "os^vPD"
    for k, ablation in enumerate(dict.fromkeys(r["ablation"] for r in rows)):
        mine = sorted((r for r in rows if r["ablation"] == ablation), key=lambda r: r["noise_px"])
        x = [r["chatter_v_ref_u"] for r in mine]
        y = [r["true_error_px"] for r in mine]
        ax.plot(x, y, marker=markers[k % len(markers)], lw=1.0, label=ablation)
        for r, xi, yi in zip(mine, x, y, strict=True):
            ax.annotate(f"{r['noise_px']:g}", (xi, yi), textcoords="offset points",
                        xytext=(4, 3), fontsize=7)  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axhline(4.0, color="0.5", ls=":", lw=0.8)
    ax.text(0.01, 4.0, "4 px, the paper's bound", va="bottom", fontsize=7,
            transform=ax.get_yaxis_transform())  # fmt: skip
    ax.set_xlabel("chatter of $v_{ref}[u]$ (m/s, RMS about its 1 s mean, t ≥ 30 s)")
    ax.set_ylabel("true final max $|\\tilde\\xi|$ (px)")
    ax.set_title("Error against chatter; labels: camera noise (px)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_outputs(rows: list[dict], out_dir: Path) -> list[Path]:
    """``tradeoff.md``, ``tradeoff.png`` (small: 100 dpi) and ``tradeoff.json`` in out_dir."""
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "tradeoff.md", out_dir / "tradeoff.png", out_dir / "tradeoff.json"]
    paths[0].write_text(tradeoff_markdown(rows))
    fig = tradeoff_figure(rows)
    fig.savefig(paths[1], dpi=100)
    plt.close(fig)
    paths[2].write_text(json.dumps(rows, indent=1) + "\n")
    return paths


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="experiment2")
    parser.add_argument("--noise", type=float, nargs="+", default=list(NOISE_LEVELS_PX),
                        metavar="PX", help="camera noise std (px)")  # fmt: skip
    parser.add_argument("--ablations", nargs="+", default=list(ABLATIONS), choices=ABLATIONS)
    parser.add_argument("--duration", type=float, default=None, help="s (the scenario's)")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--out", default="results/noise_tradeoff", help="output folder")
    args = parser.parse_args(argv)
    print(f"{len(args.ablations)} ablations x {len(args.noise)} noise levels of {args.scenario}:")
    for name in args.ablations:
        print(f"  {name}: {ABLATIONS[name][0]}")
    rows = run_grid(args.scenario, args.noise, args.ablations, args.duration, args.seed, True)
    print()
    print(tradeoff_markdown(rows))
    for path in write_outputs(rows, Path(args.out)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
