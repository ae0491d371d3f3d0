"""Inverse kinematics of the tool centre point: bounded damped least squares from many seeds.

The task is one 6-D pose target (position + orientation) on one 7-DOF chain, solved once
per run to place the arm at the start. Each seed is refined by damped least squares whose
step is a small QP with bounds: with e = [p* - p; log(R* R^T)] (6,) and J the site
Jacobian (6, 7),

    dq = argmin |J dq - e|^2 + lambda^2 |dq|^2
         s.t.   max(q_lower - q, -max_step) <= dq <= min(q_upper - q, max_step)

so every iterate respects the joint ranges and a joint at its limit hands its share of
the motion to the others (clamping an unconstrained step instead stalls the solver at the
limit). When the unconstrained step already lies in the box it is the QP's solution;
otherwise the QP (Hessian J^T J + lambda^2 I, 7 variables, bounds only) is solved exactly
by DAQP, a dual active-set QP solver for small dense problems (``daqp`` on PyPI, C, no
dependencies of its own). Why DAQP: the problem is tiny, dense and bound-constrained, so an
exact active-set method is the natural fit, and DAQP's is fast (about 0.1 ms a call here,
against 3-5 ms for scipy's bounded-variable least squares and 2.5 ms for OSQP with
updates, whose ADMM also returns solutions only to a tolerance); mink would bring its own
task framework (and a QP solver) for what is one pose target. Without ``daqp`` installed the
same QP is solved by ``scipy.optimize.lsq_linear`` (method ``bvls``, also exact, slower).

Seeds (``vilcli.sim.arm.initial_guesses``): the caller's posture if given, the rest
posture turned toward the target, a structured set over both sides of the base, elbow up
and down and both wrist pitches, and a fixed quasi-random set over the joint box. Each
seed runs until it converges (position error < ``tol_pos``, orientation error <
``tol_rot``), stalls, or uses its iteration budget.

A 7-DOF arm reaches a pose along a one-dimensional self-motion manifold, so where a seed's
iterations land on it depends on their path, and rounding (another CPU, another BLAS
kernel) moves it. Each converged seed is therefore polished to a well-defined point: the
minimum on the manifold of the posture cost c(q) = sum_i ((q_i - c_i) / h_i)^2 (c_i, h_i
the centre and half-width of joint i's range), by a secant Newton iteration along the
manifold (``_polish``) until the step is below 1e-11 rad: an isolated local optimum, a
smooth function of the target, far from the joint limits. The kept solution is the best
by, in order: converged; no contact in the model (self-collision or floor) at that
posture; the smallest residual (unconverged seeds only); polished (a seed whose polish did
not settle, e.g. with its optimum on a joint limit, keeps its own, path-dependent solution
and comes after the polished ones); the smallest posture cost; the seed's index (a
deterministic tie-break). A caller's posture (``q_init``) that converges without contact
is kept as it is (unpolished).

A target is "not reachable" only when no seed converges; the message then gives the
closest the tool got (position and orientation residual of the best seed) and whether
the wrist centre lies beyond the arm's reach from the shoulder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vilcli.errors import InputError
from vilcli.sim.arm import (
    DH_D,
    TOOL_DOWN_QUAT,
    Arm,
    initial_guesses,
    quat_to_matrix,
    rotation_error,
)

#: Distance of the shoulder (joint 2) above the base [m].
SHOULDER_Z = DH_D[0]
#: Longest distance from the shoulder to the wrist centre: upper arm + forearm [m].
WRIST_REACH = DH_D[2] + DH_D[4]
#: The posture polish stops when its step is below this [rad] (module docstring).
POLISH_TOL = 1e-11


@dataclass(frozen=True)
class IKResult:
    """A solved pose.

    Attributes:
        q: joint angles, shape (7,) [rad].
        position_error: |p* - p| at q [m].
        rotation_error: rotation angle between target and reached orientation [rad].
        iterations: iterations of the kept seed.
        limit_margin: distance of each joint to its nearer limit, shape (7,) [rad].
        seed: index of the kept seed (0 = ``q_init`` when given, else the rest posture).
        seeds_tried: number of seeds refined.
        seeds_converged: how many of them converged.
        in_contact: the model has a contact at q (self-collision or the floor).
    """

    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    limit_margin: np.ndarray
    seed: int = 0
    seeds_tried: int = 1
    seeds_converged: int = 1
    in_contact: bool = False


@dataclass(frozen=True)
class IKBudget:
    """How each seed is refined: the tuning of :func:`solve_ik` (defaults are the solver's).

    Attributes:
        max_iter: iteration budget per seed.
        tol_pos: position tolerance [m]; tol_rot: orientation tolerance [rad].
        damping: DLS damping lambda [m] (and [rad]).
        max_step: largest joint change per iteration [rad].
        stall_iter: a seed stops after this many iterations without progress.
    """

    max_iter: int = 300
    tol_pos: float = 1e-9
    tol_rot: float = 1e-8
    damping: float = 0.02
    max_step: float = 0.2
    stall_iter: int = 10

    @property
    def ok_pos(self) -> float:
        """The position error [m] at which a seed counts as converged."""
        return max(self.tol_pos, 1e-7)

    @property
    def ok_rot(self) -> float:
        """The orientation error [rad] at which a seed counts as converged."""
        return max(self.tol_rot, 1e-6)


@dataclass(frozen=True)
class _Trial:
    q: np.ndarray
    pos_err: float
    rot_err: float
    iterations: int
    converged: bool
    in_contact: bool
    margin: float
    index: int
    cost: float
    polished: bool

    def key(self) -> tuple[bool, bool, float, bool, float, int]:
        residual = 0.0 if self.converged else self.pos_err + self.rot_err * 0.1
        # posture costs 1e-9 apart are one optimum reached twice: the seed index decides
        cost = round(self.cost, 9) if self.converged else 0.0
        return (not self.converged, self.in_contact, residual, not self.polished, cost, self.index)


def box_qp_step(
    jac: np.ndarray, err: np.ndarray, damping: float, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """argmin |jac dq - err|^2 + damping^2 |dq|^2 subject to lo <= dq <= hi, shape (n,).

    Args:
        jac: (m, n) Jacobian; err: (m,) task error; damping: lambda; lo, hi: (n,) bounds
            with lo <= 0 <= hi.

    DAQP when installed, else scipy's bounded-variable least squares (same solution).
    """
    n = jac.shape[1]
    try:
        import daqp
    except ImportError:  # pragma: no cover - depends on the environment
        daqp = None
    if daqp is not None:
        from ctypes import c_int

        hess = jac.T @ jac + damping * damping * np.eye(n)
        x, _, flag, _ = daqp.solve(
            hess, -(jac.T @ err), np.zeros((0, n)), hi.copy(), lo.copy(), np.zeros(n, dtype=c_int)
        )
        if flag >= 1:
            return np.clip(np.asarray(x, dtype=float), lo, hi)
    from scipy.optimize import lsq_linear

    a_aug = np.vstack([jac, damping * np.eye(n)])
    b_aug = np.concatenate([err, np.zeros(n)])
    x = lsq_linear(a_aug, b_aug, bounds=(lo, hi), method="bvls").x
    return np.clip(np.asarray(x, dtype=float), lo, hi)  # BVLS may leave a bound by rounding


def _refine(
    arm: Arm,
    d: Any,
    p_star: np.ndarray,
    r_star: np.ndarray,
    q0: np.ndarray,
    budget: IKBudget,
) -> tuple[np.ndarray, float, float, int]:
    """One seed: bounded DLS iterations (module docstring). Returns q, errors, iterations."""
    import mujoco

    max_iter, tol_pos, tol_rot = budget.max_iter, budget.tol_pos, budget.tol_rot
    damping, max_step, stall_iter = budget.damping, budget.max_step, budget.stall_iter
    model, site = arm.model, arm.site_id
    nv = model.nv
    lo_q, hi_q = arm.q_lower, arm.q_upper
    q = np.clip(np.asarray(q0, dtype=float), lo_q, hi_q)
    jac = np.zeros((6, nv))
    err = np.zeros(6)
    lam2 = damping * damping
    eye = np.eye(nv)
    best = math.inf
    since_best = 0
    it = 0
    pos_err = rot_err = math.inf
    kinematics, com_pos, jac_site = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
    solve, sqrt = np.linalg.solve, math.sqrt
    xpos, xmat = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)  # (views of d)
    qpos, jacp, jacr = d.qpos, jac[:3], jac[3:]
    for it in range(max_iter + 1):
        qpos[:] = q
        kinematics(model, d)
        com_pos(model, d)
        err[:3] = p_star - xpos
        err[3:] = rotation_error(r_star, xmat)
        e_pos, e_rot = err[:3], err[3:]
        pos_err = sqrt(float(e_pos.dot(e_pos)))  # (= np.linalg.norm, bit for bit)
        rot_err = sqrt(float(e_rot.dot(e_rot)))
        if (pos_err < tol_pos and rot_err < tol_rot) or it == max_iter:
            break
        total = pos_err + rot_err
        if total < best * (1.0 - 1e-9):
            best, since_best = total, 0
        else:
            since_best += 1
            if since_best >= stall_iter:
                break
        jac_site(model, d, jacp, jacr, site)
        jt = jac.T
        dq = solve(jt @ jac + lam2 * eye, jt @ err)
        peak = float(np.abs(dq).max())
        if peak > max_step:
            dq *= max_step / peak
        lo = np.maximum(lo_q - q, -max_step)
        hi = np.minimum(hi_q - q, max_step)
        if (dq < lo).any() or (dq > hi).any():
            # q is inside the box, so dq = 0 is feasible
            dq = box_qp_step(jac, err, damping, np.minimum(lo, 0.0), np.maximum(hi, 0.0))
        q = np.minimum(np.maximum(q + dq, lo_q), hi_q)  # (np.clip, without its overhead)
    return q, pos_err, rot_err, it


def posture_cost(arm: Arm, q: np.ndarray) -> float:
    """c(q) = sum_i ((q_i - c_i) / h_i)^2 with c_i, h_i joint i's range centre and half-width."""
    centre, half = 0.5 * (arm.q_upper + arm.q_lower), 0.5 * (arm.q_upper - arm.q_lower)
    return float(np.sum(((q - centre) / half) ** 2))


def _polish(
    arm: Arm,
    d: Any,
    p_star: np.ndarray,
    r_star: np.ndarray,
    q0: np.ndarray,
    max_iter: int = 60,
    max_step: float = 0.1,
) -> np.ndarray | None:
    """The posture-cost minimum on the self-motion manifold near q0 (module docstring).

    The pose leaves one degree of freedom (7 joints, 6 task coordinates): the manifold's
    tangent n (the null vector of the Jacobian J). Each iteration corrects the pose error
    with the minimum-norm step J^+ e and moves along n by a Newton step on the cost's
    derivative g = n . grad c, its curvature from the secant of g between iterations (the
    first step uses n^T W n): superlinear convergence, without second derivatives of the
    kinematics. Steps are at most ``max_step`` rad and stay inside the joint ranges. It
    stops when the step is below :data:`POLISH_TOL`; returns None when it does not settle
    within ``max_iter`` (for instance when the optimum lies on a joint limit).
    """
    import mujoco

    model, site = arm.model, arm.site_id
    centre, half = 0.5 * (arm.q_upper + arm.q_lower), 0.5 * (arm.q_upper - arm.q_lower)
    w = 2.0 / (half * half)  # the Hessian of c, diagonal: grad c = w (q - centre)
    jac = np.zeros((6, model.nv))
    err = np.zeros(6)
    q = np.array(q0, dtype=float)
    n_prev: np.ndarray | None = None
    g_prev = s_prev = 0.0
    xpos, xmat = d.site_xpos[site], d.site_xmat[site].reshape(3, 3)  # (views of d)
    kinematics, com_pos, jac_site = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
    svd, solve = np.linalg.svd, np.linalg.solve
    for _ in range(max_iter):
        d.qpos[:] = q
        kinematics(model, d)
        com_pos(model, d)
        err[:3] = p_star - xpos
        err[3:] = rotation_error(r_star, xmat)
        jac_site(model, d, jac[:3], jac[3:], site)
        _, sv, vt = svd(jac)
        if sv[-1] < 1e-6:  # near a singularity the manifold is not a smooth curve here
            return None
        n = vt[-1] if n_prev is None or vt[-1] @ n_prev >= 0.0 else -vt[-1]
        g = float(n @ (w * (q - centre)))
        curv = float(n @ (w * n))
        if n_prev is not None and abs(s_prev) > 0.0:
            secant = (g - g_prev) / s_prev
            curv = secant if secant > 1e-3 * curv else curv
        step = -g / curv
        dq = jac.T @ solve(jac @ jac.T, err) + step * n
        peak = float(np.abs(dq).max())
        if peak < POLISH_TOL:
            return q
        scale = min(1.0, max_step / peak)
        moving = dq != 0.0  # stay inside the joint box
        room = np.where(dq > 0, arm.q_upper - q, arm.q_lower - q)[moving] / dq[moving]
        scale = min(scale, 0.9 * float(room.min()))
        q = q + scale * dq
        n_prev, g_prev, s_prev = n, g, scale * step
    return None


def _pose_error(
    arm: Arm, d: Any, p_star: np.ndarray, r_star: np.ndarray, q: np.ndarray
) -> tuple[float, float]:
    """(|p* - p| [m], rotation angle to the target [rad]) at q."""
    import mujoco

    d.qpos[:] = q
    mujoco.mj_kinematics(arm.model, d)
    pos = float(np.linalg.norm(p_star - d.site_xpos[arm.site_id]))
    rot = rotation_error(r_star, d.site_xmat[arm.site_id].reshape(3, 3))
    return pos, float(np.linalg.norm(rot))


def _in_contact(arm: Arm, d: Any, q: np.ndarray) -> bool:
    import mujoco

    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_fwdPosition(arm.model, d)
    return bool(d.ncon > 0)


def _seeds(arm: Arm, p_star: np.ndarray, q_init: np.ndarray | None) -> list[np.ndarray]:
    """The initial postures (7,) [rad] to refine: ``q_init`` first when given, then the
    fixed seeds of :func:`vilcli.sim.arm.initial_guesses`.

    Raises:
        InputError: ``q_init`` is not nq finite numbers.
    """
    nq = arm.model.nq
    seeds = initial_guesses(p_star, arm.q_lower, arm.q_upper)
    if q_init is not None:
        q0 = np.asarray(q_init, dtype=float).reshape(-1)
        if q0.shape != (nq,) or not np.all(np.isfinite(q0)):
            raise InputError(f"initial joint angles must be {nq} finite numbers [rad]")
        seeds = [q0, *seeds]
    return seeds


def _seed_trial(
    arm: Arm,
    d: Any,
    p_star: np.ndarray,
    r_star: np.ndarray,
    seed: np.ndarray,
    index: int,
    keep_as_given: bool,
    budget: IKBudget,
) -> _Trial:
    """Refine one seed, polish it when it converged (unless it is the caller's posture,
    ``keep_as_given``) and rate the result."""
    q, pos_err, rot_err, its = _refine(arm, d, p_star, r_star, seed, budget)
    converged = pos_err <= budget.ok_pos and rot_err <= budget.ok_rot
    polished = None
    if converged and not keep_as_given:
        polished = _polish(arm, d, p_star, r_star, q)
        if polished is not None:
            q = polished
            pos_err, rot_err = _pose_error(arm, d, p_star, r_star, q)
            converged = pos_err <= budget.ok_pos and rot_err <= budget.ok_rot
    return _Trial(
        q=q,
        pos_err=pos_err,
        rot_err=rot_err,
        iterations=its,
        converged=converged,
        in_contact=_in_contact(arm, d, q) if converged else False,
        margin=float(np.min(arm.limit_margin(q))),
        index=index,
        cost=posture_cost(arm, q),
        polished=polished is not None or keep_as_given,
    )


def _unreachable(
    what: str, p_star: np.ndarray, quat: np.ndarray | None, best: _Trial, n_trials: int
) -> InputError:
    """The error for a pose no seed reached: the best seed's residuals (m, rad), and the
    wrist centre's distance from the shoulder [m] when it is beyond the arm's reach."""
    where = ", ".join(f"{v:.3f}" for v in p_star)
    wrist = p_star + quat_to_matrix(
        np.asarray(TOOL_DOWN_QUAT if quat is None else quat, dtype=float)
    )[:, 2] * (-DH_D[6])
    reach = float(np.linalg.norm(wrist - np.array([0.0, 0.0, SHOULDER_Z])))
    beyond = (
        f"; the wrist centre would be {reach:.3f} m from the shoulder, the arm reaches "
        f"{WRIST_REACH:.3f} m"
        if reach > WRIST_REACH
        else ""
    )
    return InputError(
        f"{what} [{where}] m is not reachable within the joint limits: the closest the "
        f"tool gets is {best.pos_err:.3g} m away (orientation off by {best.rot_err:.3g} "
        f"rad) from {n_trials} initial postures{beyond}"
    )


def solve_ik(
    arm: Arm,
    position: np.ndarray,
    quat: np.ndarray | None = None,
    *,
    q_init: np.ndarray | None = None,
    what: str = "target position",
    budget: IKBudget = IKBudget(),
    data: Any | None = None,
) -> IKResult:
    """Joint angles that put the tool centre point at a pose (module docstring).

    Args:
        arm: the arm.
        position: target position of the site ``ee``, shape (3,) [m], base frame.
        quat: target orientation, unit quaternion (w, x, y, z); None: tool pointing down.
        q_init: the caller's posture, shape (7,) [rad]: tried first, and kept if it
            converges without contact; None: only the fixed seeds.
        what: how to name the target in an error ("start position", ...).
        budget: iterations, tolerances, damping and step size of each seed
            (:class:`IKBudget`).
        data: scratch ``MjData`` (its state is overwritten); a new one if None.

    Returns:
        the kept solution and its residuals.

    Raises:
        InputError: no seed reaches the pose within the joint ranges ("start position
            [...] m is not reachable within the joint limits: the closest the tool gets
            is X m away (...) from N initial postures").
    """
    import mujoco

    d = mujoco.MjData(arm.model) if data is None else data
    p_star = np.asarray(position, dtype=float).reshape(3)
    if not np.all(np.isfinite(p_star)):
        raise InputError(f"{what} {p_star.tolist()} is not finite")
    r_star = quat_to_matrix(np.asarray(TOOL_DOWN_QUAT if quat is None else quat, dtype=float))
    seeds = _seeds(arm, p_star, q_init)
    trials: list[_Trial] = []
    for index, seed in enumerate(seeds):
        keep_as_given = q_init is not None and index == 0
        trial = _seed_trial(arm, d, p_star, r_star, seed, index, keep_as_given, budget)
        trials.append(trial)
        if keep_as_given and trial.converged and not trial.in_contact:
            break
    best = min(trials, key=_Trial.key)
    if not best.converged:
        raise _unreachable(what, p_star, quat, best, len(trials))
    return IKResult(
        q=best.q,
        position_error=best.pos_err,
        rotation_error=best.rot_err,
        iterations=best.iterations,
        limit_margin=arm.limit_margin(best.q),
        seed=best.index,
        seeds_tried=len(trials),
        seeds_converged=sum(t.converged for t in trials),
        in_contact=best.in_contact,
    )
