"""``vilcli.fast.kernels``: compiled (numba) and Python runs of the same kernels agree.

The kernels have one source; what is checked here is that numba's compilation of it gives
the Python results to round-off (1e-12 relative: the DS and its reference, K(x), D(x), the
controller's torque, a short simulation), that the torque law matches an independent numpy
implementation, that the block loop and the step-by-step loop for Python stiffness
callables give the same run, and that the path and the light cache loading are chosen as
documented (``VIL_NO_JIT``, a missing numba, a fresh process).
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.support.data import MID, PAPER, REPO, random_field, random_model
from vilcli.fast import jit
from vilcli.fast import kernels as src
from vilcli.fast.ds import DSVelocity, ds_params, velocity_function
from vilcli.fast.layouts import plain

numba = pytest.importorskip("numba")
mujoco = pytest.importorskip("mujoco")

RTOL = 1e-12


def compiled() -> jit.Kernels:
    k = jit.kernels()
    assert k is not None
    return k


# --------------------------------------------------------------------------- selection
def test_path_selection(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(jit.NO_JIT_ENV, "1")
    assert jit.kernels() is None
    monkeypatch.setenv(jit.NO_JIT_ENV, "0")
    assert jit.kernels() is not None
    monkeypatch.delenv(jit.NO_JIT_ENV)
    assert jit.kernels() is compiled()


def test_without_numba_the_python_path_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_numba(name: str, *args: object, **kwargs: object) -> object:
        if name == "numba" or name.startswith("numba."):
            raise ImportError("no numba here")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_numba)
    jit._compiled.cache_clear()
    try:
        assert jit.kernels() is None
    finally:
        monkeypatch.setattr(builtins, "__import__", real_import)
        jit._compiled.cache_clear()
    assert jit.kernels() is not None


def test_a_fresh_process_loads_cached_kernels_without_the_compiler(tmp_path: Path) -> None:
    """From the cache, ``jit.load`` skips numba's compiler registries (e.g. its linalg)."""
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from tests.support.data import random_model
        from vilcli.fast.ds import velocity_function
        f = velocity_function(random_model(np.random.default_rng(0), 3, 2))
        out = f.euler(np.zeros(3), 0.01, 5)
        assert out.shape == (5, 6) and np.all(np.isfinite(out))
        print("numba.np.linalg" in sys.modules)
        """
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": str(REPO)}
    env.pop(jit.NO_JIT_ENV, None)
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True
        )
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr + runs[1].stderr
    assert runs[0].stdout.strip() == "True"  # a cold cache compiles
    assert runs[1].stdout.strip() == "False"  # a warm one only loads


# --------------------------------------------------------------------------- the DS
@pytest.mark.parametrize("d", [1, 2, 3, 4])
@pytest.mark.parametrize("k", [1, 3])
def test_ds_velocity_compiled_vs_python(d: int, k: int) -> None:
    kern = compiled()
    rng = np.random.default_rng(10 * d + k)
    model = random_model(rng, d, k)
    p = ds_params(model)
    for x in model.attractor + rng.normal(0.0, 2.0, (30, d)):
        got, want = np.empty(d), np.empty(d)
        kern.ds_velocity_at(x, plain(p), got)
        src.ds_velocity_at(x, p, want)
        np.testing.assert_allclose(got, want, rtol=0, atol=RTOL * np.abs(want).max())


@pytest.mark.parametrize("k", [1, 2, 4])
def test_euler_reference_compiled_vs_python(k: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(40 + k)
    for scale in (1.0, 0.05, 30.0):
        model = random_model(rng, 3, k, scale)
        f = velocity_function(model)
        assert isinstance(f, DSVelocity)
        x0 = model.attractor + scale * rng.normal(size=3)
        dt = 0.01 * rng.uniform(0.1, 1.0) / max(1.0, float(np.abs(model.A).max()))
        got = f.euler(x0, dt, 500)
        monkeypatch.setenv(jit.NO_JIT_ENV, "1")
        want = f.euler(x0, dt, 500)
        # the Python path is n calls of f, exactly
        xd = np.array(x0, dtype=float)
        for i in (0, 1, 2):
            np.testing.assert_array_equal(want[i, 0:3], xd)
            np.testing.assert_array_equal(want[i, 3:6], f(xd))
            xd = xd + dt * f(xd)
        monkeypatch.delenv(jit.NO_JIT_ENV)
        size = np.abs(want).max(axis=0)
        np.testing.assert_allclose(got, want, rtol=0, atol=RTOL * (size.max() + 1e-300))


# --------------------------------------------------------------------------- K(x), D(x)
@pytest.mark.parametrize("params", [PAPER, MID], ids=["paper", "midpoint"])
@pytest.mark.parametrize("k", [1, 2, 4])
@pytest.mark.parametrize("d", [2, 3])
def test_stiffness_compiled_vs_python(params: object, k: int, d: int) -> None:
    kern = compiled()
    for seed in range(4):
        field = random_field(1000 * k + seed, d, k, params)  # type: ignore[arg-type]
        rng = np.random.default_rng(seed)
        scale = float(np.sqrt(np.abs(field.cov_x).max()))
        near = field.mu_x[rng.integers(0, k, 40)] + rng.normal(0.0, scale, (40, d))
        far = 1e3 * scale * rng.normal(0.0, 1.0, (5, d))
        pts = field.attractor + np.vstack([near, far])
        fp = field.vector()
        s_max = field.params.s_max
        for x in pts:
            kc, dc = np.empty((d, d)), np.empty((d, d))
            kp, dp = np.empty((d, d)), np.empty((d, d))
            kern.field_kd_at(x, fp, kc, dc)
            src.field_kd_at(x, fp, kp, dp)
            np.testing.assert_allclose(kc, kp, rtol=0, atol=RTOL * s_max)
            np.testing.assert_allclose(dc, dp, rtol=0, atol=RTOL * 2.0 * np.sqrt(s_max))
            assert np.array_equal(kc, kc.T) and np.array_equal(dc, dc.T)
        # the many-point kernel is the one-point kernel, point by point
        k_many, d_many = field.kd(pts)
        for i, x in enumerate(pts):
            k1, d1 = field.at(x)
            np.testing.assert_array_equal(k_many[i], k1)
            np.testing.assert_array_equal(d_many[i], d1)


def test_kd_shares_large_batches_between_threads() -> None:
    """Above KD_MIN_BLOCK points the blocks run in threads; the result is the same."""
    from vilcli.impedance.field import KD_MIN_BLOCK

    field = random_field(7, 3, 3, MID)
    rng = np.random.default_rng(1)
    pts = field.attractor + rng.normal(0.0, 0.2, (2 * KD_MIN_BLOCK + 17, 3))
    k_all, d_all = field.kd(pts)
    idx = rng.integers(0, len(pts), 50)
    k_few, d_few = field.kd(pts[idx])
    np.testing.assert_array_equal(k_all[idx], k_few)
    np.testing.assert_array_equal(d_all[idx], d_few)


# --------------------------------------------------------------------------- controller
START = (-0.56, -0.42, 0.22)


def _controller(stiffness: object, evaluate_at: str) -> tuple[object, object, object]:
    from vilcli.sim.arm import load_arm
    from vilcli.sim.controller import SENSOR_QUAT, CartesianImpedanceController, ImpedanceGains
    from vilcli.sim.ik import solve_ik

    arm = load_arm()
    m = arm.model
    d = mujoco.MjData(m)
    q_rest = solve_ik(arm, np.array(START)).q
    d.qpos[:] = q_rest
    mujoco.mj_forward(m, d)
    quat_d = d.sensordata[SENSOR_QUAT].copy()
    ctrl = CartesianImpedanceController(
        arm,
        d,
        stiffness,  # type: ignore[arg-type]
        ImpedanceGains(),
        q_rest=q_rest,
        quat_desired=quat_d,
        evaluate_at=evaluate_at,  # type: ignore[arg-type]
    )
    return arm, d, ctrl


def _states(arm: object, d: object, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """n random (state row, reference row) pairs near START; leaves d at the last one."""
    from vilcli.sim.controller import N_REF, state_row

    m = arm.model  # type: ignore[attr-defined]
    rng = np.random.default_rng(5)
    q0 = d.qpos.copy()  # type: ignore[attr-defined]
    out = []
    for _ in range(n):
        d.qpos[:] = q0 + rng.uniform(-0.1, 0.1, 7)  # type: ignore[attr-defined]
        d.qvel[:] = rng.uniform(-0.5, 0.5, 7)  # type: ignore[attr-defined]
        d.ctrl[:] = rng.uniform(-5.0, 5.0, 7)  # type: ignore[attr-defined]
        mujoco.mj_forward(m, d)
        ref = np.zeros(N_REF)
        ref[0:3] = d.sensordata[0:3] + rng.normal(0.0, 0.01, 3)  # type: ignore[attr-defined]
        ref[3:6] = rng.normal(0.0, 0.1, 3)
        out.append((state_row(m, d), ref))
    return out


def _torques(stiffness: object, evaluate_at: str, n: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(tau, K) of the current path at n random states near START."""
    arm, d, ctrl = _controller(stiffness, evaluate_at)
    taus, ks = np.zeros((n, 7)), np.zeros((n, 3, 3))
    m = arm.model  # type: ignore[attr-defined]
    for i, (state, ref) in enumerate(_states(arm, d, n)):
        d.qpos[:] = state[0:7]  # type: ignore[attr-defined]
        d.qvel[:] = state[7:14]  # type: ignore[attr-defined]
        d.ctrl[:] = state[14:21]  # type: ignore[attr-defined]
        mujoco.mj_forward(m, d)
        ctrl.torque(state, ref, ks[i], taus[i])  # type: ignore[attr-defined]
    return taus, ks


def _stiffness_cases() -> dict[str, object]:
    from vilcli.impedance.field import StiffnessField
    from vilcli.sim.controller import constant_stiffness
    from vilcli.sim.standins import variable_stiffness

    rng = np.random.default_rng(9)
    mu = np.array(START) + rng.normal(0.0, 0.05, (2, 3))
    cov = np.array([np.diag([4e-4, 1e-3, 2.5e-3]), np.diag([2e-3, 3e-4, 1e-3])])
    field = StiffnessField(np.array([0.4, 0.6]), mu - np.array(START), cov, np.array(START), MID)
    field = field.with_raw_range(mu[rng.integers(0, 2, 30)] + rng.normal(0.0, 0.03, (30, 3)))
    return {
        "field": field.at,
        "constant": constant_stiffness(np.array([100.0, 200.0, 300.0])),
        "python": variable_stiffness(np.array(START)),
    }


@pytest.mark.parametrize("evaluate_at", ["current", "desired"])
@pytest.mark.parametrize("case", ["field", "constant", "python"])
def test_controller_compiled_vs_python(
    case: str, evaluate_at: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    compiled()
    stiffness = _stiffness_cases()[case]
    tau_jit, k_jit = _torques(stiffness, evaluate_at)
    monkeypatch.setenv(jit.NO_JIT_ENV, "1")
    tau_py, k_py = _torques(stiffness, evaluate_at)
    # relative to the largest torque of each state
    rel = np.abs(tau_jit - tau_py).max(axis=1) / np.abs(tau_py).max(axis=1)
    assert rel.max() <= RTOL, rel.max()
    np.testing.assert_allclose(k_jit, k_py, rtol=0, atol=RTOL * np.abs(k_py).max())


def numpy_torque(ctrl: object, state: np.ndarray, ref: np.ndarray, kd: tuple) -> np.ndarray:
    """The torque law written independently with numpy linear algebra (the oracle).

    tau = J^T [K e + D edot; k_r e_o - d_r omega] + (I - J^T Lambda J M^-1) tau_0 + n,
    e_o = -2 R_d vec(q_d^-1 q), tau_0 = k_n (q_0 - q) - d_n qdot, Lambda = (J M^-1 J^T)^-1.
    """
    m, d, g = ctrl.model, ctrl.data, ctrl.gains  # type: ignore[attr-defined]
    k, damp = kd
    nv = m.nv
    jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, ctrl.arm.site_id)  # type: ignore[attr-defined]
    jac = np.vstack([jacp, jacr])
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, mass)
    sens = d.sensordata
    x, xdot, omega, quat = sens[0:3], sens[3:6], sens[6:9], sens[9:13]
    q, qdot = state[0:nv], state[nv : 2 * nv]
    quat_d = ctrl.quat_desired  # type: ignore[attr-defined]
    w, vx, vy, vz = quat_d
    conj = np.array([w, -vx, -vy, -vz])
    err = np.zeros(4)
    mujoco.mju_mulQuat(err, conj, quat)
    rot_d = np.zeros(9)
    mujoco.mju_quat2Mat(rot_d, quat_d)
    e_o = -2.0 * rot_d.reshape(3, 3) @ err[1:]
    force = k @ (ref[0:3] - x) + damp @ (ref[3:6] - xdot)
    moment = g.rot_stiffness * e_o - g.rot_damping * omega
    tau0 = g.null_stiffness * (ctrl.q_rest - q) - g.null_damping * qdot  # type: ignore[attr-defined]
    m_inv = np.linalg.inv(mass)
    lam = np.linalg.inv(jac @ m_inv @ jac.T)
    null = np.eye(nv) - jac.T @ lam @ jac @ m_inv
    return jac.T @ np.concatenate([force, moment]) + null @ tau0 + d.qfrc_bias


@pytest.mark.parametrize("case", ["field", "constant"])
def test_torque_kernel_matches_an_independent_numpy_law(case: str) -> None:
    """The compiled torque against :func:`numpy_torque` (1e-10: inverses vs Cholesky)."""
    stiffness = _stiffness_cases()[case]
    arm, d, ctrl = _controller(stiffness, "current")
    for state, ref in _states(arm, d, 10):
        d.qpos[:] = state[0:7]  # type: ignore[attr-defined]
        d.qvel[:] = state[7:14]  # type: ignore[attr-defined]
        d.ctrl[:] = state[14:21]  # type: ignore[attr-defined]
        mujoco.mj_forward(arm.model, d)  # type: ignore[attr-defined]
        tau, k_used = np.zeros(7), np.zeros((3, 3))
        ctrl.torque(state, ref, k_used, tau)  # type: ignore[attr-defined]
        kd = stiffness(d.sensordata[0:3].copy())  # type: ignore[operator,attr-defined]
        want = numpy_torque(ctrl, state, ref, kd)
        np.testing.assert_allclose(k_used, kd[0], rtol=0, atol=1e-12 * np.abs(kd[0]).max())
        assert np.abs(tau - want).max() <= 1e-10 * np.abs(want).max(), (tau, want)


# --------------------------------------------------------------------------- the loop
def _short_run(stiffness: object, duration: float = 0.3) -> object:
    from vilcli.ds.model import DSModel
    from vilcli.sim.runner import simulate
    from vilcli.sim.scenario import Disturbance, Scenario

    rng = np.random.default_rng(2)
    model = random_model(rng, 3, 2, 0.1)
    goal = np.array((-0.6, 0.18, 0.25))
    model = DSModel(
        priors=model.priors, means=model.means, covariances=model.covariances, attractor=goal
    )
    scen = Scenario(
        start=START,
        duration=duration,
        dt=0.001,
        stiffness_mode="variable",
        disturbances=(Disturbance(start=0.1, duration=0.005, force=(20.0, 0.0, 0.0)),),
        name="paths",
    )
    return simulate(velocity_function(model), stiffness, scen, goal=goal)  # type: ignore[arg-type]


def test_simulate_same_run_on_both_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    """A short variable run with an impulse: the compiled and the Python loop agree."""
    field = _stiffness_cases()["field"]
    runs = []
    for flag in ("", "1"):
        monkeypatch.setenv(jit.NO_JIT_ENV, flag)
        runs.append(_short_run(field))
    a, b = (r.arrays() for r in runs)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a["x_ref"], b["x_ref"])
    for name in ("x", "q", "qdot", "tau_cmd", "K"):
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-9 * np.abs(b[name]).max())
    assert runs[0].status == runs[1].status == "ok"  # type: ignore[attr-defined]


def test_python_callable_loop_equals_the_block_loop() -> None:
    """K(x) from a Python callable (step by step) or inside the kernel (blocks): same run."""
    field_at = _stiffness_cases()["field"]
    block = _short_run(field_at).arrays()  # type: ignore[attr-defined]
    stepped = _short_run(lambda x: field_at(x)).arrays()  # type: ignore[operator,attr-defined]
    for name in block:
        np.testing.assert_array_equal(block[name], stepped[name], err_msg=name)


def test_mj_link_reaches_the_bindings_library() -> None:
    from vilcli.sim.arm import load_arm

    arm = load_arm()
    d = mujoco.MjData(arm.model)
    link = jit.mj_link(arm.model, d, arm.site_id, compiled=True)
    assert link is not None and link.data == d._address and all(link[2:6])
    lib = jit._libmujoco()
    assert lib is not None and lib.mj_versionString().decode() == mujoco.mj_versionString()


# --------------------------------------------------------------------------- contacts
def _floor_run(duration: float) -> object:
    """The flange pushed onto the floor (tests/sim/test_collision.py): contacts from 0.63 s."""
    from vilcli.sim.runner import simulate
    from vilcli.sim.scenario import Scenario
    from vilcli.sim.standins import linear_ds

    goal = np.array([-0.5, 0.2, -0.06])
    sc = Scenario(
        start=(-0.5, 0.2, 0.12),
        duration=duration,
        stiffness_mode="constant",
        constant_stiffness=((300.0, 0, 0), (0, 300.0, 0), (0, 0, 300.0)),
    )
    return simulate(linear_ds(goal, rate=1.5), None, sc, goal=goal)


def test_the_ncon_address_is_confirmed_and_read() -> None:
    from vilcli.sim.arm import load_arm

    offset = jit.ncon_offset()
    assert offset is not None
    arm = load_arm()
    d = mujoco.MjData(arm.model)
    link = jit.mj_link(arm.model, d, arm.site_id, compiled=True)
    assert link is not None and link.ncon == d._address + offset
    d.qpos[:] = [0, 2.0, 0, 0, 0, 0, 0.0]  # a link on the floor
    mujoco.mj_forward(arm.model, d)
    assert d.ncon > 0 and ctypes.c_int.from_address(link.ncon).value == d.ncon


def test_contacts_are_the_same_when_the_kernel_cannot_see_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The kernel stops after each step with contacts; without a confirmed address of
    mjData.ncon the run goes step by step and Python reads it: the same run either way."""
    seen = _floor_run(1.5)
    monkeypatch.setattr(jit, "ncon_offset", lambda: None)
    blind = _floor_run(1.5)
    for name, arr in seen.arrays().items():  # type: ignore[attr-defined]
        np.testing.assert_array_equal(arr, blind.arrays()[name], err_msg=name)  # type: ignore[attr-defined]
    assert seen.summary == blind.summary  # type: ignore[attr-defined]
    (pair,) = seen.summary["contacts"]  # type: ignore[attr-defined]
    assert pair["bodies"] == ["floor", "link7"] and pair["steps"] > 500


def test_contacts_compiled_vs_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same contacts in the compiled loop and in the kernels run as Python."""
    runs = []
    for flag in ("", "1"):
        monkeypatch.setenv(jit.NO_JIT_ENV, flag)
        runs.append(_floor_run(0.7))
    a, b = (r.summary["contacts"] for r in runs)  # type: ignore[attr-defined]
    assert len(a) == len(b) == 1 and a[0]["steps"] == b[0]["steps"] > 20
    assert a[0]["first_s"] == b[0]["first_s"] and a[0]["bodies"] == b[0]["bodies"]
    assert a[0]["peak_force_N"] == pytest.approx(b[0]["peak_force_N"], rel=1e-6)
