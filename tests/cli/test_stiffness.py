"""``vil stiffness``: the vil.stiffness artifact, its grids, bounds, warnings, plots, errors.

The raw sigmas, the rescaling range and the stiffness eigenvalues are recomputed here from
the model's GMM with eq. 7-11 written out independently, and compared with the payload.
"""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.support.data import (
    PNG_MAGIC,
    assert_nothing_written,
    demos_2d,
    demos_3d,
    error_line,
    ok,
    vil,
    write_demos,
)
from vilcli.artifacts.demoset import read_demoset
from vilcli.artifacts.model import read_model
from vilcli.artifacts.stiffness import STIFFNESS_SPECS, read_stiffness
from vilcli.artifacts.store import read_artifact
from vilcli.ds.model import DSModel

PARAM_KEYS = {"s_min", "s_max", "sigma_min", "sigma_max", "k0", "center", "raw_lo", "raw_hi"}
REL = 1e-9
FIGURES = (
    "fig1-stiffness-curve",
    "fig2a-demos-gmm",
    "fig2b-motion-sigma",
    "fig2c-stiffness",
    "fig3c-sigma-eigenvalues",
    "fig3d-stiffness-eigenvalues",
)


@pytest.fixture(scope="module")
def art(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 2-D (K = 3) and a 3-D (K = 2) model with their demonstrations and stiffness fields."""
    d = tmp_path_factory.mktemp("stiff")
    files = {
        "demos2": write_demos(d / "demos2.yaml", demos_2d()),
        "demos3": write_demos(d / "demos3.yaml", demos_3d()),
    }
    ok(vil("fit", files["demos2"], "-k", "3", "-o", d / "model2.yaml"))
    ok(vil("fit", files["demos3"], "-k", "2", "-o", d / "model3.yaml"))
    files["model2"], files["model3"] = d / "model2.yaml", d / "model3.yaml"
    r2 = ok(
        vil(
            "stiffness",
            files["model2"],
            "--demos",
            files["demos2"],
            "--grid",
            "30",
            "--center",
            "paper",
            "-o",
            d / "stiff2.yaml",
        )
    )
    r3 = ok(
        vil(
            "stiffness",
            files["model3"],
            "--demos",
            files["demos3"],
            "--grid",
            "8",
            "--grid-3d",
            "5",
            "-o",
            d / "stiff3.yaml",  # the default centre: midpoint
        )
    )
    files["stiff2"], files["stiff3"] = d / "stiff2.yaml", d / "stiff3.yaml"
    (d / "stiff2.err").write_text(r2.err)
    (d / "stiff3.err").write_text(r3.err)
    return files


def raw_sigma(model: DSModel, x: np.ndarray) -> np.ndarray:
    """(P, d) ascending sqrt of the eigenvalues of Sigma_x = sum_k h_k^2 Sigma_k^x (eq. 7-8)."""
    h = model.responsibilities(x)
    sig = np.einsum("pk,kij->pij", h * h, model.cov_x)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(sig), 0.0))


def rescaled(sig_raw: np.ndarray, p: dict) -> np.ndarray:
    """Raw sigma mapped linearly from [raw_lo, raw_hi] onto [sigma_min, sigma_max]."""
    slope = (p["sigma_max"] - p["sigma_min"]) / (p["raw_hi"] - p["raw_lo"])
    return p["sigma_min"] + (sig_raw - p["raw_lo"]) * slope


def eq10(sig_raw: np.ndarray, p: dict) -> np.ndarray:
    """s_i of raw sigma_i: rescale, then eq. 10-11 (the middle branch includes both ends).

    Points far from the data, where one component dominates, have exactly the sigma of that
    component, which is often raw_lo or raw_hi itself: they take the tanh branch.
    """
    sr = rescaled(sig_raw, p)
    c = (p["sigma_max"] + (1 if p["center"] == "midpoint" else -1) * p["sigma_min"]) / 2
    p1, p2 = (p["s_max"] - p["s_min"]) / 2, 2 * p["k0"] / p["s_max"] * (sr - c)
    mid = p1 * (1 - np.tanh(p2)) + p["s_min"]
    tol = 1e-9 * (p["sigma_max"] - p["sigma_min"])
    return np.where(
        sr < p["sigma_min"] - tol,
        p["s_max"],
        np.where(sr > p["sigma_max"] + tol, p["s_min"], mid),
    )


def check_spd_bounds(k: np.ndarray, dmp: np.ndarray, s_min: float, s_max: float) -> None:
    """Every K symmetric with eigenvalues in [s_min, s_max]; D in [2 sqrt s_min, 2 sqrt s_max]."""
    assert np.max(np.abs(k - np.swapaxes(k, 1, 2))) <= 1e-12 * s_max
    assert np.max(np.abs(dmp - np.swapaxes(dmp, 1, 2))) <= 1e-12 * 2 * np.sqrt(s_max)
    ek, ed = np.linalg.eigvalsh(k), np.linalg.eigvalsh(dmp)
    assert ek.min() > 0 and ed.min() > 0
    assert ek.min() >= s_min * (1 - REL) and ek.max() <= s_max * (1 + REL), (ek.min(), ek.max())
    lo, hi = 2 * np.sqrt(s_min), 2 * np.sqrt(s_max)
    assert ed.min() >= lo * (1 - REL) and ed.max() <= hi * (1 + REL), (ed.min(), ed.max())
    # D = 2 K^(1/2): same eigenvectors, d_i = 2 sqrt(s_i)
    np.testing.assert_allclose(dmp @ dmp, 4 * k, rtol=0, atol=1e-9 * 4 * s_max)


# =========================================================================== 2-D artifact
def test_manifest_ties_the_field_to_its_model(art: dict[str, Path]) -> None:
    m = yaml.safe_load(art["stiff2"].read_text())
    model_manifest = yaml.safe_load(art["model2"].read_text())
    assert m["schema"] == "vil.stiffness"
    npz_sha = hashlib.sha256(art["model2"].with_suffix(".npz").read_bytes()).hexdigest()
    assert m["model_sha256"] == model_manifest["payload"]["sha256"] == npz_sha
    p = m["stiffness"]
    assert set(p) == PARAM_KEYS
    assert (p["s_min"], p["s_max"], p["sigma_min"], p["sigma_max"], p["k0"], p["center"]) == (
        50.0,
        300.0,
        1.0,
        4.0,
        300.0,
        "paper",
    )
    # the rescaling range: smallest and largest raw sigma over the demonstration points
    model, _ = read_model(art["model2"])
    sig = raw_sigma(model, read_demoset(art["demos2"]).x)
    assert p["raw_lo"] == pytest.approx(sig.min(), rel=REL)
    assert p["raw_hi"] == pytest.approx(sig.max(), rel=REL)
    assert 0 < p["raw_lo"] < p["raw_hi"]


def test_2d_payload_shapes_and_values(art: dict[str, Path]) -> None:
    a = read_artifact(art["stiff2"], "vil.stiffness", STIFFNESS_SPECS)
    arr, p = a.arrays, a.manifest["stiffness"]
    n_grid = 30
    assert arr["grid_points"].shape == (n_grid**2, 2)
    for name in ("grid_sigma",):
        assert arr[name].shape == (n_grid**2, 2)
    for name in ("grid_K", "grid_D"):
        assert arr[name].shape == (n_grid**2, 2, 2)
    np.testing.assert_array_equal(arr["grid_kind"], 0)
    np.testing.assert_array_equal(arr["grid_shape"], [n_grid, 0, 0])
    # the grid covers the demonstrations and the target with the margin
    demos = read_demoset(art["demos2"])
    lo, hi = arr["grid_points"].min(axis=0), arr["grid_points"].max(axis=0)
    assert np.all(lo < demos.x.min(axis=0)) and np.all(hi > demos.x.max(axis=0))
    # rollouts from each demonstration's start, in the trajectory layout
    starts = arr["rollout_starts"]
    r = len(arr["rollout_t"])
    assert starts[0] == 0 and starts[-1] == r and len(starts) == demos.n_demos + 1
    for name in ("rollout_points", "rollout_sigma"):
        assert arr[name].shape == (r, 2)
    for name in ("rollout_K", "rollout_D"):
        assert arr[name].shape == (r, 2, 2)
    np.testing.assert_allclose(
        arr["rollout_points"][starts[:-1]], demos.start_points(), rtol=0, atol=1e-12
    )
    for a0, b0 in itertools.pairwise(starts):
        np.testing.assert_allclose(arr["rollout_t"][a0:b0], 0.01 * np.arange(b0 - a0), atol=1e-9)
    # sigma and K recomputed independently (eq. 7-11)
    model, _ = read_model(art["model2"])
    for where in ("grid", "rollout"):
        pts, sig = arr[f"{where}_points"], arr[f"{where}_sigma"]
        np.testing.assert_allclose(sig, raw_sigma(model, pts), rtol=1e-9, atol=1e-12 * p["raw_hi"])
        s = eq10(sig, p)
        ek = np.linalg.eigvalsh(arr[f"{where}_K"])  # ascending = s for descending sigma
        np.testing.assert_allclose(ek, np.sort(s, axis=1), rtol=1e-9, atol=1e-9 * p["s_max"])
        # the middle branch, strictly inside: the field is not only at its bounds
        sr = rescaled(sig, p)
        inside = (sr > 1.1) & (sr < 3.9)
        assert inside.any(), where


@pytest.mark.parametrize("which", ["stiff2", "stiff3"])
def test_every_k_and_d_is_spd_within_bounds(which: str, art: dict[str, Path]) -> None:
    a = read_artifact(art[which], "vil.stiffness", STIFFNESS_SPECS)
    p = a.manifest["stiffness"]
    for where in ("grid", "rollout"):
        check_spd_bounds(a.arrays[f"{where}_K"], a.arrays[f"{where}_D"], p["s_min"], p["s_max"])


def test_the_stored_parameters_rebuild_the_same_field(art: dict[str, Path]) -> None:
    """What the simulator does: the manifest's parameters give back the payload's K and D."""
    model, model_art = read_model(art["model3"])
    field, _ = read_stiffness(art["stiff3"], model, model_art.payload_sha256)
    arr = read_artifact(art["stiff3"], "vil.stiffness").arrays
    ev = field.evaluate(arr["grid_points"])
    np.testing.assert_allclose(ev.K, arr["grid_K"], rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(ev.D, arr["grid_D"], rtol=1e-12, atol=1e-10)
    for i in np.linspace(0, len(arr["rollout_t"]) - 1, 25).astype(int):
        k, dmp = field.at(arr["rollout_points"][i])
        np.testing.assert_allclose(k, arr["rollout_K"][i], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(dmp, arr["rollout_D"][i], rtol=1e-9, atol=1e-9)


# =========================================================================== 3-D artifact
def test_3d_grid_is_a_volume_and_three_mid_planes(art: dict[str, Path]) -> None:
    a = read_artifact(art["stiff3"], "vil.stiffness", STIFFNESS_SPECS)
    arr = a.arrays
    g3, g = 5, 8
    n = g3**3 + 3 * g**2
    assert arr["grid_points"].shape == (n, 3) and arr["grid_sigma"].shape == (n, 3)
    assert arr["grid_K"].shape == arr["grid_D"].shape == (n, 3, 3)
    np.testing.assert_array_equal(arr["grid_shape"], [g3, g, 0])
    kind = arr["grid_kind"]
    assert sorted(set(kind.tolist())) == [0, 1, 2, 3]
    assert [int(np.sum(kind == k)) for k in range(4)] == [g3**3, g**2, g**2, g**2]
    vol = arr["grid_points"][kind == 0]
    mid = 0.5 * (vol.min(axis=0) + vol.max(axis=0))
    for k, fixed in ((1, 2), (2, 1), (3, 0)):  # x1-x2, x1-x3, x2-x3 planes
        plane = arr["grid_points"][kind == k]
        np.testing.assert_allclose(plane[:, fixed], mid[fixed], rtol=1e-12)
        assert len(np.unique(plane[:, [i for i in range(3) if i != fixed]], axis=0)) == g * g
    assert a.manifest["stiffness"]["center"] == "midpoint"
    assert len(arr["rollout_starts"]) == 4 and arr["rollout_points"].shape[1] == 3


def test_jump_warning_for_the_printed_centre_only(art: dict[str, Path]) -> None:
    paper = (art["stiff2"].parent / "stiff2.err").read_text()
    assert f"warning: {art['stiff2']}: stiffness curve (center=paper, k0=300) jumps by" in paper
    assert yaml.safe_load(art["stiff2"].read_text())["summary"]["jump_warning"] is True
    midpoint = (art["stiff3"].parent / "stiff3.err").read_text()
    assert "warning" not in midpoint and "wrote" in midpoint
    assert yaml.safe_load(art["stiff3"].read_text())["stiffness"]["center"] == "midpoint"
    s = yaml.safe_load(art["stiff3"].read_text())["summary"]
    assert s["jump_warning"] is False and s["jump_fraction"] < 0.01


def test_options_and_config_precedence(art: dict[str, Path], tmp_path: Path) -> None:
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text(
        "schema: vil.pipeline\nversion: 1\nname: t\n"
        "stiffness:\n  s_min: 10.0\n  s_max: 100.0\n  center: midpoint\n  grid: 12\n"
    )
    out = tmp_path / "s.yaml"
    args = ("--sigma-min", "0.5", "--sigma-max", "2.5", "--k0", "180", "--s-max", "120")
    r = ok(vil("stiffness", art["model2"], "--demos", art["demos2"], "-c", cfg, *args, "-o", out))
    a = read_artifact(out, "vil.stiffness", STIFFNESS_SPECS)
    p = a.manifest["stiffness"]
    assert (p["s_min"], p["s_max"], p["sigma_min"], p["sigma_max"], p["k0"], p["center"]) == (
        10.0,
        120.0,
        0.5,
        2.5,
        180.0,
        "midpoint",
    )
    assert a.arrays["grid_points"].shape == (144, 2)
    check_spd_bounds(a.arrays["grid_K"], a.arrays["grid_D"], 10.0, 120.0)
    ek = np.linalg.eigvalsh(a.arrays["rollout_K"])
    assert ek.max() > 100.0  # the s_max override is used, not only recorded
    assert "warning" not in r.err  # p2 = +-3 at the ends with the midpoint: jumps of 0.25 %


def test_plots_write_the_six_figures(art: dict[str, Path], tmp_path: Path) -> None:
    plots = tmp_path / "plots"
    out = tmp_path / "s.yaml"
    ok(
        vil(
            "stiffness",
            art["model2"],
            "--demos",
            art["demos2"],
            "--grid",
            "20",
            "--center",
            "midpoint",
            "-o",
            out,
            "--plots",
            plots,
        )
    )
    assert sorted(p.name for p in plots.iterdir()) == sorted(f"s-{f}.png" for f in FIGURES)
    for f in FIGURES:
        png = (plots / f"s-{f}.png").read_bytes()
        assert png.startswith(PNG_MAGIC) and len(png) > 5_000, f


def test_same_inputs_same_bytes(art: dict[str, Path], tmp_path: Path) -> None:
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        ok(
            vil(
                "stiffness",
                art["model3"],
                "--demos",
                art["demos3"],
                "--grid",
                "6",
                "--grid-3d",
                "4",
                "-o",
                tmp_path / sub / "s.yaml",
            )
        )
    for suffix in (".yaml", ".npz"):
        a = (tmp_path / "a" / f"s{suffix}").read_bytes()
        assert a == (tmp_path / "b" / f"s{suffix}").read_bytes()


# =========================================================================== bad input
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--s-min", "300", "--s-max", "300"), "s_min (300.0) must be smaller than s_max (300.0)"),
        (("--s-min", "400"), "s_min (400.0) must be smaller than s_max (300.0)"),
        (("--s-min", "-5"), "--s-min: s_min must be a number in [0, 50000] N/m, not -5.0"),
        (("--s-max", "1e9"), "--s-max: s_max must be a number in (0, 50000] N/m, not 1000000000.0"),
        (("--s-min", "-20", "--s-max", "-10"), "s_min must be a number in [0, 50000] N/m"),
        (("--sigma-min", "4", "--sigma-max", "1"), "sigma_min (4.0) must be smaller"),
        (("--sigma-min", "2", "--sigma-max", "2"), "sigma_min (2.0) must be smaller"),
        (("--k0", "0"), "--k0: k0 must be a number > 0 N/m, not 0.0"),
        (("--center", "middle"), "center must be 'paper' or 'midpoint'"),
        (("--grid", "1"), "--grid: grid must be an integer in [2, 500], not 1"),
        (("--grid-3d", "1000"), "--grid-3d: grid_3d must be an integer in [2, 100], not 1000"),
        (("--margin", "nan"), "--margin: margin must be a finite number, not nan"),
    ],
)
def test_bad_parameters(
    args: tuple[str, ...], message: str, art: dict[str, Path], tmp_path: Path
) -> None:
    r = vil("stiffness", art["model2"], "--demos", art["demos2"], *args, "-o", tmp_path / "s.yaml")
    assert message in error_line(r)
    assert_nothing_written(tmp_path, "s")


def test_a_demoset_given_as_the_model(art: dict[str, Path], tmp_path: Path) -> None:
    r = vil("stiffness", art["demos2"], "--demos", art["demos2"], "-o", tmp_path / "s.yaml")
    assert error_line(r, art["demos2"]) == "is a 'vil.demoset' artifact, expected vil.model"
    assert_nothing_written(tmp_path, "s")


def test_a_stiffness_artifact_given_as_the_model(art: dict[str, Path], tmp_path: Path) -> None:
    r = vil("stiffness", art["stiff2"], "--demos", art["demos2"], "-o", tmp_path / "s.yaml")
    assert error_line(r, art["stiff2"]) == "is a 'vil.stiffness' artifact, expected vil.model"
    assert_nothing_written(tmp_path, "s")


def test_demos_of_another_dimension(art: dict[str, Path], tmp_path: Path) -> None:
    r = vil("stiffness", art["model2"], "--demos", art["demos3"], "-o", tmp_path / "s.yaml")
    msg = error_line(r, art["demos3"])
    assert msg == "the demonstrations are 3-D but the model is 2-D"
    assert_nothing_written(tmp_path, "s")


def test_output_folder_missing(art: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "nope" / "s.yaml"
    r = vil("stiffness", art["model2"], "--demos", art["demos2"], "-o", out)
    assert error_line(r, out) == f"output folder '{out.parent.as_posix()}' does not exist"


def test_a_tampered_model_payload_is_refused(art: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    for suffix in (".yaml", ".npz"):
        shutil.copy(art["model2"].with_suffix(suffix), tmp_path / f"model2{suffix}")
    payload = bytearray((tmp_path / "model2.npz").read_bytes())
    payload[-30] ^= 0xFF
    (tmp_path / "model2.npz").write_bytes(bytes(payload))
    model = tmp_path / "model2.yaml"
    r = vil("stiffness", model, "--demos", art["demos2"], "-o", tmp_path / "s.yaml")
    assert "does not match the manifest's sha256" in error_line(r, model)
    assert_nothing_written(tmp_path, "s")


def test_figures_selects_what_plots_draws(art: dict[str, Path], tmp_path: Path) -> None:
    plots = tmp_path / "plots"
    ok(vil("stiffness", art["model2"], "--demos", art["demos2"], "--grid", "20",
           "-o", tmp_path / "n.yaml", "--plots", plots, "--figures", "fig3d, fig1"))  # fmt: skip
    assert sorted(p.name for p in plots.iterdir()) == [
        "n-fig1-stiffness-curve.png",
        "n-fig3d-stiffness-eigenvalues.png",
    ]


@pytest.mark.parametrize(
    ("figures", "plots", "message"),
    [
        ("fig2a,fig9", True, "unknown figure 'fig9' (choose from fig1, fig2a, fig2b, fig2c, "
         "fig3c, fig3d)"),
        ("fig2a", False, "names the figures of --plots, which is not given"),
    ],
)  # fmt: skip
def test_bad_figure_selection_is_a_usage_error(
    art: dict[str, Path], tmp_path: Path, figures: str, plots: bool, message: str
) -> None:
    extra = ["--plots", tmp_path / "plots"] if plots else []
    out = tmp_path / "s.yaml"
    r = vil("stiffness", art["model2"], "--demos", art["demos2"], "-o", out, *extra,
            "--figures", figures)  # fmt: skip
    assert r.code == 2
    assert error_line(r, "--figures") == message
    assert not out.exists()


def test_without_output_only_the_figures_are_written(art: dict[str, Path], tmp_path: Path) -> None:
    """The figures-only form (no -o) writes the same figures, byte for byte, as the run
    that writes the artifact, named by --prefix (default: stiffness), and nothing else."""
    with_art, alone = tmp_path / "with", tmp_path / "alone"
    base = ("stiffness", art["model2"], "--demos", art["demos2"], "--grid", "20")
    figs = ("--figures", "fig2c,fig3d")
    ok(vil(*base, "-o", tmp_path / "n.yaml", "--plots", with_art, *figs))
    ok(vil(*base, "--plots", alone, "--prefix", "n", *figs))
    names = ["n-fig2c-stiffness.png", "n-fig3d-stiffness-eigenvalues.png"]
    assert sorted(p.name for p in alone.iterdir()) == names
    for name in names:
        assert (alone / name).read_bytes() == (with_art / name).read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alone", "n.npz", "n.yaml", "with"]
    ok(vil(*base, "--plots", tmp_path / "default", "--figures", "fig1"))
    assert [p.name for p in (tmp_path / "default").iterdir()] == [
        "stiffness-fig1-stiffness-curve.png"
    ]


def test_figures_only_usage_errors(art: dict[str, Path], tmp_path: Path) -> None:
    """Neither -o nor --plots, or a --prefix that would leave the folder: exit 2, one line,
    nothing written."""
    base = ("stiffness", art["model2"], "--demos", art["demos2"])
    r = vil(*base)
    assert r.code == 2
    assert error_line(r) == "give the output (-o) or a figures folder (--plots), or both"
    r = vil(*base, "--plots", tmp_path / "plots", "--prefix", "../up")
    assert r.code == 2
    assert "../up" in error_line(r, "--prefix")
    assert list(tmp_path.iterdir()) == []
