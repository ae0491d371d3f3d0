"""Fit a stable DS to demonstrations: EM (+ BIC) initialisation, then SEDS.

Pipeline of :func:`fit`:

1. Move the attractor (mean of the demonstrations' end points) to the origin.
2. Normalise: positions divided by ``alpha`` (RMS per-coordinate distance to the
   attractor), velocities by ``beta`` (RMS per-coordinate speed). Both are positive
   scalars, so ``A`` in original units is ``(beta / alpha)`` times ``A`` in normalised
   units and negative definiteness of its symmetric part is preserved exactly; the margin
   is converted accordingly and stated in original units (1/s).
3. EM on ``[x; xdot]`` (K fixed, or chosen by BIC over 1..max_components, see below).
4. A feasible SEDS initial point from the EM fit, then a trust-region Newton method with
   the exact Hessian on the chosen objective (:func:`vilcli.ds.seds.optimise`).
5. Map back to original units, build a :class:`vilcli.ds.model.DSModel` and ``check()`` it.

The steps are functions: :func:`prepare` (1-4 up to the initial point, a
:class:`Prepared`), :func:`optimise_prepared` (the optimiser), :func:`build_model` (5);
benchmarks that optimise differently reuse the first and the last.

A well-determined fit. The optimum must be a well-conditioned function of the data: a
relative 1e-12 change of the positions, or another BLAS kernel, must not move the model by
more than 1e-4. Three things stood in the way (measured on the paper pipelines; see
``vil bench sensitivity``):

- the stopping rule: L-BFGS-B stopped on a slow relative decrease of the objective
  (``ftol``) with the largest gradient entry still ~1e-2, on a valley whose Hessian has a
  condition number of ~1e8 (an active stability constraint ``A_k + A_k^T = -2 m I`` meets
  the squared parametrisation ``B B^T`` at a singular point; covariances at their floor
  have log-Cholesky entries drifting to -inf); where it stopped depended on rounding;
- exact flat directions: the priors are invariant to a common shift of the logits, and the
  MSE objective is invariant to adding one quadratic form to every component's
  log-density (it sees the GMM through the responsibilities only), so its position GMM,
  which the stiffness is made of, is not determined at all;
- for the MSE, several local minima: long L-BFGS paths, chaotic under rounding, ended in
  different ones.

Hence: a Newton method that stops on the gradient (or when no decrease is left to resolve),
a gauge penalty on the logits, a small interior barrier on the priors and covariance
factors, and for ``seds-mse`` a weight ``likelihood_weight`` (0.1) of the SEDS likelihood
(the MSE objective regularised by the likelihood; it pins the GMM and ``Sigma^c``). Newton
from the EM-based start takes a short path (tens of steps) that is a smooth function of the
data. With these the optimum is an isolated minimum (positive definite Hessian) and the
fits agree to ~1e-10 under the perturbations above. The weight 0.1: on 8 LASA shapes,
0.01 needed 160 Newton iterations on average and did not converge on one shape in 500,
0.03 missed one too, 0.1 converged on all in 37 on average; 0.1 costs training accuracy
(ds-opt RMSE 3.66 -> 4.40 mm/s mean) and not test accuracy (5.38 -> 5.47).

Choosing K (``components = "auto"``): BIC over K = 1..max_components on the joint data
thinned to ``bic_samples`` samples per demonstration (equally spaced in time), then EM on
all samples for the chosen K. BIC's ``p log M`` penalty assumes M independent samples;
densely sampled smooth demonstrations are nothing like that, and on the raw samples BIC
grows K with the sampling rate (it picked the upper bound 8, or 15, on every LASA shape).
On a fixed number of samples per demonstration the choice does not depend on the sampling
rate; with 25 it picks 5.7 components on average on the 26 LASA shapes (seeds 0-2, bound
15, never at the bound; published SEDS, EM + BIC: 5.7). The sweep stops once
``BIC_PATIENCE`` consecutive K are worse than the best. ``FitResult.components_at_bound``
flags a choice at the upper bound (and a warning says so): more components might fit.

Stability margin: ``A_k + A_k^T <= -2 m I``, hence ``x^T f(x) <= -m |x - x*|^2`` and
``|x(t) - x*| <= |x(0) - x*| exp(-m t)``: ``m`` is a guaranteed exponential convergence rate
[1/s]. The default is scale-aware, ``m = relative_margin * beta / alpha``: at the data's
typical distance from the target the inward radial speed is at least ``relative_margin``
of the data's typical speed; 0.1 for seds-likelihood, 0.02 for seds-mse (see
:data:`DEFAULT_RELATIVE_MARGIN` for the measurement behind it). Set ``stability_margin``
to give an absolute value instead.

Optimiser budget: ``max_iter`` Newton iterations (default 500); fits stop because they
converged, typically after 10-100 iterations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from vilcli.config import check_number
from vilcli.errors import ConfigError, InputError, SolverError

if TYPE_CHECKING:
    from vilcli.data.demoset import DemoSet
    from vilcli.ds.gmm import GMM
    from vilcli.ds.lpvds import LPVDSConfig, LPVDSFit
    from vilcli.ds.model import DSModel
    from vilcli.ds.seds import SEDSFit, SEDSParams, TrainingData

Method = Literal["seds-likelihood", "seds-mse", "lpvds"]
METHODS: tuple[str, ...] = ("seds-likelihood", "seds-mse", "lpvds")

#: Most Gaussians of a model (K) and of the BIC sweep: more overfits any set of
#: demonstrations vil is meant for, and the sweep fits every K up to it.
MAX_COMPONENTS = 64
#: Seeds are 32-bit unsigned integers (what numpy's and most tools' seeds are).
MAX_SEED = 2**32 - 1
#: reg_covar, relative to the data's variance: below 1e-12 it is under round-off; above
#: 0.1 the floor (a standard deviation of 30 % of the data's spread) blurs every component.
REG_COVAR_RANGE = (1e-12, 1e-1)
#: The largest stability margin, as a fraction of the data's rate (RMS speed / RMS
#: distance to the target): at 1 the model must move towards the target at least at the
#: data's typical speed everywhere, so a larger margin cannot follow the demonstrations.
MAX_RELATIVE_MARGIN = 1.0
#: Iteration limits of EM and of the optimiser.
MAX_ITERATIONS = 100_000
#: Samples per demonstration of the BIC sweep: beyond this the sweep costs as much as EM on
#: dense data and BIC grows K with the sampling rate again.
MAX_BIC_SAMPLES = 100_000
#: Largest likelihood weight of seds-mse: at 100 the MSE is about 1 % of the objective
#: (normalised units) and the fit is the likelihood fit; use seds-likelihood then.
MAX_LIKELIHOOD_WEIGHT = 100.0

#: The BIC sweep stops after this many consecutive K worse than the best one.
BIC_PATIENCE = 4

#: Default relative stability margin per objective (``FitConfig.relative_margin = None``).
#: Criterion: every rollout from every train and test start of the 26 LASA shapes
#: (every 2nd sample, demonstrations 1-4 train; Euler dt = 0.01 s) is within 1 mm of the
#: target before 60 s. Measured with seed 0 (182 rollouts per objective and margin):
#: seds-mse converges everywhere down to 0.02 (one rollout fails at 0.01) and 0.02
#: improves its ds-opt RMSE from 4.65 / 5.81 to 4.35 / 5.61 mm/s (train / test) over 0.1;
#: seds-likelihood loses one rollout at 0.05 and 14 at 0.02, so it keeps 0.1. The
#: ten-seed benchmark (``vil bench lasa``) reports the rollouts again.
#: LPV-DS (``vilcli.ds.lpvds``): 0.02, its own default (every LASA rollout converges).
DEFAULT_RELATIVE_MARGIN: dict[str, float] = {
    "seds-likelihood": 0.1,
    "seds-mse": 0.02,
    "lpvds": 0.02,
}
#: Default largest K of ``components = "auto"`` and covariance floor per method
#: (``FitConfig.max_components`` / ``reg_covar`` = None). LPV-DS keeps its own defaults
#: (:class:`vilcli.ds.lpvds.LPVDSConfig`), with which its LASA figures were measured.
DEFAULT_MAX_COMPONENTS: dict[str, int] = {"seds-likelihood": 15, "seds-mse": 15, "lpvds": 30}
DEFAULT_REG_COVAR: dict[str, float] = {"seds-likelihood": 1e-6, "seds-mse": 1e-6, "lpvds": 3e-3}


@dataclass(frozen=True)
class FitConfig:
    """Parameters of :func:`fit` (all have defaults).

    Attributes:
        method: ``"seds-likelihood"`` (negative log-likelihood of ``[x; xdot]``, SEDS eq. 6),
            ``"seds-mse"`` (mean squared velocity error of the GMR field) or ``"lpvds"``
            (LPV-DS with a learned quadratic Lyapunov function, :mod:`vilcli.ds.lpvds`).
        lyapunov: ``lpvds`` only: ``"pqlf"`` (learn P) or ``"qlf"`` (P = I).
        components: K, or ``"auto"`` to choose K by BIC of an EM fit on ``[x; xdot]``.
        max_components: largest K tried when ``components == "auto"``; None for the
            method's default (:data:`DEFAULT_MAX_COMPONENTS`: 15 for SEDS, 30 for LPV-DS).
        bic_samples: samples per demonstration (equally spaced in time) on which the BIC
            sweep runs; 0 for all samples (the choice then grows with the sampling rate).
        seed: seed of the k-means++ seeding of EM.
        stability_margin: absolute margin m [1/s] with ``A_k + A_k^T <= -2 m I``; None for
            the scale-aware default ``relative_margin * beta / alpha``. At most the data's
            rate (:data:`MAX_RELATIVE_MARGIN` times it), checked by :func:`fit`.
        relative_margin: margin as a fraction of the data's rate (RMS speed / RMS distance
            to the attractor), used when ``stability_margin`` is None; in (0, 1], or None
            for the objective's default (:data:`DEFAULT_RELATIVE_MARGIN`: 0.1 for
            seds-likelihood, 0.02 for seds-mse).
        reg_covar: covariance floor added to every covariance, in normalised units (i.e.
            relative to the data's variance); in :data:`REG_COVAR_RANGE`; None for the
            method's default (:data:`DEFAULT_REG_COVAR`: 1e-6 for SEDS, 3e-3 for LPV-DS).
        likelihood_weight: weight lambda of the SEDS likelihood added to the ``seds-mse``
            objective (normalised units: the MSE relative to the mean squared speed, the
            likelihood per sample); it makes the optimum unique. 0 gives the pure MSE,
            whose position GMM is not determined by the objective.
        em_max_iter, em_tol: EM iteration limit and tolerance (relative change of the mean
            log-likelihood per sample, ``|dll| <= tol (1 + |ll|)``).
        bic_tol: EM tolerance of the BIC sweep over K (the chosen K is then refined on all
            samples to ``em_tol``).
        max_iter: Newton iteration limit of the SEDS optimiser.
        tol: rounding test of the optimiser: stop after a full Newton step whose predicted
            decrease is below ``tol (1 + |J|)``.
        gtol: gradient test of the optimiser (largest entry, normalised units).
        normalise: fit in normalised units (recommended; the result is the same model up to
            the conditioning of the optimisation).
    """

    method: Method = "seds-likelihood"
    lyapunov: Literal["pqlf", "qlf"] = "pqlf"
    components: int | Literal["auto"] = "auto"
    max_components: int | None = None
    bic_samples: int = 25
    seed: int = 0
    stability_margin: float | None = None
    relative_margin: float | None = None
    reg_covar: float | None = None
    likelihood_weight: float = 0.1
    em_max_iter: int = 500
    em_tol: float = 1e-8
    bic_tol: float = 1e-4
    max_iter: int = 500
    tol: float = 1e-12
    gtol: float = 1e-9
    normalise: bool = True

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(
                f"unknown fit method {self.method!r}; use one of {', '.join(METHODS)}",
                field="method",
            )
        if self.lyapunov not in ("pqlf", "qlf"):
            raise ConfigError(
                f"unknown lyapunov {self.lyapunov!r}; use 'pqlf' or 'qlf'", field="lyapunov"
            )
        if self.method == "lpvds" and self.stability_margin is not None:
            raise ConfigError(
                "lpvds takes a relative_margin (a fraction of the data's rate), not an "
                "absolute stability_margin",
                field="stability_margin",
            )
        if self.components != "auto" and (
            isinstance(self.components, bool)
            or not isinstance(self.components, int | np.integer)
            or not 1 <= self.components <= MAX_COMPONENTS
        ):
            raise ConfigError(
                f"components must be an integer in [1, {MAX_COMPONENTS}] or 'auto', got "
                f"{self.components!r}",
                field="components",
            )
        check_number("max_components", self.components_bound(), 1, MAX_COMPONENTS, integer=True)
        check_number("bic_samples", self.bic_samples, 0, MAX_BIC_SAMPLES, integer=True)
        if self.bic_samples == 1:
            raise ConfigError(
                "bic_samples must be 0 (all samples) or at least 2, not 1", field="bic_samples"
            )
        check_number("seed", self.seed, 0, MAX_SEED, integer=True)
        if self.stability_margin is not None:
            check_number("stability_margin", self.stability_margin, 0.0, lo_open=True, unit="1/s")
        if self.relative_margin is not None:
            check_number("relative_margin", self.relative_margin, 0.0, 1.0, lo_open=True)
        check_number("reg_covar", self.covar_floor(), REG_COVAR_RANGE[0], REG_COVAR_RANGE[1])
        check_number("likelihood_weight", self.likelihood_weight, 0.0, MAX_LIKELIHOOD_WEIGHT)
        for name in ("em_max_iter", "max_iter"):
            check_number(name, getattr(self, name), 1, MAX_ITERATIONS, integer=True)
        for name in ("em_tol", "bic_tol", "tol", "gtol"):
            check_number(name, getattr(self, name), 0.0, 1.0)

    def to_dict(self) -> dict[str, Any]:
        """Every field, the method defaults in force filled in (a manifest's ``params``)."""
        from dataclasses import asdict

        out = asdict(self)
        out["max_components"] = self.components_bound()
        out["reg_covar"] = self.covar_floor()
        return out

    def components_bound(self) -> int:
        """The largest K of ``components = "auto"``: ``max_components`` or the method's."""
        if self.max_components is not None:
            return self.max_components
        return DEFAULT_MAX_COMPONENTS[self.method]

    def covar_floor(self) -> float:
        """The covariance floor in force: ``reg_covar`` or the method's default."""
        if self.reg_covar is not None:
            return float(self.reg_covar)
        return DEFAULT_REG_COVAR[self.method]

    def margin_fraction(self) -> float:
        """The relative margin in force: ``relative_margin`` or the objective's default."""
        if self.relative_margin is not None:
            return float(self.relative_margin)
        return DEFAULT_RELATIVE_MARGIN[self.method]


@dataclass(frozen=True, eq=False)
class FitResult:
    """Outcome of :func:`fit`.

    Attributes:
        model: the checked, stable DS model (original units).
        method: the objective optimised.
        objective: final objective in original units (mean negative log-likelihood of
            ``[x; xdot]`` per sample, or mean squared velocity error [units^2/s^2]).
        objective_normalised: the same in the normalised units the optimiser saw.
        objective_regularised: what was minimised, normalised units (the objective plus the
            likelihood term of seds-mse, the gauge penalty and the interior barrier).
        initial_objective: objective (original units) at the EM-based initial point.
        iterations: Newton iterations; evaluations: objective evaluations; hessians:
            Hessian evaluations.
        converged: the optimiser stopped on its gradient or rounding test;
            hit_iteration_limit: it stopped at max_iter (neither is a failure: a failed
            optimiser, e.g. ``trust region collapsed``, has both False).
        message: why the optimiser stopped.
        gradient_max: largest entry of the final gradient (normalised units).
        hessian_min_eig: smallest eigenvalue of the final scaled Hessian (> 0: an isolated
            minimum).
        n_components: K used.
        bic: [(K, BIC)] of the EM sweep when K was chosen automatically, else None.
        components_at_bound: K was chosen automatically and is the largest K tried.
        velocity_rmse: training velocity RMSE [units/s]; edot: training edot.
        em_log_likelihood: EM mean log-likelihood per sample (normalised units).
        em_iterations, em_converged: EM's iteration count and convergence flag.
        init_solver: how the initial A_k were found ("barrier":
            :func:`vilcli.ds.seds.stable_regression`).
        stability_margin: the margin m imposed [1/s]; max_sym_eig: max eig of A_k + A_k^T
            of the returned model [1/s] (<= -2 m up to rounding).
        position_scale, velocity_scale: alpha [units] and beta [units/s] of the
            normalisation.
        n_samples: M, training samples.
        warnings: messages about the data or the choice of K for the user (e.g. K at the
            upper bound); the optimiser's state is in ``converged`` and ``message``.
        extra: the method's own figures for the manifest (LPV-DS: the Lyapunov choice,
            clustering, certificate and solver; no timings: the manifest is the same bytes for
            the same inputs).
        config: the FitConfig used.
    """

    model: DSModel
    method: str
    objective: float
    objective_normalised: float
    initial_objective: float
    iterations: int
    evaluations: int
    converged: bool
    hit_iteration_limit: bool
    message: str
    n_components: int
    bic: list[tuple[int, float]] | None
    velocity_rmse: float
    edot: float
    em_log_likelihood: float
    em_iterations: int
    em_converged: bool
    init_solver: str
    stability_margin: float
    max_sym_eig: float
    position_scale: float
    velocity_scale: float
    n_samples: int
    config: FitConfig = field(default_factory=FitConfig)
    objective_regularised: float = float("nan")
    hessians: int = 0
    gradient_max: float = float("nan")
    hessian_min_eig: float = float("nan")
    components_at_bound: bool = False
    warnings: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Plain figures for a manifest (no arrays), with the method's own (``extra``)."""
        return {
            **self.extra,
            "method": self.method,
            "K": self.n_components,
            "d": self.model.d,
            "objective": self.objective,
            "iterations": self.iterations,
            "converged": self.converged,
            "hit_iteration_limit": self.hit_iteration_limit,
            "gradient_max": self.gradient_max,
            "hessian_min_eig": self.hessian_min_eig,
            "max_sym_eig": self.max_sym_eig,
            "stability_margin": self.stability_margin,
            "velocity_rmse": self.velocity_rmse,
            "edot": self.edot,
            "em_log_likelihood": self.em_log_likelihood,
            "bic": [[k, b] for k, b in self.bic] if self.bic is not None else None,
            "components_at_bound": self.components_at_bound,
            "n_samples": self.n_samples,
        }


def bic_subset(demos: DemoSet, per_demo: int) -> np.ndarray:
    """Row indices (int64) of ``per_demo`` samples per demonstration, equally spaced in
    time index (first and last included; all samples of a shorter demonstration; all if
    0)."""
    parts = []
    for sl in demos.slices():
        n = sl.stop - sl.start
        if per_demo == 0 or n <= per_demo:
            parts.append(np.arange(sl.start, sl.stop))
        else:
            parts.append(sl.start + np.round(np.linspace(0.0, n - 1.0, per_demo)).astype(np.int64))
    return np.concatenate(parts).astype(np.int64)


def check_training_demos(demos: DemoSet) -> tuple[np.ndarray, np.ndarray]:
    if demos.xdot is None:
        raise InputError("the demonstrations have no velocities (xdot); differentiate them first")
    x = np.asarray(demos.x, dtype=np.float64)
    v = np.asarray(demos.xdot, dtype=np.float64)
    if x.ndim != 2 or v.shape != x.shape:
        raise InputError(f"positions {x.shape} and velocities {v.shape} must both be (M, d)")
    if x.shape[0] < 2:
        raise InputError(f"need at least 2 samples to fit a model, got {x.shape[0]}")
    for name, arr in (("positions", x), ("velocities", v)):
        if not np.all(np.isfinite(arr)):
            bad = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise InputError(f"non-finite value in the {name} (sample {bad})")
        big = float(np.max(np.abs(arr))) if arr.size else 0.0
        if name == "positions" and big > 1e100:  # the normalisation would overflow
            bad = int(np.argmax(np.max(np.abs(arr), axis=1)))
            raise InputError(
                f"{name} of magnitude {big:.3g} (sample {bad}) are too large to fit; "
                "check the units of the data"
            )
    return x, v


def fit(demos: DemoSet, config: FitConfig | None = None) -> FitResult:
    """Fit a globally stable DS (SEDS) to demonstrations with velocities.

    Args:
        demos: demonstrations with ``xdot``; positions [units], velocities [units/s].
        config: fit parameters (default ``FitConfig()``).

    Returns:
        A :class:`FitResult` whose model has passed :meth:`DSModel.check`.

    Raises:
        InputError: no velocities, fewer than 2 samples, non-finite data, K larger than the
            sample count, or data without any spread or motion.
        ConfigError: a stability margin above the data's rate.
        SolverError: the optimisation failed outright or produced a non-finite or unstable
            model.
    """
    from vilcli.ds._blas import single_threaded_blas

    cfg = config or FitConfig()
    if cfg.method == "lpvds":
        return fit_lpvds_demos(demos, cfg)
    # SEDS uses numpy's BLAS alone (no scipy: importing scipy.optimize cost a fresh
    # `vil fit` 0.75 s), and that one is limited below.
    with single_threaded_blas():
        try:
            return _fit(demos, cfg)
        except np.linalg.LinAlgError as exc:
            raise SolverError(
                f"a covariance became singular during the fit ({exc}); try a larger reg_covar "
                "or fewer components"
            ) from None


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything :func:`fit` sets up before the SEDS optimisation (steps 1-4 of the module
    docstring, up to the initial point); for benchmarks that optimise differently.

    Attributes:
        x, v: the training positions and velocities (M, d) [units, units/s].
        target: the attractor (d,) [units]; alpha [units], beta [units/s]: the
            normalisation scales.
        margin: the margin m [1/s]; margin_n: the same in normalised units.
        data: normalised training samples; init: feasible initial parameters (normalised);
        init_solver: how the initial A_k were found.
        gmm: the EM fit on ``[x; xdot]`` (normalised); bic: the BIC table (None for a fixed
        K); at_bound: BIC chose the largest K tried; warnings: messages so far.
    """

    x: np.ndarray
    v: np.ndarray
    target: np.ndarray
    alpha: float
    beta: float
    margin: float
    margin_n: float
    data: TrainingData
    init: SEDSParams
    init_solver: str
    gmm: GMM
    bic: list[tuple[int, float]] | None
    at_bound: bool
    warnings: tuple[str, ...]


def _scales(y: np.ndarray, v: np.ndarray, cfg: FitConfig) -> tuple[float, float]:
    """alpha [units] and beta [units/s]: RMS per-coordinate distance to the target of the
    centred positions y (M, d) and RMS per-coordinate speed of v (M, d) (1 without
    normalisation)."""
    if cfg.normalise:
        alpha = float(np.sqrt(np.mean(y * y)))
        beta = float(np.sqrt(np.mean(v * v)))
    else:
        alpha = beta = 1.0
    if not alpha > 0:
        raise InputError("all positions coincide with the attractor; nothing to learn")
    if not beta > 0:
        raise InputError("all velocities are zero; nothing to learn")
    return alpha, beta


def _margin(y: np.ndarray, v: np.ndarray, rate: float, cfg: FitConfig) -> tuple[float, float]:
    """The stability margin m [1/s] and m / rate (normalised units) for centred positions
    y (M, d), velocities v (M, d) and the normalisation's rate beta / alpha [1/s].

    Raises:
        ConfigError: m above :data:`MAX_RELATIVE_MARGIN` times the data's rate.
    """
    margin = (
        float(cfg.stability_margin)
        if cfg.stability_margin is not None
        else cfg.margin_fraction() * float(np.sqrt(np.mean(v * v)) / np.sqrt(np.mean(y * y)))
    )
    margin_n = margin / rate
    if margin_n > MAX_RELATIVE_MARGIN:
        raise ConfigError(
            f"stability_margin {margin:g} 1/s is {margin_n:.3g} times the data's rate "
            f"({rate:.4g} 1/s = RMS speed / RMS distance to the target); at most "
            f"{MAX_RELATIVE_MARGIN:g} times gives a model that can follow the demonstrations",
            field="stability_margin",
        )
    return margin, margin_n


def _em(
    demos: DemoSet, joint: np.ndarray, cfg: FitConfig
) -> tuple[GMM, list[tuple[int, float]] | None, bool, list[str]]:
    """EM on the normalised joint data (M, 2d), K fixed or by the BIC sweep on
    :func:`bic_subset`; returns (GMM, BIC table or None, K at the bound, warnings)."""
    from vilcli.ds.gmm import fit_gmm, select_components_bic

    reg, n_iter = cfg.covar_floor(), cfg.em_max_iter
    if cfg.components != "auto":
        k = int(cfg.components)
        gmm = fit_gmm(joint, k, seed=cfg.seed, reg_covar=reg, max_iter=n_iter, tol=cfg.em_tol)
        return gmm, None, False, []
    sub = joint[bic_subset(demos, cfg.bic_samples)]
    sel = select_components_bic(
        sub,
        cfg.components_bound(),
        cfg.seed,
        reg_covar=reg,
        max_iter=n_iter,
        tol=max(cfg.bic_tol, cfg.em_tol),
        patience=BIC_PATIENCE,
    )
    table = [(int(k), float(b)) for k, b in sel.table]
    upper = min(cfg.components_bound(), len(sub))
    at_bound = sel.n_components == upper and upper > 1
    warnings = []
    if at_bound:
        warnings.append(
            f"BIC chose K = {sel.n_components}, the largest K tried: more components "
            "might fit better (raise max_components or give K)"
        )
    gmm = fit_gmm(
        joint, sel.n_components, reg_covar=reg, max_iter=n_iter, tol=cfg.em_tol, init=sel.best
    )
    return gmm, table, at_bound, warnings


def prepare(demos: DemoSet, cfg: FitConfig) -> Prepared:
    """Normalise, run EM (choosing K by BIC if asked) and build the SEDS initial point.

    Raises:
        InputError: see :func:`fit`; ConfigError: a margin above the data's rate.
    """
    from vilcli.ds.seds import TrainingData, initial_params

    x, v = check_training_demos(demos)
    m = x.shape[0]
    if cfg.components != "auto" and int(cfg.components) > m:
        raise InputError(f"cannot fit K = {cfg.components} components to {m} samples")
    target = demos.attractor()
    y = x - target[None, :]
    alpha, beta = _scales(y, v, cfg)
    margin, margin_n = _margin(y, v, beta / alpha, cfg)
    data = TrainingData(x=y / alpha, v=v / beta)
    joint = np.hstack([data.x, data.v])
    gmm, bic_table, at_bound, warnings = _em(demos, joint, cfg)
    resp = gmm.responsibilities(joint)
    init, how = initial_params(
        data, gmm.priors, gmm.means, gmm.covariances, resp, margin_n, cfg.covar_floor()
    )
    return Prepared(
        x=x,
        v=v,
        target=np.asarray(target, dtype=np.float64),
        alpha=alpha,
        beta=beta,
        margin=margin,
        margin_n=margin_n,
        data=data,
        init=init,
        init_solver=how,
        gmm=gmm,
        bic=bic_table,
        at_bound=at_bound,
        warnings=tuple(warnings),
    )


def optimise_prepared(prep: Prepared, cfg: FitConfig) -> SEDSFit:
    """The SEDS optimisation (trust-region Newton) from the prepared initial point."""
    from vilcli.ds.seds import optimise

    return optimise(
        cfg.method,
        prep.init,
        prep.data,
        margin=prep.margin_n,
        reg=cfg.covar_floor(),
        likelihood_weight=cfg.likelihood_weight,
        max_iter=cfg.max_iter,
        tol=cfg.tol,
        gtol=cfg.gtol,
    )


def build_model(prep: Prepared, params: SEDSParams, demos: DemoSet) -> DSModel:
    """The DS model (original units) of normalised SEDS parameters; checked.

    Raises:
        SolverError: the model is not finite, SPD or stable.
    """
    from vilcli.ds.model import DSModel

    alpha, beta = prep.alpha, prep.beta
    p = params
    a = (beta / alpha) * p.a  # [1/s]
    mu_x = alpha * p.mu_x
    cov_x = alpha * alpha * p.cov_x
    cov_x = 0.5 * (cov_x + np.swapaxes(cov_x, 1, 2))
    mu_v = np.einsum("kij,kj->ki", a, mu_x)
    cov_vx = np.matmul(a, cov_x)
    cov_v = np.matmul(cov_vx, np.swapaxes(a, 1, 2)) + beta * beta * p.cov_c
    cov_v = 0.5 * (cov_v + np.swapaxes(cov_v, 1, 2))
    cov = np.concatenate(
        [
            np.concatenate([cov_x, np.swapaxes(cov_vx, 1, 2)], axis=2),
            np.concatenate([cov_vx, cov_v], axis=2),
        ],
        axis=1,
    )
    priors = p.priors / p.priors.sum()
    model = DSModel(
        priors=priors,
        means=np.hstack([mu_x, mu_v]),
        covariances=cov,
        attractor=prep.target,
        family="seds",
        units=demos.units,
        frame=demos.frame,
    )
    return model.check()


def _fit(demos: DemoSet, cfg: FitConfig) -> FitResult:
    prep = prepare(demos, cfg)
    res = optimise_prepared(prep, cfg)
    try:
        model = build_model(prep, res.params, demos)
    except SolverError as exc:
        raise SolverError(f"SEDS ({cfg.method}) produced an invalid model: {exc.message}") from None
    return _result(prep, res, model, cfg)


def _result(prep: Prepared, res: SEDSFit, model: DSModel, cfg: FitConfig) -> FitResult:
    """The :class:`FitResult` of an optimisation: objectives in original units, the
    training accuracy and the optimiser's figures."""
    from vilcli.ds.metrics import edot, velocity_rmse

    x, v = prep.x, prep.v
    m, d = x.shape
    pred = model.velocity(x)
    alpha, beta = prep.alpha, prep.beta
    if cfg.method == "seds-likelihood":
        shift = d * np.log(alpha * beta)  # density Jacobian of the normalisation
        objective = res.objective + shift
        initial = res.initial_objective + shift
    else:
        objective = res.objective * beta * beta
        initial = res.initial_objective * beta * beta
    gmm = prep.gmm
    return FitResult(
        model=model,
        method=cfg.method,
        objective=float(objective),
        objective_normalised=res.objective,
        initial_objective=float(initial),
        iterations=res.iterations,
        evaluations=res.evaluations,
        converged=res.converged,
        hit_iteration_limit=res.hit_iteration_limit,
        message=res.message,
        n_components=int(res.params.n_components),
        bic=prep.bic,
        velocity_rmse=velocity_rmse(pred, v),
        edot=edot(pred, v),
        em_log_likelihood=gmm.log_likelihood,
        em_iterations=gmm.iterations,
        em_converged=gmm.converged,
        init_solver=prep.init_solver,
        stability_margin=prep.margin,
        max_sym_eig=model.max_sym_eig(),
        position_scale=alpha,
        velocity_scale=beta,
        n_samples=m,
        config=cfg,
        objective_regularised=res.objective_regularised,
        hessians=res.hessians,
        gradient_max=res.gradient_max,
        hessian_min_eig=res.min_eig,
        components_at_bound=prep.at_bound,
        warnings=prep.warnings,
    )


# --------------------------------------------------------------------------- LPV-DS
# ``method = "lpvds"``: the fit is :func:`vilcli.ds.lpvds.fit_lpvds`; here the FitConfig is
# mapped onto an LPVDSConfig (``lyapunov``, ``components``, ``max_components``, ``seed``,
# ``reg_covar``, ``relative_margin``; LPV-DS defaults 30, 3e-3, 0.02 where None) and the
# certified result becomes a ``family="lpvds"`` DSModel (payload ``priors`` (K,), ``means``
# (K, d), ``covariances`` (K, d, d) over positions, ``A`` (K, d, d), ``attractor`` (d,), ``P``
# (d, d)), so every downstream stage takes it as it takes a SEDS model. The SEDS optimiser's
# fields (``max_iter``, ``tol``, ``gtol``, EM and BIC settings, ``likelihood_weight``) do
# not apply: the A_k come from one convex SDP, P from a small smooth problem.


def lpvds_config(cfg: FitConfig) -> LPVDSConfig:
    """The LPV-DS parameters a fit configuration asks for (defaults where it is silent)."""
    from vilcli.ds.lpvds import LPVDSConfig

    return LPVDSConfig(
        lyapunov=cfg.lyapunov,
        seed=int(cfg.seed),
        components=cfg.components,
        max_components=cfg.components_bound(),
        reg_covar=cfg.covar_floor(),
        relative_margin=cfg.margin_fraction(),
    )


def fit_lpvds_demos(demos: DemoSet, cfg: FitConfig) -> FitResult:
    """Fit a certified LPV-DS to demonstrations with velocities.

    Args:
        demos: positions [units] and velocities [units/s] (``xdot`` required).
        cfg: a FitConfig with ``method == "lpvds"``.

    Returns:
        A FitResult whose model is ``family="lpvds"`` and has passed :meth:`DSModel.check`
        (the exact certificate: P > 0 and every ``A_k^T P + P A_k`` negative definite).

    Raises:
        InputError: no velocities or degenerate data; SolverError: the SDP failed with every
            shipped solver, or the model could not be certified.
    """
    from vilcli.ds.lpvds import fit_lpvds

    x, v = check_training_demos(demos)
    target = demos.attractor()
    res = fit_lpvds(x, v, demos.starts, target, lpvds_config(cfg))
    model = _lpvds_model(res, demos)
    return _lpvds_result(res, model, x, v, cfg)


def _lpvds_model(res: LPVDSFit, demos: DemoSet) -> DSModel:
    from vilcli.ds.model import DSModel

    try:
        return DSModel(
            priors=res.priors,
            means=res.means,
            covariances=res.covariances,
            attractor=res.attractor,
            A_given=res.A,
            P_given=res.P,
            family="lpvds",
            units=demos.units,
            frame=demos.frame,
        ).check()
    except SolverError as exc:
        raise SolverError(f"LPV-DS produced an invalid model: {exc.message}") from None


def _lpvds_result(
    res: LPVDSFit, model: DSModel, x: np.ndarray, v: np.ndarray, cfg: FitConfig
) -> FitResult:
    """The FitResult of an LPV-DS fit: objective = training MSE [units^2/s^2]; the
    "optimiser" is the SDP solver (its status is the message)."""
    from vilcli.ds.metrics import edot, velocity_rmse

    pred = model.velocity(x)
    auto = cfg.components == "auto"
    extra = {
        "lyapunov": res.lyapunov,
        "clustering": res.clustering,
        "components_how": res.components_how,
        "p_bound": res.p_bound,
        "solver": res.solver,
        "solver_status": res.solver_status,
        "certificate_max_eig": res.certificate.max_eig,
    }  # (no stage times: the manifest holds what the inputs determine, byte for byte)
    return FitResult(
        model=model,
        method="lpvds",
        objective=float(res.train_mse),
        objective_normalised=float(res.objective),
        initial_objective=float("nan"),
        iterations=0,
        evaluations=0,
        converged=True,
        hit_iteration_limit=False,
        message=f"{res.solver} {res.solver_status}",
        n_components=res.n_components,
        bic=res.bic,
        velocity_rmse=velocity_rmse(pred, v),
        edot=edot(pred, v),
        em_log_likelihood=float("nan"),
        em_iterations=0,
        em_converged=True,
        init_solver=res.solver,
        stability_margin=float(res.certificate.margin),
        max_sym_eig=model.max_sym_eig(),
        position_scale=res.position_scale,
        velocity_scale=res.velocity_scale,
        n_samples=int(x.shape[0]),
        config=cfg,
        # the arc clustering takes K = min(bound, shortest demo / 8) by design; only a BIC
        # sweep that stops at its bound says the bound may be too small
        components_at_bound=bool(
            auto
            and res.components_how.startswith("bic")
            and res.n_components >= cfg.components_bound()
        ),
        extra=extra,
    )
