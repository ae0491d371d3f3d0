"""``vil stiffness``: the stiffness and damping of a learned model (K(x), or K(t))."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import config_option, info, output_option, split_csv, stage_config, warn

ModelPathArg = Annotated[Path, typer.Argument(metavar="MODEL.yaml", help="A vil.model artifact.")]
DemosPathOpt = Annotated[
    Path,
    typer.Option(
        "--demos",
        help="The demonstrations the model was learned from: they fix the sigma rescaling "
        "range and the grid.",
        show_default=False,
    ),
]
OutputOpt = Annotated[
    Path | None,
    output_option(
        "stiffness field (vil.stiffness)", "Without it, only the --plots figures are written."
    ),
]
ConfigOpt = Annotated[Path | None, config_option()]
SMinOpt = Annotated[
    float | None,
    typer.Option(help="Smallest stiffness eigenvalue [N/m] [default: 50].", show_default=False),
]
SMaxOpt = Annotated[
    float | None,
    typer.Option(help="Largest stiffness eigenvalue [N/m] [default: 300].", show_default=False),
]
SigmaMinOpt = Annotated[
    float | None,
    typer.Option(
        help="Lower end of the interval raw standard deviations are rescaled into before "
        "eq. 10 (dimensionless) [default: 1].",
        show_default=False,
    ),
]
SigmaMaxOpt = Annotated[
    float | None, typer.Option(help="Upper end of that interval [default: 4].", show_default=False)
]
K0Opt = Annotated[
    float | None,
    typer.Option(help="Slope parameter of eq. 11 [N/m] [default: 300].", show_default=False),
]
CenterOpt = Annotated[
    str | None,
    typer.Option(
        help="Centre of eq. 11: paper ((sigma_max - sigma_min)/2, as printed) or midpoint "
        "((sigma_max + sigma_min)/2) [default: midpoint].",
        show_default=False,
    ),
]
GridOpt = Annotated[
    int | None,
    typer.Option(
        help="Grid points per axis (2-D grid, and 3-D mid-planes) [default: 60].",
        show_default=False,
    ),
]
Grid3dOpt = Annotated[
    int | None,
    typer.Option(
        help="Points per axis of the coarse 3-D volume grid [default: 15].", show_default=False
    ),
]
MarginOpt = Annotated[
    float | None,
    typer.Option(
        help="Grid margin around the demonstrations, fraction of their extent [default: 0.15].",
        show_default=False,
    ),
]
DtOpt = Annotated[
    float | None,
    typer.Option(
        help="Rollout step for the along-the-motion evaluation [s] [default: 0.01].",
        show_default=False,
    ),
]
TolOpt = Annotated[
    float | None,
    typer.Option(
        help="Rollout stops within this distance of the target [units] [default: 0.001].",
        show_default=False,
    ),
]
MaxTimeOpt = Annotated[
    float | None, typer.Option(help="Rollout horizon [s] [default: 60].", show_default=False)
]
IndexOpt = Annotated[
    str | None,
    typer.Option(
        help="What indexes the stiffness: position (K(x), the paper) or time (K(t) from the "
        "time-aligned demonstrations, the baseline the paper argues against) "
        "[default: position].",
        show_default=False,
    ),
]
VariabilityOpt = Annotated[
    str | None,
    typer.Option(
        help="paper (Sigma_x of eq. 7) or across (its part across the local motion "
        "direction; index position) [default: paper].",
        show_default=False,
    ),
]
AlignmentOpt = Annotated[
    str | None,
    typer.Option(
        help="Index time: align the demonstrations by dtw or normalised time [default: dtw].",
        show_default=False,
    ),
]
AlongOpt = Annotated[
    str | None,
    typer.Option(
        help="Variability across: the along-motion stiffness, s_max or max_across "
        "[default: s_max].",
        show_default=False,
    ),
]
PlotsOpt = Annotated[
    Path | None,
    typer.Option(
        help="Folder for the paper's figures (Fig. 1, 2a-c, 3c-d) as PNG.", show_default=False
    ),
]
PrefixOpt = Annotated[
    str | None,
    typer.Option(
        help="File name prefix of the figures [default: the output's stem, else stiffness].",
        show_default=False,
    ),
]
FiguresOpt = Annotated[
    str | None,
    typer.Option(
        help="Comma-separated figures of --plots to draw: fig1, fig2a, fig2b, fig2c, fig3c, "
        "fig3d [default: all].",
        show_default=False,
    ),
]


def stiffness_cmd(
    model_path: ModelPathArg,
    demos_path: DemosPathOpt,
    output: OutputOpt = None,
    config: ConfigOpt = None,
    s_min: SMinOpt = None,
    s_max: SMaxOpt = None,
    sigma_min: SigmaMinOpt = None,
    sigma_max: SigmaMaxOpt = None,
    k0: K0Opt = None,
    center: CenterOpt = None,
    grid: GridOpt = None,
    grid_3d: Grid3dOpt = None,
    margin: MarginOpt = None,
    dt: DtOpt = None,
    tol: TolOpt = None,
    max_time: MaxTimeOpt = None,
    index: IndexOpt = None,
    variability: VariabilityOpt = None,
    alignment: AlignmentOpt = None,
    along: AlongOpt = None,
    plots: PlotsOpt = None,
    figures: FiguresOpt = None,
    prefix: PrefixOpt = None,
) -> None:
    """Learn the variable stiffness K(x) and damping D(x) from the demonstrations' variability
    (or the time-indexed K(t), D(t) with --index time).

    Example: vil stiffness out/model.yaml --demos out/train.yaml -o out/stiffness.yaml

    Figures only (nothing else written): vil stiffness out/model.yaml --demos
    out/train.yaml --plots out/plots
    """

    from vilcli.impedance.learn import StiffnessConfig
    from vilcli.stages.stiffness import run_stiffness

    values = {
        "s_min": s_min,
        "s_max": s_max,
        "sigma_min": sigma_min,
        "sigma_max": sigma_max,
        "k0": k0,
        "center": center,
        "grid": grid,
        "grid_3d": grid_3d,
        "margin": margin,
        "dt": dt,
        "tol": tol,
        "max_time": max_time,
        "index": index,
        "variability": variability,
        "alignment": alignment,
        "along": along,
    }
    cfg, origins = stage_config(StiffnessConfig, config, "stiffness", values)
    with origins.blame():
        done = run_stiffness(model_path, demos_path, output, cfg, plots, split_csv(figures), prefix)
    warn(done.warnings)
    r, p = done.result, done.result.params
    s_lo, s_hi = r.summary()["rollout_s_range"]
    what = f"wrote {done.output}" if done.output else "learned the stiffness, wrote no artifact"
    info(
        f"{what} ({r.index}/{r.variability}): raw sigma range "
        f"[{p.raw_lo:.4g}, {p.raw_hi:.4g}] {done.units}, "
        f"stiffness along the rollout {s_lo:.4g}..{s_hi:.4g} N/m, jumps "
        f"{r.jumps[0]:.3g} / {r.jumps[1]:.3g} N/m"
    )
    for figure in done.figures:
        info(f"wrote {figure}")


def register(app: typer.Typer) -> None:
    app.command("stiffness")(stiffness_cmd)
