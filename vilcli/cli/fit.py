"""``vil fit``, ``vil rollout``, ``vil evaluate``: learn a stable DS and check it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vilcli.cli._common import config_option, info, output_option, stage_config, warn


def _components(value: str | None) -> int | str | None:
    if value is None:
        return None
    if value == "auto":
        return "auto"
    try:
        return int(value)
    except ValueError:
        from vilcli.errors import UsageError

        raise UsageError(
            f"must be a positive integer or 'auto', not {value!r}", "--components"
        ) from None


DemosPathArg = Annotated[
    Path,
    typer.Argument(
        metavar="DEMOS.yaml", help="Training demoset (with velocities: run preprocess)."
    ),
]
OutputOpt = Annotated[Path, output_option("model (vil.model)")]
ConfigOpt = Annotated[Path | None, config_option()]
MethodOpt = Annotated[
    str | None,
    typer.Option(
        help="seds-likelihood (the paper's SEDS, eq. 6), seds-mse (SEDS on the velocity "
        "error) or lpvds (LPV-DS: a GMM over positions, the A_k from an SDP, stable for a "
        "learned Lyapunov function) [default: seds-likelihood].",
        show_default=False,
    ),
]
ComponentsOpt = Annotated[
    str | None,
    typer.Option(
        "--components",
        "-k",
        help="Number of Gaussians K, or 'auto': SEDS by BIC over 1..max-components on 25 "
        "samples per demonstration; lpvds (arc clustering) one segment per 8 samples of the "
        "shortest demonstration, at most max-components [default: auto].",
        show_default=False,
    ),
]
LyapunovOpt = Annotated[
    str | None,
    typer.Option(
        help="lpvds only: pqlf (learn P in V = (x - x*)^T P (x - x*)) or qlf (P = I) "
        "[default: pqlf].",
        show_default=False,
    ),
]
MaxComponentsOpt = Annotated[
    int | None,
    typer.Option(
        help="Largest K of --components auto [default: 15 (SEDS), 30 (lpvds)].",
        show_default=False,
    ),
]
SeedOpt = Annotated[
    int | None,
    typer.Option(help="Seed of the k-means++ seeding of EM [default: 0].", show_default=False),
]
StabilityMarginOpt = Annotated[
    float | None,
    typer.Option(
        help="Margin m with A_k + A_k^T <= -2 m I, a guaranteed convergence rate [1/s] "
        "[default: 0.1 (seds-likelihood) or 0.02 (seds-mse) x the data's rate, RMS speed / "
        "RMS distance to the target].",
        show_default=False,
    ),
]
RegCovarOpt = Annotated[
    float | None,
    typer.Option(
        help="Covariance floor, relative to the data's variance [default: 1e-06 (SEDS), "
        "0.003 (lpvds)].",
        show_default=False,
    ),
]
MaxIterOpt = Annotated[
    int | None,
    typer.Option(
        help="Iteration limit of the SEDS optimiser (trust-region Newton; it stops on "
        "convergence well before) [default: 500].",
        show_default=False,
    ),
]
TolOpt = Annotated[
    float | None,
    typer.Option(
        help="Rounding test of the optimiser: stop after a Newton step predicting a relative "
        "decrease below this [default: 1e-12].",
        show_default=False,
    ),
]
PlotsOpt = Annotated[
    Path | None,
    typer.Option(
        help="Folder for PNG plots (demonstrations, GMM ellipses, streamlines).", show_default=False
    ),
]
KeepUnconvergedOpt = Annotated[
    bool,
    typer.Option(
        "--keep-unconverged",
        help="Write the model even when the optimiser failed (e.g. its trust region "
        "collapsed); without it that is an error and nothing is written.",
    ),
]


def fit_cmd(
    demos_path: DemosPathArg,
    output: OutputOpt,
    config: ConfigOpt = None,
    method: MethodOpt = None,
    lyapunov: LyapunovOpt = None,
    components: ComponentsOpt = None,
    max_components: MaxComponentsOpt = None,
    seed: SeedOpt = None,
    stability_margin: StabilityMarginOpt = None,
    reg_covar: RegCovarOpt = None,
    max_iter: MaxIterOpt = None,
    tol: TolOpt = None,
    plots: PlotsOpt = None,
    keep_unconverged: KeepUnconvergedOpt = False,
) -> None:
    """Fit a globally stable DS (SEDS or LPV-DS) to demonstrations.

    Example: vil fit out/train.yaml --components 3 -o out/model.yaml --plots out/plots
    """

    from vilcli.ds.fit import FitConfig
    from vilcli.stages.fit import run_fit

    values = {
        "method": method,
        "lyapunov": lyapunov,
        "components": _components(components),
        "max_components": max_components,
        "seed": seed,
        "stability_margin": stability_margin,
        "reg_covar": reg_covar,
        "max_iter": max_iter,
        "tol": tol,
    }
    cfg, origins = stage_config(FitConfig, config, "fit", values)
    with origins.blame():
        done = run_fit(
            demos_path, output, cfg, plots, notify=info, keep_unconverged=keep_unconverged
        )
    r = done.result
    conv = (
        "converged"
        if r.converged
        else ("HIT THE ITERATION LIMIT" if r.hit_iteration_limit else "did not converge")
    )
    if r.method == "lpvds":
        how = f"{r.message}, max eig(A_k^T P + P A_k) {r.max_sym_eig:.3g} 1/s"
    else:
        how = (
            f"{r.iterations} iterations ({conv}), objective {r.objective:.6g}, "
            f"max eig(A+A^T) {r.max_sym_eig:.3g} 1/s"
        )
    info(
        f"wrote {done.output}: {r.method}, K={r.n_components}, {how}, "
        f"train velocity RMSE {r.velocity_rmse:.4g} {done.demos.units}/s"
    )
    warn(done.warnings)
    for figure in done.figures:
        info(f"wrote {figure}")


def register(app: typer.Typer) -> None:
    app.command("fit")(fit_cmd)
