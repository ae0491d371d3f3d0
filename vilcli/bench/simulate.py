"""``vil bench simulate``: the paper's 22 s run at 1 kHz, against the limits it can reach.

Every figure is printed with the limit it is measured against, from the same run, so that
the ratios mean the same on another machine:

- the control loop (the learned model and stiffness of the bundled 3-D example, the
  paper-variable scenario) per step, against a Python loop of bare ``mj_step`` and of
  ``mj_step`` + ``mj_jacSite`` + the bias-force read on the same model (target: within
  1.25x of the latter);
- a fresh-process ``vil simulate`` of that run end to end (MCAP off), against a fresh
  Python that imports numpy and mujoco and runs the same number of bare ``mj_step`` (the
  floor of any simulator process). Target: 22 s simulated in under 0.55 s (40x real time),
  the best of the repeats (wall times on a shared machine only ever get slower); the
  median and the CPU time (user + system) are printed too;
- the same with the MCAP log (``--mcap``, as ``make reproduce`` runs it), against the
  run without it.

The example's model and stiffness artifacts are made once with the ``vil`` stages (into
``OUT/artifacts``, reused by later runs); run it from a repository checkout.
"""

from __future__ import annotations

import functools
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The repository root, where examples/ and pipelines/ live (benchmarks run from a checkout,
#: from any working directory).
ROOT = Path(__file__).resolve().parents[2]
PIPELINE = Path("pipelines") / "paper-point-to-point.yaml"
SCENARIO = Path("examples") / "scenarios" / "paper-variable.yaml"

#: A fresh Python running n bare mj_step on the shipped arm (the floor of a simulator),
#: held upright by constant gravity-compensation torques (no contact, no joint limit).
_FLOOR = """
import sys, time, numpy, mujoco
from vilcli.sim.arm import load_arm
m = load_arm().model; d = mujoco.MjData(m)
mujoco.mj_forward(m, d); d.ctrl[:] = d.qfrc_bias
for _ in range(int(sys.argv[1])):
    mujoco.mj_step(m, d)
"""


def _vil() -> list[str]:
    vil = Path(sys.executable).parent / "vil"
    return (
        [str(vil)]
        if vil.exists()
        else [sys.executable, "-c", "from vilcli.cli import main; main()"]
    )


def example_artifacts(out: Path) -> tuple[Path, Path]:
    """(model.yaml, stiffness.yaml) of the bundled 3-D example, made once with ``vil``."""
    folder = out / "artifacts"
    model, stiff = folder / "model.yaml", folder / "stiffness.yaml"
    if model.exists() and stiff.exists():
        return model, stiff
    folder.mkdir(parents=True, exist_ok=True)
    pipe = str(PIPELINE)
    demos, train = folder / "demos.yaml", folder / "train.yaml"
    for args in (
        ["ingest", "-c", pipe, "-o", demos],
        ["preprocess", demos, "-c", pipe, "-o", train],
        ["fit", train, "-c", pipe, "-o", model],
        ["stiffness", model, "--demos", train, "-c", pipe, "-o", stiff],
    ):
        subprocess.run([*_vil(), *map(str, args)], check=True, cwd=ROOT, capture_output=True)
    return model, stiff


@functools.cache
def _held_start() -> tuple[Any, np.ndarray, np.ndarray]:
    """(arm at dt = 1 ms, the paper's start posture, its gravity-compensation torques)."""
    import mujoco

    from vilcli.sim.arm import load_arm
    from vilcli.sim.ik import solve_ik
    from vilcli.sim.standins import PAPER_START

    arm = load_arm()
    arm.model.opt.timestep = 0.001
    q0 = solve_ik(arm, np.array(PAPER_START)).q
    d = mujoco.MjData(arm.model)
    d.qpos[:] = q0
    mujoco.mj_forward(arm.model, d)
    return arm, q0, d.qfrc_bias.copy()  # held by these torques, the arm stays at q0


def bare_steps_us(n: int = 4000, repeat: int = 5) -> dict[str, float]:
    """Median cost per step [us] of Python loops of bare ``mj_step`` and of ``mj_step`` +
    ``mj_jacSite`` + reading ``qfrc_bias``, on the shipped arm from the paper's start,
    held there by constant gravity-compensation torques (no joint reaches its limit)."""
    import mujoco

    arm, q0, hold = _held_start()
    m = arm.model
    jacp, jacr, bias = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros(m.nv)
    step, jac_site, site = mujoco.mj_step, mujoco.mj_jacSite, arm.site_id
    bare, full = [], []
    for _ in range(repeat):
        d = mujoco.MjData(m)
        d.qpos[:] = q0
        d.ctrl[:] = hold
        t0 = time.perf_counter()
        for _ in range(n):
            step(m, d)
        bare.append((time.perf_counter() - t0) / n)
        d = mujoco.MjData(m)
        d.qpos[:] = q0
        d.ctrl[:] = hold
        t0 = time.perf_counter()
        for _ in range(n):
            step(m, d)
            jac_site(m, d, jacp, jacr, site)
            bias[:] = d.qfrc_bias
        full.append((time.perf_counter() - t0) / n)
    return {"mj_step_us": 1e6 * statistics.median(bare), "limit_us": 1e6 * statistics.median(full)}


#: The loop's target: at most this times mj_step + mj_jacSite + the bias read per step.
LOOP_TARGET = 1.25


def bench_loop(model_path: Path, stiff_path: Path, repeat: int = 5) -> dict[str, Any]:
    """The paper-variable run in this process: loop cost per step against the bare loops.

    Each repeat runs the simulation and then the two bare loops for as many steps, so
    that the three see the same load of the machine; the ratios are the medians of the
    repeats' ratios (on a shared machine they are steadier than the times).
    """
    from vilcli.artifacts.model import read_model
    from vilcli.artifacts.stiffness import read_stiffness
    from vilcli.artifacts.store import load_yaml
    from vilcli.fast.ds import velocity_function
    from vilcli.sim.runner import simulate
    from vilcli.sim.scenario import Scenario

    model, art = read_model(model_path)
    field, _ = read_stiffness(stiff_path, model, art.payload_sha256)
    scenario = Scenario.from_dict(load_yaml(ROOT / SCENARIO))
    f = velocity_function(model)
    loops, bares = [], []
    for _ in range(repeat):
        run = simulate(f, field.at, scenario, goal=model.attractor)
        loops.append(1e6 * run.wall_time_s / len(run.t))
        bares.append(bare_steps_us(n=len(run.t), repeat=1))
    med = statistics.median
    fig = {
        "loop_us": med(loops),
        "mj_step_us": med(b["mj_step_us"] for b in bares),
        "limit_us": med(b["limit_us"] for b in bares),
        "ratio_mj_step": med(x / b["mj_step_us"] for x, b in zip(loops, bares, strict=True)),
        "ratio_limit": med(x / b["limit_us"] for x, b in zip(loops, bares, strict=True)),
    }
    print(
        f"simulate loop (learned K(x), K={model.K}): {fig['loop_us']:.2f} us/step "
        f"({scenario.dt / (fig['loop_us'] * 1e-6):.0f}x real time), status {run.status}; "
        f"bare mj_step {fig['mj_step_us']:.2f} us (ratio {fig['ratio_mj_step']:.2f}); "
        f"mj_step + mj_jacSite + bias read {fig['limit_us']:.2f} us (ratio "
        f"{fig['ratio_limit']:.2f}, target <= {LOOP_TARGET}: "
        f"{_met(fig['ratio_limit'] <= LOOP_TARGET)}); medians of {repeat}"
    )
    return {"steps": len(run.t), "status": run.status, "repeat": repeat, **fig}


def _timed(cmd: list[str], repeat: int) -> dict[str, float]:
    """Wall and CPU time [s] of ``cmd`` run ``repeat`` times in fresh processes: the
    median and the best wall time, and the median CPU time (user + system of the child)."""
    import resource

    walls, cpus = [], []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
        walls.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    med = statistics.median
    return {"wall_s": med(walls), "best_wall_s": min(walls), "cpu_s": med(cpus)}


def _met(ok: bool) -> str:
    return "met" if ok else "missed"


#: Fresh-process target of the 22 s run with the MCAP log off [s wall] (40x real time).
FRESH_TARGET_S = 0.55


def bench_fresh(out: Path, model: Path, stiff: Path, repeat: int = 5) -> dict[str, Any]:
    """Fresh-process ``vil simulate`` of the 22 s run, without and with the MCAP log,
    against the fresh-process floor (python + numpy + mujoco + as many bare mj_step)."""
    run_path = out / "run-variable.yaml"
    cmd = [*_vil(), "simulate", str(model), "--stiffness", str(stiff)]
    cmd += ["--scenario", str(SCENARIO), "-o", str(run_path)]
    mcap = [*cmd, "--mcap", str(out / "run-variable.mcap"), "--start-time", "0"]
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)  # (a cold cache compiles)
    off, on = _timed(cmd, repeat), _timed(mcap, repeat)
    floor = _timed([sys.executable, "-c", _FLOOR, "22000"], repeat)
    res = {
        "wall_s": off["wall_s"],
        "best_wall_s": off["best_wall_s"],
        "cpu_s": off["cpu_s"],
        "real_time_factor": 22.0 / off["best_wall_s"],
        "floor_s": floor["best_wall_s"],
        "ratio_floor": off["best_wall_s"] / floor["best_wall_s"],
        "mcap": on,
        "ratio_mcap": on["best_wall_s"] / off["best_wall_s"],
    }
    print(
        f"vil simulate, fresh process, 22 s run, MCAP off: {off['best_wall_s']:.3f} s wall "
        f"(best of {repeat}; median {off['wall_s']:.3f} s, CPU {off['cpu_s']:.3f} s) = "
        f"{res['real_time_factor']:.1f}x real time; target < {FRESH_TARGET_S} s (40x): "
        f"{_met(off['best_wall_s'] < FRESH_TARGET_S)}; fresh python + numpy + mujoco + 22000 "
        f"bare mj_step {floor['best_wall_s']:.3f} s (ratio {res['ratio_floor']:.2f})"
    )
    print(
        f"vil simulate, fresh process, 22 s run, MCAP on (100 Hz log): {on['best_wall_s']:.3f} "
        f"s wall (best of {repeat}; median {on['wall_s']:.3f} s, CPU {on['cpu_s']:.3f} s), "
        f"ratio to MCAP off {res['ratio_mcap']:.2f} (no target of its own)"
    )
    return res


def run(options: Any) -> dict[str, Any]:
    """``vil bench simulate``: the loop and the fresh process, each against its limit."""
    out = options.out.resolve()  # the commands run in ROOT
    out.mkdir(parents=True, exist_ok=True)
    model, stiff = example_artifacts(out)
    return {"loop": bench_loop(model, stiff), "fresh": bench_fresh(out, model, stiff)}
