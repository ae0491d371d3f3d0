"""``vil simulate`` and ``vil compare`` on the bundled point-to-point model (3-D, metres).

The model and its stiffness come from the real pipeline (examples/point-to-point-3d/mcap with
pipelines/paper-point-to-point.yaml), built once per session; the scenarios are the bundled
paper scenarios cut to 1 s (the 20 N x 5 ms impulse at 0.5 s stays in).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.support.data import (
    PIPE_P2P,
    PNG_MAGIC,
    SCENARIOS,
    assert_nothing_written,
    demos_2d,
    error_line,
    ok,
    point_to_point_pipeline,
    vil,
    write_demos,
)
from vilcli.artifacts.model import read_model
from vilcli.artifacts.run import RUN_SPECS
from vilcli.artifacts.stiffness import read_stiffness
from vilcli.artifacts.store import read_artifact
from vilcli.errors import DivergedError
from vilcli.sim.runlog import decimation_indices

DT = 0.001
DURATION = 1.0
N = round(DURATION / DT)
STEP_ARRAYS = ("t", "x", "x_ref", "xdot", "xdot_ref", "xddot", "q", "qdot", "tau", "K", "f_ext")
WIDTH = {"t": (), "q": (7,), "qdot": (7,), "tau": (7,), "K": (3, 3)}
TOPICS = {
    "/robot_description",
    "/tf_static",
    "/tf",
    "/joint_states",
    "/ee/pose",
    "/ee/reference",
    "/stiffness",
    "/reference_path",
    "/external_force",
}
START = "2024-05-01T12:00:00Z"
START_NS = 1_714_564_800_000_000_000


def scenario(name: str, **changes: Any) -> dict[str, Any]:
    """A bundled paper scenario (variable or constant) cut to DURATION, with changes."""
    doc = yaml.safe_load((SCENARIOS / f"paper-{name}.yaml").read_text())
    doc["duration"] = DURATION
    for key, value in changes.items():
        doc[key] = value
    return doc


def write_scenario(path: Path, doc: dict[str, Any] | str) -> Path:
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The pipeline's model and stiffness, a second model (K = 1) with its own stiffness,
    and one variable-stiffness run (with MCAP) and one constant-stiffness run."""
    files: dict[str, Any] = dict(point_to_point_pipeline(tmp_path_factory))
    d = tmp_path_factory.mktemp("sim")
    ok(vil("fit", files["train"], "-c", PIPE_P2P, "-k", "1", "-o", d / "other.yaml"))
    ok(
        vil(
            "stiffness",
            d / "other.yaml",
            "--demos",
            files["train"],
            "-c",
            PIPE_P2P,
            "-o",
            d / "other-stiffness.yaml",
        )
    )
    files["other_stiffness"] = d / "other-stiffness.yaml"
    files["var_scn"] = write_scenario(d / "variable.yaml", scenario("variable"))
    files["const_scn"] = write_scenario(d / "constant.yaml", scenario("constant"))
    files["var"], files["const"] = d / "run-variable.yaml", d / "run-constant.yaml"
    files["mcap"] = d / "run-variable.mcap"
    files["var_out"] = ok(
        vil(
            "simulate",
            files["model"],
            "--stiffness",
            files["stiffness"],
            "--scenario",
            files["var_scn"],
            "-o",
            files["var"],
            "--mcap",
            files["mcap"],
            "--start-time",
            START,
        )
    )
    files["const_out"] = ok(
        vil("simulate", files["model"], "--scenario", files["const_scn"], "-o", files["const"])
    )
    return files


def run_arrays(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    art = read_artifact(path, "vil.run", RUN_SPECS)
    return art.arrays, art.manifest


# =========================================================================== good runs
@pytest.mark.parametrize("which", ["var", "const"])
def test_run_artifact_summary_and_payload(which: str, sim: dict[str, Any]) -> None:
    a, m = run_arrays(sim[which])
    s = m["summary"]
    assert m["schema"] == "vil.run"
    assert s["status"] == "ok" and s["diverged_reason"] is None
    assert s["steps"] == s["steps_planned"] == N and s["dt_s"] == DT
    assert s["mujoco_warnings"] == 0
    for name in STEP_ARRAYS:
        assert a[name].shape == (N, *WIDTH.get(name, (3,))), name
        assert np.all(np.isfinite(a[name])), name
    np.testing.assert_allclose(a["t"], DT * np.arange(N), atol=1e-12)
    goal = np.array(s["goal_m"])
    err = np.linalg.norm(a["x"] - a["x_ref"], axis=1)
    assert s["final_error_m"] == pytest.approx(np.linalg.norm(a["x"][-1] - goal), rel=1e-12)
    assert s["max_tracking_error_m"] == pytest.approx(err.max(), rel=1e-12)
    assert s["rms_tracking_error_m"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    # 1 s of a ~6 s motion: still on its way, and the summary says so
    assert s["reached_and_held"] is False and s["final_error_m"] > 0.1
    assert s["max_tracking_error_m"] < 0.05  # the controller follows the reference
    # the start is the scenario's x(0) (IK), the goal the model's attractor
    np.testing.assert_allclose(a["x"][0], [-0.56, -0.42, 0.22], atol=1e-4)
    model, model_art = read_model(sim["model"])
    np.testing.assert_allclose(goal, model.attractor, rtol=1e-12)
    assert m["params"]["model_sha256"] == model_art.payload_sha256
    # the reference: explicit Euler of the learned DS from the measured x(0), at dt
    np.testing.assert_allclose(a["x_ref"][0], a["x"][0], atol=1e-12)
    np.testing.assert_allclose(a["xdot_ref"], model.velocity(a["x_ref"]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a["x_ref"][1:], a["x_ref"][:-1] + DT * a["xdot_ref"][:-1])
    # the impulse: 20 N along x1 for 5 steps from t = 0.5 s, nothing else
    f = np.zeros((N, 3))
    f[500:505, 0] = 20.0
    np.testing.assert_array_equal(a["f_ext"], f)
    (dist,) = s["disturbances"]
    assert dist["force_N"] == [20.0, 0.0, 0.0] and dist["body"] == "link7"
    resp = dist["response"]
    assert {"max_m", "peak_accel_norm_mps2", "accel_x1_min_mps2", "accel_x1_max_mps2"} <= set(resp)
    assert 1e-5 < resp["max_m"] < 0.05 and resp["accel_x1_max_mps2"] > 0
    limits = np.max(np.abs(a["tau"]), axis=0)
    assert np.all(limits <= np.array(s["peak_torque_Nm"]) + 1e-12)


def test_variable_run_uses_the_learned_stiffness_at_the_measured_position(
    sim: dict[str, Any],
) -> None:
    a, m = run_arrays(sim["var"])
    model, model_art = read_model(sim["model"])
    field, stiff_manifest = read_stiffness(sim["stiffness"], model, model_art.payload_sha256)
    assert m["params"]["stiffness_sha256"] == stiff_manifest["payload"]["sha256"]
    for i in range(0, N, 37):
        k, _ = field.at(a["x"][i])
        np.testing.assert_allclose(a["K"][i], k, rtol=1e-9, atol=1e-9)
    ek = np.linalg.eigvalsh(a["K"])
    p = stiff_manifest["stiffness"]
    assert ek.min() >= p["s_min"] * (1 - 1e-9) and ek.max() <= p["s_max"] * (1 + 1e-9)
    # at the start, where the demonstrations vary, the learned field is compliant somewhere
    assert ek[:, 0].max() < 0.5 * (p["s_min"] + p["s_max"])
    assert not np.allclose(a["K"], run_arrays(sim["const"])[0]["K"])


def test_constant_run_uses_the_scenario_matrix(sim: dict[str, Any]) -> None:
    a, m = run_arrays(sim["const"])
    np.testing.assert_array_equal(a["K"], np.broadcast_to(np.diag([300.0] * 3), (N, 3, 3)))
    assert m["params"]["stiffness_sha256"] is None
    assert m["params"]["scenario"]["stiffness"]["mode"] == "constant"


def test_evaluate_at_desired_and_duration_override(sim: dict[str, Any], tmp_path: Path) -> None:
    doc = scenario("variable", disturbances=[])
    doc["stiffness"] = {"mode": "variable", "evaluate_at": "desired"}
    scn = write_scenario(tmp_path / "s.yaml", doc)
    out = tmp_path / "r.yaml"
    ok(
        vil(
            "simulate",
            sim["model"],
            "--stiffness",
            sim["stiffness"],
            "--scenario",
            scn,
            "--duration",
            "0.2",
            "-o",
            out,
        )
    )
    a, m = run_arrays(out)
    assert len(a["t"]) == 200 and m["summary"]["steps_planned"] == 200
    assert m["params"]["scenario"]["duration"] == 0.2
    model, model_art = read_model(sim["model"])
    field, _ = read_stiffness(sim["stiffness"], model, model_art.payload_sha256)
    for i in (0, 57, 199):
        np.testing.assert_allclose(a["K"][i], field.at(a["x_ref"][i])[0], rtol=1e-9, atol=1e-9)
    assert m["summary"]["disturbances"] == []


def test_mcap_reads_back(sim: dict[str, Any]) -> None:
    """The CLI's run log (the log itself is tested in tests/sim/test_runlog.py)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

    from vilcli.artifacts.store import read_manifest, sha256_file

    a, manifest = run_arrays(sim["var"])
    idx = decimation_indices(N, 10)
    assert len(idx) == 101  # 100 Hz over 1 s, plus the last step
    with sim["mcap"].open("rb") as fh:
        reader = make_reader(
            fh, decoder_factories=[DecoderFactory(), Ros2DecoderFactory()], validate_crcs=True
        )
        summary = reader.get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} == TOPICS
        stats = summary.statistics
        assert stats is not None
        counts = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
        once = {"/robot_description", "/tf_static", "/reference_path"}
        want = {t: 1 if t in once else len(idx) for t in TOPICS}
        want["/external_force"] = 2  # the 20 N impulse at 0.5 s: the arrow, then its deletion
        assert counts == want
        assert stats.message_start_time == START_NS  # --start-time
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        poses = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/ee/pose"])]
        joints = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/joint_states"])]
    got = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses])
    np.testing.assert_allclose(got, a["x"][idx], rtol=0, atol=1e-12)
    stamps = [(p.timestamp.seconds * 10**9 + p.timestamp.nanos - START_NS) * 1e-9 for p in poses]
    np.testing.assert_allclose(stamps, a["t"][idx], atol=1e-9)
    np.testing.assert_allclose([j.position for j in joints], a["q"][idx], rtol=0, atol=0)
    run = meta["vil.run"]
    assert run["scenario_sha256"] == sha256_file(sim["var_scn"])
    assert run["model_sha256"] == manifest["params"]["model_sha256"]
    stiff = read_manifest(sim["stiffness"], "vil.stiffness")["payload"]["sha256"]
    assert run["stiffness_sha256"] == manifest["params"]["stiffness_sha256"] == stiff


def test_bad_start_time(sim: dict[str, Any], tmp_path: Path) -> None:
    args = ["simulate", sim["model"], "--scenario", sim["const_scn"], "-o", tmp_path / "r.yaml"]
    r = vil(*args, "--mcap", tmp_path / "r.mcap", "--start-time", "yesterday")
    assert error_line(r, "--start-time") == "'yesterday' is neither ISO 8601 nor ns since the epoch"
    assert_nothing_written(tmp_path, "r")


def test_compare_prints_both_runs_and_writes_four_figures(
    sim: dict[str, Any], tmp_path: Path
) -> None:
    plots = tmp_path / "plots"
    r = ok(vil("compare", sim["const"], sim["var"], "--plots", plots))
    lines = r.out.splitlines()
    assert lines[0].split() == ["run", "constant", "variable"]
    cells = [re.split(r"\s{2,}", ln.strip()) for ln in lines[1:]]  # label, constant, variable
    rows = {c[0]: c[1:] for c in cells}
    assert all(len(c) == 3 for c in cells), cells
    sc = run_arrays(sim["const"])[1]["summary"]
    sv = run_arrays(sim["var"])[1]["summary"]
    final = rows["final error"]
    assert final == [f"{sc['final_error_m'] * 1e3:.3f} mm", f"{sv['final_error_m'] * 1e3:.3f} mm"]
    rms = rows["RMS tracking error"]
    assert rms == [f"{v['rms_tracking_error_m'] * 1e3:.3f} mm" for v in (sc, sv)]
    assert rows["reached and held"] == ["False", "False"]
    dev = rows["disturbance 0: max deviation [m]"]
    assert [float(v) for v in dev] == pytest.approx(
        [sc["disturbances"][0]["max_deviation_m"], sv["disturbances"][0]["max_deviation_m"]],
        rel=1e-3,
    )
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(f"compare-{k}.png" for k in ("error", "impulse", "stiffness", "path3d"))
    for name in names:
        png = (plots / name).read_bytes()
        assert png.startswith(PNG_MAGIC) and len(png) > 5_000, name


def test_identical_inputs_identical_run_bytes(sim: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / sim["var"].name
    ok(
        vil(
            "simulate",
            sim["model"],
            "--stiffness",
            sim["stiffness"],
            "--scenario",
            sim["var_scn"],
            "-o",
            out,
            "--mcap",
            tmp_path / sim["mcap"].name,
            "--start-time",
            str(START_NS),
        )
    )
    assert out.with_suffix(".npz").read_bytes() == sim["var"].with_suffix(".npz").read_bytes()
    assert out.read_bytes() == sim["var"].read_bytes()
    assert (tmp_path / sim["mcap"].name).read_bytes() == sim["mcap"].read_bytes()


# =========================================================================== bad input
def bad_run(sim: dict[str, Any], tmp_path: Path, doc: dict | str, *extra: str | Path) -> tuple:
    scn = write_scenario(tmp_path / "scn.yaml", doc)
    args = ["simulate", sim["model"], "--scenario", scn, "-o", tmp_path / "run.yaml"]
    r = vil(*args, "--mcap", tmp_path / "run.mcap", *extra)
    assert_nothing_written(tmp_path, "run")
    return r, scn


def test_unreachable_start(sim: dict[str, Any], tmp_path: Path) -> None:
    r, scn = bad_run(sim, tmp_path, scenario("constant", start=[3.0, 0.0, 0.0]))
    msg = error_line(r, scn)  # the scenario file is where the start comes from
    assert msg.startswith("start position [3.000, 0.000, 0.000] m is not reachable"), msg


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"version": 3}, "scenario version 3 is newer than this vilcli reads (2)"),
        ({"colour": "red"}, "Additional properties are not allowed ('colour' was unexpected)"),
        ({"start": [-0.56, float("nan"), 0.22]}, "start/1: must be a finite number, got nan"),
        ({"duration": float("nan")}, "duration: must be a finite number, got nan"),
        ({"dt": 0.05}, "dt: 0.05 is greater than the maximum of 0.01"),
        ({"start": [-0.56, 0.22]}, "start: [-0.56, 0.22] is too short"),
        ({"duration": -1}, "duration: -1 is less than or equal to the minimum of 0"),
    ],
    ids=[
        "version3",
        "unknown-key",
        "nan-start",
        "nan-duration",
        "coarse-dt",
        "short-start",
        "negative-duration",
    ],
)
def test_bad_scenarios(
    change: dict[str, Any], message: str, sim: dict[str, Any], tmp_path: Path
) -> None:
    r, scn = bad_run(sim, tmp_path, scenario("constant", **change))
    assert message in error_line(r, scn)


def test_bad_duration_option(sim: dict[str, Any], tmp_path: Path) -> None:
    r, _ = bad_run(sim, tmp_path, scenario("constant"), "--duration", "0")
    assert error_line(r, "--duration") == "must be > 0 s, got 0.0" and r.code == 2


def test_nan_written_as_yaml_nan(sim: dict[str, Any], tmp_path: Path) -> None:
    text = (SCENARIOS / "paper-constant.yaml").read_text()
    text = text.replace("duration: 22.0", "duration: 1.0")
    text = text.replace("force: [20.0, 0.0, 0.0]", "force: [.nan, 0.0, 0.0]")
    assert ".nan" in text
    r, scn = bad_run(sim, tmp_path, text)
    assert "disturbances/0/force/0: must be a finite number, got nan" in error_line(r, scn)


def test_unknown_disturbance_body_lists_the_valid_ones(sim: dict[str, Any], tmp_path: Path) -> None:
    doc = scenario("constant")
    doc["disturbances"][0]["body"] = "link9"
    r, scn = bad_run(sim, tmp_path, doc)
    msg = error_line(r, scn)
    assert "disturbances/0/body" in msg and "'link9'" in msg
    for body in ("base", *(f"link{i}" for i in range(1, 8))):
        assert f"'{body}'" in msg, body


def test_variable_mode_needs_stiffness(sim: dict[str, Any], tmp_path: Path) -> None:
    r, scn = bad_run(sim, tmp_path, scenario("variable"))
    assert "stiffness mode 'variable' needs a stiffness artifact" in error_line(r, scn)


def test_stiffness_of_another_model(sim: dict[str, Any], tmp_path: Path) -> None:
    other = sim["other_stiffness"]
    r, _ = bad_run(sim, tmp_path, scenario("variable"), "--stiffness", other)
    assert error_line(r, other).startswith("was made from another model (model payload sha256")


def test_a_2d_model_is_refused(sim: dict[str, Any], tmp_path: Path) -> None:
    src = write_demos(tmp_path / "d2.yaml", demos_2d())
    ok(vil("fit", src, "-k", "1", "-o", tmp_path / "m2.yaml"))
    scn = write_scenario(tmp_path / "scn.yaml", scenario("constant"))
    r = vil("simulate", tmp_path / "m2.yaml", "--scenario", scn, "-o", tmp_path / "run.yaml")
    msg = error_line(r, tmp_path / "m2.yaml")
    assert msg == "the simulator needs a 3-D model in metres; this one is 2-D"
    assert_nothing_written(tmp_path, "run")


def test_mcap_path_must_end_in_mcap(sim: dict[str, Any], tmp_path: Path) -> None:
    scn = write_scenario(tmp_path / "scn.yaml", scenario("constant"))
    bad = tmp_path / "run.bag"
    r = vil("simulate", sim["model"], "--scenario", scn, "-o", tmp_path / "run.yaml", "--mcap", bad)
    assert error_line(r, bad) == "the run log must end in .mcap"
    assert_nothing_written(tmp_path, "run")


def test_video_format_and_size_are_checked_before_any_input_is_read(
    sim: dict[str, Any], tmp_path: Path
) -> None:
    scn = write_scenario(tmp_path / "scn.yaml", scenario("constant"))
    missing = tmp_path / "no-model.yaml"  # were it read first, the error would name it
    out = ["-o", tmp_path / "run.yaml"]
    r = vil("simulate", missing, "--scenario", scn, *out, "--video", tmp_path / "run.avi")
    assert error_line(r, "--video") == "format '.avi' not supported (use .mp4, .gif or a folder)"
    assert r.code == 2
    r = vil("simulate", missing, "--scenario", scn, *out, "--video", tmp_path / "run.mp4",
            "--video-size", "321x180")  # fmt: skip
    assert error_line(r, "--video-size") == "MP4 needs an even width and height, got 321x180"
    assert r.code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scn.yaml"]


def test_a_video_suffix_in_capitals_is_a_file(sim: dict[str, Any], tmp_path: Path) -> None:
    """``--video run.GIF`` is a GIF file, as ``run.gif`` (it was taken for a folder)."""
    scn = write_scenario(tmp_path / "scn.yaml", scenario("constant", duration=0.2))
    gif = tmp_path / "run.GIF"
    r = vil("simulate", sim["model"], "--scenario", scn, "-o", tmp_path / "run.yaml",
            "--video", gif, "--video-size", "64x48", "--video-fps", "10")  # fmt: skip
    if r.code != 0 and "OpenGL" in r.err:  # pragma: no cover - no Mesa EGL/OSMesa here
        pytest.skip(f"no offscreen OpenGL here: {r.err}")
    ok(r)
    assert gif.is_file() and gif.read_bytes()[:6] == b"GIF89a"


# =========================================================================== divergence
def test_negative_stiffness_is_refused_before_running(sim: dict[str, Any], tmp_path: Path) -> None:
    """K = diag(-5000) would push the tool away from the reference (and get no damping):
    the scenario is refused, naming it, before anything runs."""
    doc = scenario("constant")
    doc["stiffness"] = {"mode": "constant", "diagonal": [-5000.0, -5000.0, -5000.0]}
    scn = write_scenario(tmp_path / "neg.yaml", doc)
    r = vil("simulate", sim["model"], "--scenario", scn, "-o", tmp_path / "run.yaml")
    assert r.code == 1
    assert error_line(r, scn).startswith("stiffness: must be positive definite")
    assert_nothing_written(tmp_path, "run")


def test_a_diverging_run_exits_with_code_3(
    sim: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 1e12 N impulse makes the arm blow up: the run must stop, keep the partial run with
    status 'diverged', and exit with code 3 and a one-line error; its figures show the
    finite part (and MuJoCo's log never lands in the current folder)."""
    monkeypatch.chdir(tmp_path)
    doc = scenario("constant")
    doc["disturbances"][0]["force"] = [1e12, 0.0, 0.0]
    scn = write_scenario(tmp_path / "boom.yaml", doc)
    out = tmp_path / "run.yaml"
    plots = tmp_path / "plots"
    r = vil("simulate", sim["model"], "--scenario", scn, "-o", out, "--plots", plots)
    assert r.code == DivergedError.exit_code == 3
    msg = error_line(r, out)
    assert msg.startswith("the run diverged (") and msg.endswith("the partial run was written")
    a, m = run_arrays(out)
    s = m["summary"]
    assert s["status"] == "diverged" and s["diverged_reason"]
    assert 0 < s["steps"] < s["steps_planned"] == N
    assert len(a["t"]) == s["steps"] and a["K"].shape == (s["steps"], 3, 3)
    assert sorted(p.name for p in plots.iterdir()) == [
        "run-error.png", "run-path3d.png", "run-stiffness.png"
    ]  # fmt: skip
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # MuJoCo's log went to the summary
    assert not s["reached_and_held"]
