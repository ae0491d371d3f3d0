"""``vil fit``, ``vil rollout`` and ``vil evaluate`` through the real entry point.

Small 2-D demonstrations (3 x 70 samples, tests/_data.py) keep every fit well under a second.
The fitted quantities are checked against independent computations (the GMM likelihood with
scipy, the velocity error, an RK4 step by hand), not only against what the manifest says.
"""

from __future__ import annotations

import re
import typing
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.support.data import (
    PNG_MAGIC,
    arc,
    assert_nothing_written,
    demos_2d,
    demos_3d,
    error_line,
    ok,
    vil,
    write_csv,
    write_demos,
)
from vilcli.artifacts.demoset import read_demoset, write_demoset
from vilcli.artifacts.model import read_model, write_model
from vilcli.artifacts.store import read_artifact
from vilcli.data.demoset import DemoSet
from vilcli.ds.fit import DEFAULT_RELATIVE_MARGIN, FitConfig
from vilcli.ds.model import DSModel
from vilcli.errors import SolverError

SUMMARY_KEYS = {"K", "d", "method", "objective", "max_sym_eig", "iterations", "converged"}


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Demosets and one reference model (K = 3), shared by the module."""
    d = tmp_path_factory.mktemp("fit-data")
    files = {
        "demos": write_demos(d / "demos.yaml", demos_2d()),
        "demos3": write_demos(d / "demos3.yaml", demos_3d()),
    }
    ok(vil("fit", files["demos"], "-k", "3", "-o", d / "model.yaml"))
    files["model"] = d / "model.yaml"
    return files


def manifest(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def nll(model: DSModel, demos: DemoSet) -> float:
    """Mean negative log-likelihood of [x - x*; xdot] under the model's GMM (scipy)."""
    from scipy.stats import multivariate_normal

    z = np.hstack([demos.x - model.attractor, demos.xdot])
    p = sum(
        model.priors[k] * multivariate_normal(model.means[k], model.covariances[k]).pdf(z)
        for k in range(model.K)
    )
    return float(-np.mean(np.log(p)))


def mse(model: DSModel, demos: DemoSet) -> float:
    err = model.velocity(demos.x) - demos.xdot
    return float(np.mean(np.sum(err * err, axis=1)))


# =========================================================================== fit: results
def test_fit_writes_a_stable_model_with_its_summary(data: dict[str, Path]) -> None:
    m = manifest(data["model"])
    assert m["schema"] == "vil.model"
    assert SUMMARY_KEYS <= set(m["summary"]), sorted(m["summary"])
    s = m["summary"]
    model, _ = read_model(data["model"])
    demos = read_demoset(data["demos"])
    assert (s["K"], s["d"], s["method"]) == (3, 2, "seds-likelihood")
    assert model.K == 3 and model.d == 2
    assert isinstance(s["iterations"], int) and s["iterations"] >= 1
    assert isinstance(s["converged"], bool)
    assert s["max_sym_eig"] < 0
    assert s["max_sym_eig"] == pytest.approx(model.max_sym_eig(), rel=1e-12)
    a = model.A
    assert np.max(np.linalg.eigvalsh(a + np.swapaxes(a, 1, 2))) < 0
    # the objective is the mean negative log-likelihood of the joint data (eq. 6)
    assert s["objective"] == pytest.approx(nll(model, demos), rel=1e-9)
    # the target is the mean of the end points, and the model's equilibrium
    np.testing.assert_allclose(model.attractor, demos.attractor(), atol=1e-12)
    np.testing.assert_allclose(model.velocity(model.attractor), 0.0, atol=1e-12)
    assert m["params"]["components"] == 3 and m["params"]["method"] == "seds-likelihood"


def test_method_mse_minimises_the_velocity_error(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "mse.yaml"
    ok(vil("fit", data["demos"], "-k", "3", "--method", "seds-mse", "-o", out))
    s = manifest(out)["summary"]
    model, _ = read_model(out)
    demos = read_demoset(data["demos"])
    assert s["method"] == "seds-mse" and manifest(out)["params"]["method"] == "seds-mse"
    assert s["objective"] == pytest.approx(mse(model, demos), rel=1e-9)
    assert s["velocity_rmse"] ** 2 == pytest.approx(s["objective"], rel=1e-9)
    assert s["max_sym_eig"] < 0
    # the velocity objective gives a clearly smaller velocity error than the likelihood one
    lik, _ = read_model(data["model"])
    assert mse(model, demos) < 0.5 * mse(lik, demos)


@pytest.mark.parametrize("k", [1, 2])
def test_components_fixed(k: int, data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "--components", str(k), "-o", out))
    model, art = read_model(out)
    assert art.summary["K"] == k and model.K == k
    assert art.summary["bic"] is None
    np.testing.assert_allclose(model.priors.sum(), 1.0, atol=1e-12)


def test_components_auto_picks_the_best_bic(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "auto.yaml"
    ok(vil("fit", data["demos"], "-k", "auto", "--max-components", "3", "-o", out))
    m = manifest(out)
    bic = m["summary"]["bic"]
    assert [k for k, _ in bic] == [1, 2, 3]
    best = min(bic, key=lambda kb: kb[1])[0]
    assert m["summary"]["K"] == best
    assert m["params"]["components"] == "auto" and m["params"]["max_components"] == 3


def test_same_inputs_and_seed_give_identical_bytes(data: dict[str, Path], tmp_path: Path) -> None:
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        ok(vil("fit", data["demos"], "-k", "3", "--seed", "1", "-o", tmp_path / sub / "m.yaml"))
        lpv = tmp_path / sub / "lpv.yaml"
        ok(vil("fit", data["demos"], "--method", "lpvds", "-o", lpv))
    for name in ("m", "lpv"):  # (LPV-DS manifests held wall-clock stage times)
        for suffix in (".yaml", ".npz"):
            a = (tmp_path / "a" / f"{name}{suffix}").read_bytes()
            assert a == (tmp_path / "b" / f"{name}{suffix}").read_bytes(), name + suffix
    assert manifest(tmp_path / "a" / "m.yaml")["params"]["seed"] == 1
    # another seed starts EM elsewhere: a different model (seed 0 vs 1 differ on this data)
    other = manifest(data["model"])
    assert other["params"]["seed"] == 0
    assert other["payload"]["sha256"] != manifest(tmp_path / "a" / "m.yaml")["payload"]["sha256"]


def test_stability_margin_is_imposed(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "-k", "2", "--stability-margin", "0.5", "-o", out))
    model, art = read_model(out)
    assert art.summary["stability_margin"] == 0.5
    assert art.params["stability_margin"] == 0.5
    a = model.A
    lam = np.linalg.eigvalsh(a + np.swapaxes(a, 1, 2))
    assert np.max(lam) <= -2 * 0.5 * (1 - 1e-9), lam
    assert art.summary["max_sym_eig"] <= -1.0 * (1 - 1e-9)


def test_reg_covar_is_a_floor_relative_to_the_data_variance(
    data: dict[str, Path], tmp_path: Path
) -> None:
    demos = read_demoset(data["demos"])
    y = demos.x - demos.attractor()
    var = float(np.mean(y * y))  # the data's variance per coordinate, about the target
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "-k", "3", "--reg-covar", "0.1", "-o", out))
    model, art = read_model(out)
    assert art.params["reg_covar"] == 0.1  # the largest accepted floor
    floor = np.linalg.eigvalsh(model.cov_x).min()
    assert floor >= 0.1 * var * (1 - 1e-6), floor / var
    default, _ = read_model(data["model"])
    assert np.linalg.eigvalsh(default.cov_x).min() < 0.05 * var  # the option made a difference


def test_max_iter_1_says_it_hit_the_limit(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    r = ok(vil("fit", data["demos"], "-k", "3", "--max-iter", "1", "-o", out))
    s = manifest(out)["summary"]
    assert s["iterations"] == 1
    assert s["hit_iteration_limit"] is True and s["converged"] is False
    assert f"warning: {out}: the optimiser stopped before converging" in r.err
    assert s["max_sym_eig"] < 0
    model, _ = read_model(out)  # still passes the stability check on reading
    assert model.max_sym_eig() < 0


def test_tol_stops_the_optimiser_earlier(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "-k", "3", "--tol", "0.1", "-o", out))
    loose = manifest(out)
    assert loose["params"]["tol"] == 0.1
    full = manifest(data["model"])["summary"]
    assert full["converged"] is True
    assert loose["summary"]["converged"] is True
    assert loose["summary"]["iterations"] < full["iterations"]
    assert loose["summary"]["objective"] >= full["objective"] - 1e-9


def test_plots_folder_gets_a_png(data: dict[str, Path], tmp_path: Path) -> None:
    plots = tmp_path / "plots"  # created by the command
    ok(vil("fit", data["demos"], "-k", "2", "-o", tmp_path / "m.yaml", "--plots", plots))
    files = sorted(p.name for p in plots.iterdir())
    assert files == ["m-field.png"]
    png = (plots / "m-field.png").read_bytes()
    assert png.startswith(PNG_MAGIC) and len(png) > 10_000


def test_config_section_and_cli_precedence(data: dict[str, Path], tmp_path: Path) -> None:
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text(
        "schema: vil.pipeline\nversion: 1\nname: t\n"
        "fit:\n  method: seds-mse\n  components: 2\n  seed: 1\n  max_iter: 50\n"
    )
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "-c", cfg, "-o", out))
    p = manifest(out)["params"]
    assert (p["method"], p["components"], p["seed"], p["max_iter"]) == ("seds-mse", 2, 1, 50)
    assert manifest(out)["summary"]["K"] == 2
    # options on the command line override the section, the rest of it still applies
    ok(vil("fit", data["demos"], "-c", cfg, "-k", "1", "--max-iter", "7", "-o", out))
    m = manifest(out)
    assert m["params"]["components"] == 1 and m["summary"]["K"] == 1
    assert m["params"]["max_iter"] == 7
    assert m["params"]["method"] == "seds-mse" and m["params"]["seed"] == 1


def test_config_unknown_key_names_the_file(data: dict[str, Path], tmp_path: Path) -> None:
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text("schema: vil.pipeline\nversion: 1\nname: t\nfit:\n  componets: 2\n")
    r = vil("fit", data["demos"], "-c", cfg, "-o", tmp_path / "m.yaml")
    msg = error_line(r, cfg)
    assert msg.startswith("fit: ") and "'componets'" in msg, msg  # the schema refuses it
    assert_nothing_written(tmp_path, "m")


def test_bad_cli_value_is_not_blamed_on_the_config(data: dict[str, Path], tmp_path: Path) -> None:
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text("schema: vil.pipeline\nversion: 1\nname: t\nfit:\n  seed: 1\n")
    r = vil("fit", data["demos"], "-c", cfg, "--method", "seds-magic", "-o", tmp_path / "m.yaml")
    msg = error_line(r)
    assert "unknown fit method 'seds-magic'" in msg
    assert str(cfg) not in msg, msg


# =========================================================================== fit: bad input
def test_demoset_without_velocities(tmp_path: Path, run_vil: Callable) -> None:
    csv = write_csv(tmp_path / "a.csv", "t,x,y", arc(40))
    ok(run_vil("ingest", csv, "-o", tmp_path / "raw.yaml"))
    r = run_vil("fit", tmp_path / "raw.yaml", "-k", "1", "-o", tmp_path / "m.yaml")
    assert "no velocities" in error_line(r, tmp_path / "raw.yaml")
    assert_nothing_written(tmp_path, "m")


def test_more_components_than_samples(tmp_path: Path) -> None:
    src = write_demos(tmp_path / "short.yaml", demos_2d(n=10))
    r = vil("fit", src, "-k", "31", "-o", tmp_path / "m.yaml")
    assert error_line(r, src) == "cannot fit K = 31 components to 30 samples"
    assert_nothing_written(tmp_path, "m")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--method", "seds-magic"), "unknown fit method 'seds-magic'"),
        (("--components", "0"), "components must be an integer in [1, 64] or 'auto', got 0"),
        (("--components", "abc"), "--components: must be a positive integer or 'auto', not 'abc'"),
        (("--components", "-2"), "components must be an integer in [1, 64] or 'auto', got -2"),
        (("--reg-covar", "0"), "reg_covar must be a number in [1e-12, 0.1], not 0.0"),
        (("--max-iter", "0"), "max_iter must be an integer in [1, 100000], not 0"),
        (("--stability-margin", "-1"), "stability_margin must be a number > 0 1/s, not -1.0"),
    ],
)
def test_bad_options(
    args: tuple[str, ...], message: str, data: dict[str, Path], tmp_path: Path
) -> None:
    r = vil("fit", data["demos"], *args, "-o", tmp_path / "m.yaml")
    assert message in error_line(r)
    assert_nothing_written(tmp_path, "m")


def test_model_given_where_a_demoset_is_expected(data: dict[str, Path], tmp_path: Path) -> None:
    r = vil("fit", data["model"], "-o", tmp_path / "m.yaml")
    msg = error_line(r, data["model"])
    assert msg == "is a 'vil.model' artifact, expected vil.demoset"
    assert_nothing_written(tmp_path, "m")


def test_trajectories_are_not_training_data(data: dict[str, Path], tmp_path: Path) -> None:
    ok(vil("rollout", data["model"], "--demos", data["demos"], "-o", tmp_path / "r.yaml"))
    r = vil("fit", tmp_path / "r.yaml", "-o", tmp_path / "m.yaml")
    assert "is a 'vil.trajectories' artifact, expected vil.demoset" in error_line(r)
    assert_nothing_written(tmp_path, "m")


def test_output_folder_missing(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "nope" / "m.yaml"
    r = vil("fit", data["demos"], "-o", out)
    assert error_line(r, out) == f"output folder '{out.parent.as_posix()}' does not exist"
    assert not out.parent.exists()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # as the real CLI: warnings do not stop it
def test_degenerate_velocities_make_the_solver_fail(tmp_path: Path) -> None:
    """One absurd velocity sample: the SEDS objective is not finite at its initial point.

    The squares of 1e160 overflow, so the normalised problem is degenerate; the fit must stop
    with a one-line SolverError naming the demoset, and write nothing.
    """
    d = demos_2d()
    v = d.xdot.copy()
    v[5] = [1e160, -1e160]
    src = write_demos(tmp_path / "bad.yaml", DemoSet(t=d.t, x=d.x, xdot=v, starts=d.starts))
    r = vil("fit", src, "-k", "2", "-o", tmp_path / "m.yaml")
    msg = error_line(r, src)
    assert r.code == SolverError.exit_code
    assert "objective is not finite" in msg, msg
    assert_nothing_written(tmp_path, "m")


def _hand_model(a: np.ndarray) -> DSModel:
    """K = 1, d = 2 model with the given A (joint covariance built from it)."""
    s = np.array([[2.0, 0.3], [0.3, 1.0]])
    mu = np.array([-1.0, 0.5])
    c = 0.1 * np.eye(2)
    cov = np.block([[s, s @ a.T], [a @ s, a @ s @ a.T + c]])
    return DSModel(
        priors=np.array([1.0]),
        means=np.concatenate([mu, a @ mu])[None, :],
        covariances=cov[None],
        attractor=np.zeros(2),
    )


def test_write_model_refuses_an_unstable_model(tmp_path: Path) -> None:
    good = _hand_model(np.array([[-1.0, 0.2], [-0.2, -0.5]]))
    summary = {
        "method": "seds-likelihood",
        "K": 1,
        "d": 2,
        "objective": 0.0,
        "max_sym_eig": good.max_sym_eig(),
        "iterations": 0,
        "converged": True,
    }
    write_model(tmp_path / "good.yaml", good, params={}, summary=summary)
    assert read_model(tmp_path / "good.yaml")[0].max_sym_eig() < 0
    bad = _hand_model(np.array([[0.5, 0.0], [0.0, -1.0]]))  # expands along x1
    assert bad.max_sym_eig() > 0
    with pytest.raises(SolverError, match=r"not stable: A_k \+ A_k\^T is not negative definite"):
        write_model(tmp_path / "bad.yaml", bad, params={}, summary={**summary, "max_sym_eig": -1.0})
    assert_nothing_written(tmp_path, "bad")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_huge_positions_give_a_clean_error(tmp_path: Path) -> None:
    d = demos_2d()
    x = d.x.copy()
    x[5] = [1e200, 1e200]
    src = write_demos(tmp_path / "big.yaml", DemoSet(t=d.t, x=x, xdot=d.xdot, starts=d.starts))
    r = vil("fit", src, "-k", "2", "-o", tmp_path / "m.yaml")
    error_line(r, src)  # one line naming the file, not an internal error (exit 70)
    assert_nothing_written(tmp_path, "m")


def test_tiny_reg_covar_with_a_resting_start(tmp_path: Path) -> None:
    d = demos_2d()
    x, v = d.x.copy(), d.xdot.copy()
    x[:50], v[:50] = x[0], 0.0  # the first demonstration waits 50 samples, then moves
    src = write_demos(tmp_path / "rest.yaml", DemoSet(t=d.t, x=x, xdot=v, starts=d.starts))
    r = vil("fit", src, "-k", "2", "--reg-covar", "1e-20", "-o", tmp_path / "m.yaml")
    assert r.code == 2  # refused as below round-off, in one line, naming the option
    assert error_line(r, "--reg-covar") == "reg_covar must be a number in [1e-12, 0.1], not 1e-20"
    assert_nothing_written(tmp_path, "m")
    r = vil("fit", src, "-k", "2", "--reg-covar", "1e-12", "-o", tmp_path / "m.yaml")
    if r.code != 0:  # the smallest accepted floor: either it fits, or it says why in one line
        error_line(r, src)
        assert_nothing_written(tmp_path, "m")


def _help_default(option: str) -> str:
    from vilcli.cli.fit import fit_cmd

    hint = typing.get_type_hints(fit_cmd, include_extras=True)[option]
    text = hint.__metadata__[0].help  # the typer.Option of the Annotated parameter
    found = re.search(r"\[default: ([^\]]+)\]", text)
    assert found, text
    return found.group(1)


def test_help_states_the_real_defaults() -> None:
    cfg = FitConfig()
    assert int(_help_default("max_iter")) == cfg.max_iter
    assert float(_help_default("tol")) == cfg.tol
    seds, lpvds = FitConfig(), FitConfig(method="lpvds")
    assert (
        _help_default("reg_covar")
        == f"{seds.covar_floor():g} (SEDS), {lpvds.covar_floor():g} (lpvds)"
    )
    assert _help_default("max_components") == (
        f"{seds.components_bound()} (SEDS), {lpvds.components_bound()} (lpvds)"
    )
    margin = _help_default("stability_margin")
    assert margin.startswith(
        f"{DEFAULT_RELATIVE_MARGIN['seds-likelihood']:g} (seds-likelihood) or "
        f"{DEFAULT_RELATIVE_MARGIN['seds-mse']:g} (seds-mse) x"
    )
    assert cfg.relative_margin is None


# =========================================================================== rollout
def read_traj(path: Path) -> tuple[DemoSet, dict]:
    return read_demoset(path, kinds=("vil.trajectories",)), manifest(path)


def test_rollout_from_several_starts(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.yaml"
    starts = [(-10.0, 0.0), (-8.0, 2.5), (-3.0, -1.0)]
    args = [f"--start={a},{b}" for a, b in starts]
    ok(vil("rollout", data["model"], *args, "-o", out))
    traj, m = read_traj(out)
    model, _ = read_model(data["model"])
    assert m["schema"] == "vil.trajectories" and traj.n_demos == 3
    assert m["params"]["starts"] == [list(p) for p in starts]
    assert m["summary"]["converged"] == [True] * 3 and m["summary"]["all_converged"] is True
    np.testing.assert_allclose(traj.start_points(), np.array(starts), rtol=0, atol=1e-14)
    # layout of a demoset: per-rollout time from 0 at dt, xdot = f(x), starts offsets
    assert traj.starts[0] == 0 and traj.starts[-1] == traj.n_samples
    np.testing.assert_allclose(traj.xdot, model.velocity(traj.x), rtol=1e-12, atol=1e-12)
    for sl, err in zip(traj.slices(), m["summary"]["final_error"], strict=True):
        n = sl.stop - sl.start
        np.testing.assert_allclose(traj.t[sl], 0.01 * np.arange(n), atol=1e-9)
        dist = np.linalg.norm(traj.x[sl] - model.attractor, axis=1)
        assert dist[-1] < 1e-3 <= dist[-2]  # stops at the first sample within tol
        assert err == pytest.approx(dist[-1], rel=1e-12)
        np.testing.assert_allclose(traj.x[sl][1], traj.x[sl][0] + 0.01 * traj.xdot[sl][0])
    tc = m["summary"]["time_to_converge"]
    np.testing.assert_allclose(tc, 0.01 * (traj.lengths() - 1), atol=1e-9)


def test_rollout_from_the_demonstrations(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.yaml"
    r = ok(vil("rollout", data["model"], "--demos", data["demos"], "-o", out))
    traj, _ = read_traj(out)
    demos = read_demoset(data["demos"])
    assert traj.n_demos == demos.n_demos
    np.testing.assert_allclose(traj.start_points(), demos.start_points(), rtol=0, atol=1e-14)
    assert "3/3 rollouts converged" in r.err


def test_rollout_rk4_and_options(data: dict[str, Path], tmp_path: Path) -> None:
    model, _ = read_model(data["model"])
    out = tmp_path / "r.yaml"
    opts = ("--dt", "0.05", "--tol", "0.2", "--max-time", "30", "--integrator", "rk4")
    ok(vil("rollout", data["model"], "--start=-9,1", *opts, "-o", out))
    traj, m = read_traj(out)
    assert m["params"] == {
        "dt": 0.05,
        "tol": 0.2,
        "max_time": 30.0,
        "integrator": "rk4",
        "starts": [[-9.0, 1.0]],
    }
    np.testing.assert_allclose(np.diff(traj.t), 0.05, atol=1e-12)
    x0, f = traj.x[0], model.velocity
    k1 = f(x0)
    k2 = f(x0 + 0.025 * k1)
    k3 = f(x0 + 0.025 * k2)
    k4 = f(x0 + 0.05 * k3)
    rk4 = x0 + 0.05 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(traj.x[1], rk4, rtol=1e-12, atol=1e-12)
    dist = np.linalg.norm(traj.x - model.attractor, axis=1)
    assert dist[-1] < 0.2 <= dist[-2]


def test_rollout_that_runs_out_of_time(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.yaml"
    r = ok(vil("rollout", data["model"], "--start=-10,0", "--max-time", "0.5", "-o", out))
    traj, m = read_traj(out)
    assert traj.n_samples == 51  # t = 0, 0.01, ..., 0.5
    assert m["summary"]["converged"] == [False] and m["summary"]["all_converged"] is False
    assert m["summary"]["time_to_converge"] == [None]
    assert m["summary"]["final_error"][0] > 1.0
    assert f"warning: {out}: 1 rollouts did not converge in 0.5 s" in r.err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--start=-10,0,1",), "--start -10,0,1: must be 2 numbers (the model is 2-D), not 3"),
        (("--start=-10",), "--start -10: must be 2 numbers (the model is 2-D), not 1"),
        (("--start=a,b",), "--start a,b: is not a comma-separated list of numbers"),
        (("--start=nan,0",), "--start nan,0: must be finite numbers"),
        ((), "give --start points or --demos DEMOS.yaml to start from"),
        (("--start=-10,0", "--integrator", "rk5"), "integrator must be 'euler' or 'rk4'"),
        (("--start=-10,0", "--dt", "0"), "--dt: dt must be a number > 0 s, not 0.0"),
    ],
)
def test_rollout_bad_input(
    args: tuple[str, ...], message: str, data: dict[str, Path], tmp_path: Path
) -> None:
    r = vil("rollout", data["model"], *args, "-o", tmp_path / "r.yaml")
    assert message in error_line(r)
    assert_nothing_written(tmp_path, "r")


def test_rollout_demos_of_another_dimension(data: dict[str, Path], tmp_path: Path) -> None:
    r = vil("rollout", data["model"], "--demos", data["demos3"], "-o", tmp_path / "r.yaml")
    msg = error_line(r, data["demos3"])
    assert msg == "demonstrations are 3-D, the model is 2-D"
    assert_nothing_written(tmp_path, "r")


# =========================================================================== evaluate
def table(out: str) -> tuple[list[list[str]], str]:
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["demo", "name", "vRMSE"]
    assert lines[-2].startswith("overall: ")
    assert lines[-1].startswith("start and end: the rollouts take up to ")
    return [ln.split() for ln in lines[1:-2]], lines[-2]


def rmse(model: DSModel, demos: DemoSet) -> float:
    return float(np.sqrt(mse(model, demos)))


def test_evaluate_prints_a_row_per_demo_and_overall(data: dict[str, Path]) -> None:
    r = ok(vil("evaluate", data["model"], data["demos"]))
    demos = read_demoset(data["demos"])
    durations = [float(demos.t[s][-1] - demos.t[s][0]) for s in demos.slices()]
    rows = [ln.split() for ln in r.out.strip().splitlines()[1:-2]]
    assert [float(row[8]) for row in rows] == pytest.approx(durations, abs=0.006)  # T_demo
    speeds = [float(np.linalg.norm(demos.xdot[s.start])) for s in demos.slices()]
    assert [float(row[10]) for row in rows] == pytest.approx(speeds, rel=1e-3)  # v0 demo
    rows, overall = table(r.out)
    model, _ = read_model(data["model"])
    demos = read_demoset(data["demos"])
    assert [row[0] for row in rows] == ["0", "1", "2"]
    assert [row[1] for row in rows] == ["demo0", "demo1", "demo2"]
    for i, row in enumerate(rows):
        assert float(row[2]) == pytest.approx(rmse(model, demos.demo(i)), rel=1e-3)
        assert row[6] == "yes"
    want = rmse(model, demos)
    got = float(re.search(r"velocity RMSE (\S+) m/s", overall).group(1))  # type: ignore[union-attr]
    assert got == pytest.approx(want, rel=1e-3)
    assert "converged 3/3" in overall


@pytest.mark.parametrize(("spec", "rows"), [("0,2", ["0", "2"]), ("1-2", ["1", "2"])])
def test_evaluate_demos_index(spec: str, rows: list[str], data: dict[str, Path]) -> None:
    r = ok(vil("evaluate", data["model"], data["demos"], "--demos-index", spec))
    got, overall = table(r.out)
    assert [row[0] for row in got] == rows
    assert f"converged {len(rows)}/{len(rows)}" in overall
    model, _ = read_model(data["model"])
    sub = read_demoset(data["demos"]).subset([int(i) for i in rows])
    got_rmse = float(re.search(r"velocity RMSE (\S+) m/s", overall).group(1))  # type: ignore[union-attr]
    assert got_rmse == pytest.approx(rmse(model, sub), rel=1e-3)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("5", "demonstration 5 is out of range 0..2"),
        ("1-3", "demonstration 3 is out of range 0..2"),
    ],
)
def test_evaluate_index_out_of_range(
    spec: str, message: str, data: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "e.yaml"
    r = vil("evaluate", data["model"], data["demos"], "--demos-index", spec, "-o", out)
    assert message in error_line(r, data["demos"])
    assert r.out == ""
    assert_nothing_written(tmp_path, "e")


def test_evaluate_bad_index_syntax(data: dict[str, Path]) -> None:
    r = vil("evaluate", data["model"], data["demos"], "--demos-index", "x")
    assert error_line(r, "--demos-index") == "'x': 'x' is not an index or a range"
    assert r.code == 2


def test_evaluate_writes_metrics(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "metrics.yaml"
    r = ok(vil("evaluate", data["model"], data["demos"], "--demos-index", "0,2", "-o", out))
    art = read_artifact(out, "vil.metrics")
    s = art.summary
    assert art.kind == "vil.metrics"
    assert {"velocity_rmse", "edot", "dtw_mean", "n_converged"} <= set(s)
    assert s["n_converged"] == 2 and art.params["demos_index"] == [0, 2]
    model, _ = read_model(data["model"])
    sub = read_demoset(data["demos"]).subset([0, 2])
    assert s["velocity_rmse"] == pytest.approx(rmse(model, sub), rel=1e-9)
    assert 0.0 <= s["edot"] <= 2.0 and s["dtw_mean"] > 0
    assert f"velocity RMSE {s['velocity_rmse']:.4g} m/s" in r.out
    # the payload is the rollouts from the selected demonstrations' starts
    starts = art.arrays["x"][art.arrays["starts"][:-1]]
    np.testing.assert_allclose(starts, sub.start_points(), rtol=0, atol=1e-14)


def test_evaluate_demos_of_another_dimension(data: dict[str, Path], tmp_path: Path) -> None:
    r = vil("evaluate", data["model"], data["demos3"], "-o", tmp_path / "e.yaml")
    assert r.code != 0 and r.code != 70, r.err
    error_line(r)
    assert_nothing_written(tmp_path, "e")


def test_failure_keeps_an_existing_model(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.yaml"
    ok(vil("fit", data["demos"], "-k", "1", "-o", out))
    before = out.read_bytes(), out.with_suffix(".npz").read_bytes()
    raw = tmp_path / "raw.yaml"
    d = demos_2d()
    write_demoset(raw, DemoSet(t=d.t, x=d.x, starts=d.starts), params={})
    assert vil("fit", raw, "-o", out).code != 0
    assert (out.read_bytes(), out.with_suffix(".npz").read_bytes()) == before


# --------------------------------------------------------------------------- lpvds
def test_fit_lpvds_writes_a_certified_model_every_stage_takes(tmp_path: Path) -> None:
    from vilcli.artifacts.model import read_model
    from vilcli.ds.stability import certify

    train = write_demos(tmp_path / "train.yaml", demos_2d())
    out = tmp_path / "model.yaml"
    r = ok(vil("fit", train, "--method", "lpvds", "-o", out, "--plots", tmp_path / "plots"))
    assert "lpvds, K=" in r.err and "max eig(A_k^T P + P A_k)" in r.err
    model, art = read_model(out)
    assert model.family == "lpvds" and art.summary["lyapunov"] == "pqlf"
    assert art.summary["family"] == "lpvds" and art.params["max_components"] == 30
    assert model.means.shape == (model.K, 2) and model.P.shape == (2, 2)
    assert certify(model.A, model.P)[0]  # exact: P > 0 and A_k^T P + P A_k < 0
    assert (tmp_path / "plots" / "model-field.png").stat().st_size > 10_000
    assert (tmp_path / "plots" / "model-lyapunov.png").stat().st_size > 10_000
    roll = ok(vil("rollout", out, "--demos", train, "-o", tmp_path / "roll.yaml"))
    assert "3/3 rollouts converged" in roll.err
    ok(vil("stiffness", out, "--demos", train, "-o", tmp_path / "stiff.yaml"))


def test_fit_lpvds_qlf_uses_the_identity(tmp_path: Path) -> None:
    from vilcli.artifacts.model import read_model

    train = write_demos(tmp_path / "train.yaml", demos_2d())
    out = tmp_path / "model.yaml"
    ok(vil("fit", train, "--method", "lpvds", "--lyapunov", "qlf", "-k", "3", "-o", out))
    model, _ = read_model(out)
    np.testing.assert_array_equal(model.P, np.eye(2))
    assert model.K == 3


def test_fit_lpvds_refuses_what_does_not_apply(tmp_path: Path) -> None:

    train = write_demos(tmp_path / "train.yaml", demos_2d())
    bad = vil("fit", train, "--method", "lpvds", "--lyapunov", "cubic", "-o", tmp_path / "m.yaml")
    assert bad.code == 2 and "lyapunov" in error_line(bad)
    bad = vil(
        "fit", train, "--method", "lpvds", "--stability-margin", "0.1", "-o", tmp_path / "m.yaml"
    )
    assert bad.code == 2 and "relative_margin" in error_line(bad)
    assert not (tmp_path / "m.yaml").exists()
