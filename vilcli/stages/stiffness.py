"""``vil stiffness``: the stiffness and damping of a learned model: the paper's K(x), its
across-motion variant, or the time-indexed baseline K(t)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vilcli.artifacts.demoset import read_demoset
from vilcli.artifacts.model import read_model
from vilcli.artifacts.stiffness import write_stiffness
from vilcli.artifacts.store import (
    Artifact,
    FigureStage,
    artifact_transaction,
    output_transaction,
    with_payloads,
)
from vilcli.config import as_params
from vilcli.ds.rollout import RolloutConfig
from vilcli.errors import UsageError, blame, safe_name_part
from vilcli.impedance.learn import (
    StiffnessConfig,
    StiffnessResult,
    TimeStiffnessResult,
    compute_stiffness,
)
from vilcli.stages._rollouts import check_rollout, demo_starts

if TYPE_CHECKING:
    from vilcli.data.demoset import DemoSet
    from vilcli.ds.model import DSModel


@dataclass(frozen=True)
class StiffnessOutcome:
    """What ``vil stiffness`` wrote: the artifact, the field with its evaluations, figures."""

    output: Path | None  # None: figures only
    result: StiffnessResult | TimeStiffnessResult
    units: str
    figures: tuple[Path, ...]
    warnings: tuple[str, ...]


def run_stiffness(
    model_path: Path,
    demos_path: Path,
    output: Path | None,
    cfg: StiffnessConfig,
    plots: Path | None = None,
    figures: Sequence[str] | None = None,
    prefix: str | None = None,
) -> StiffnessOutcome:
    """Fix K(x), D(x) (or K(t), D(t): ``cfg.index``) of the model on the demonstrations it
    was learned from; write it, and into ``plots`` the figures (all, or the ``figures``
    named: fig1, fig2a, fig2b, fig2c, fig3c, fig3d; a time-indexed one has no 2b, 2c),
    named ``PREFIX-figX-....png`` (``prefix``: the output's stem by default).

    With ``output`` None only the figures are written (the same figures, from the same
    computation: ``make reproduce`` draws them beside the stages that need the artifact).
    The artifact and its figures are one transaction, opened (checked and locked) before
    any input is read: a failure leaves the previous artifact and figures as they were.

    Raises:
        UsageError: neither ``output`` nor ``plots``, a bad ``prefix`` or figure name.
    """
    _check_figure_names(figures, plots, cfg.index)
    if output is None and plots is None:
        raise UsageError("give the output (-o) or a figures folder (--plots), or both")
    if prefix is not None:
        safe_name_part(prefix, "--prefix")
    stem = prefix if prefix is not None else (Path(output).stem if output else "stiffness")
    inputs = [model_path, demos_path]
    if output is None:
        with output_transaction([], inputs=inputs, figures=plots, figure_owner=stem) as ftx:
            model, _, demos, result = _learn(model_path, demos_path, cfg)
            written = _draw(ftx.figures, model, demos, result, stem, figures)
            ftx.commit_files()
        return StiffnessOutcome(None, result, model.units, written, _warnings(None, result))
    out = Path(output)
    with artifact_transaction(out, inputs=inputs, figures=plots) as tx:
        model, model_art, demos, result = _learn(model_path, demos_path, cfg)
        written = _draw(tx.figures, model, demos, result, stem, figures)
        write_stiffness(
            tx,
            result,
            model_sha256=model_art.payload_sha256,
            params=as_params(cfg),
            inputs=with_payloads(model_path, demos_path),
        )
    return StiffnessOutcome(out, result, model.units, written, _warnings(out, result))


def _learn(
    model_path: Path, demos_path: Path, cfg: StiffnessConfig
) -> tuple[DSModel, Artifact, DemoSet, StiffnessResult | TimeStiffnessResult]:
    """(model, its artifact, demos, the stiffness result), the rollout checked."""
    model, model_art = read_model(model_path)
    demos = read_demoset(demos_path)
    roll_cfg = RolloutConfig(cfg.dt, cfg.tol, cfg.max_time)
    roll_cfg.check_budget(demos.n_demos)
    with blame(demos_path), np.errstate(all="ignore"):
        result = compute_stiffness(model, demos, cfg)
    starts = demo_starts(demos.start_points(), demos_path)
    check_rollout(model, result.rollout, starts, roll_cfg)  # the field along it
    return model, model_art, demos, result


def _draw(
    stage: FigureStage | None,
    model: DSModel,
    demos: DemoSet,
    result: StiffnessResult | TimeStiffnessResult,
    stem: str,
    figures: Sequence[str] | None,
) -> tuple[Path, ...]:
    """The figures drawn into the transaction's stage (none without one); their paths."""
    if stage is None:
        return ()
    from vilcli.plots.stiffness import stiffness_figures

    with stage.drawing() as folder:
        drawn = stiffness_figures(model, demos, result, folder, stem, figures)
    return stage.final(drawn)


def _warnings(out: Path | None, result: StiffnessResult | TimeStiffnessResult) -> tuple[str, ...]:
    return (f"{out or 'stiffness'}: {result.warning}",) if result.warning else ()


def _check_figure_names(figures: Sequence[str] | None, plots: Path | None, index: str) -> None:
    if figures is None:
        return
    from vilcli.plots.stiffness import FIGURES, TIME_FIGURES

    known = TIME_FIGURES if index == "time" else tuple(FIGURES)

    unknown = [f for f in figures if f not in known]
    if unknown or not figures:
        raise UsageError(
            f"unknown figure {', '.join(map(repr, unknown)) or 'list'} "
            f"(choose from {', '.join(known)})",
            "--figures",
        )
    if plots is None:
        raise UsageError("names the figures of --plots, which is not given", "--figures")
