"""Preprocessing: raw demonstrations in, training data (positions and velocities) out.

Steps, each optional and recorded in the manifest's ``params``, in this order:

1. drop exact duplicate timestamps (kept: the first sample of each); time that does not
   increase after that is an error naming the demonstration and the sample;
2. trim leading and trailing samples slower than ``trim_speed``. The speed is measured
   on smoothed positions: a Savitzky-Golay derivative (polynomial order 1) over
   ``trim_window`` seconds (default 0.2 s), computed on a uniform grid at the median
   sampling interval and read back at the samples (see :func:`smoothed_speed`). On raw
   positions, noise of sigma per axis at a step dt gives a central-difference speed of
   about 1.6 sigma sqrt(2) / (2 dt) (0.03 m/s for 0.3 mm at 100 Hz), so rests never look
   slower than a few cm/s; the windowed least-squares slope has a noise of
   sigma sqrt(12 / (n W^2)) per axis for n samples over W seconds (1.1 mm/s for 0.3 mm,
   100 Hz, 0.2 s), so a threshold of a few mm/s separates rest from motion. The motion
   runs from the first to the last stretch of samples that stay at or above the threshold
   for at least W (briefer excursions are noise; without such a stretch, from the first
   to the last fast sample). The window blurs the onset by at most W/2, and one sample
   before the first (after the last) fast sample is kept. The counts trimmed at each end
   are recorded per demonstration, and a requested trim that removes nothing is a warning;
3. resample each demonstration to a uniform ``dt`` or to ``samples`` per demonstration
   (linear interpolation of positions, spherical of quaternions; end points kept);
4. smooth positions with a Savitzky-Golay filter;
5. differentiate: Savitzky-Golay derivative or central differences; the last velocity
   of each demonstration is set to zero (the demonstration ends at the target);
6. report the attractor (mean of the end points) and warn when the end points spread
   more than ``max_end_spread``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vilcli.config import check_number
from vilcli.data.demoset import DemoSet
from vilcli.data.quaternion import mul as quat_mul
from vilcli.data.savgol import savgol
from vilcli.data.selection import parse_index_spec, select_demos
from vilcli.errors import ConfigError, InputError

DIFF_METHODS = ("auto", "none", "central", "savgol")
#: Most samples one demonstration may be resampled to (``samples``, or its duration / ``dt``).
MAX_SAMPLES_PER_DEMO = 1_000_000
#: Most samples a resampled demoset may hold in all (about 0.3 GB of positions and velocities).
MAX_SAMPLES_TOTAL = 10_000_000
#: Highest Savitzky-Golay polynomial order (higher ones are ill-conditioned).
MAX_SAVGOL_ORDER = 10


@dataclass(frozen=True)
class PreprocessConfig:
    """Parameters of ``vil preprocess``.

    Attributes:
        demos_index: the demonstrations kept, 0-based (``"all"``, ``"0-3"``, ``"0,2,5-6"``);
            applied first.
        every: keep every N-th sample of each (the first kept), before any other step.
        dedup: drop exact duplicate timestamps.
        trim_speed: trim leading/trailing samples slower than this [units/s]; None = off.
        trim_window: time window of the smoothed speed used for trimming [s].
        dt: resample to this uniform step [s]; None = off. Exclusive with ``samples``.
        samples: resample to this many samples per demonstration; None = off.
        smooth_window: Savitzky-Golay window for smoothing positions [samples, odd];
            None = no smoothing.
        smooth_order: polynomial order of the Savitzky-Golay filters.
        differentiate: ``auto`` (keep the input's velocities, else central), ``none``,
            ``central`` or ``savgol``.
        diff_window: Savitzky-Golay derivative window [samples, odd].
        max_end_spread: warn when an end point is further than this from the attractor
            [units]; None = never warn.
    """

    demos_index: str = "all"
    every: int = 1
    dedup: bool = True
    trim_speed: float | None = None
    trim_window: float = 0.2
    dt: float | None = None
    samples: int | None = None
    smooth_window: int | None = None
    smooth_order: int = 3
    differentiate: str = "auto"
    diff_window: int = 9
    max_end_spread: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.demos_index, str):
            raise ConfigError(
                f"demos_index must be a string such as 'all' or '0-3', not {self.demos_index!r}",
                field="demos_index",
            )
        try:
            parse_index_spec(self.demos_index)
        except ConfigError as exc:
            raise ConfigError(f"demos_index {exc.message}", field="demos_index") from None
        check_number("every", self.every, 1, MAX_SAMPLES_PER_DEMO, integer=True)
        if self.dt is not None and self.samples is not None:
            raise ConfigError("give either dt or samples for resampling, not both")
        if self.dt is not None:
            check_number("dt", self.dt, 0.0, lo_open=True, unit="s")
        if self.samples is not None:
            check_number("samples", self.samples, 2, MAX_SAMPLES_PER_DEMO, integer=True)
        if self.differentiate not in DIFF_METHODS:
            raise ConfigError(
                f"differentiate must be one of {', '.join(DIFF_METHODS)}, "
                f"not {self.differentiate!r}",
                field="differentiate",
            )
        check_number("smooth_order", self.smooth_order, 1, MAX_SAVGOL_ORDER, integer=True)
        self._check_windows()
        if self.trim_speed is not None:
            check_number("trim_speed", self.trim_speed, 0.0)
        check_number("trim_window", self.trim_window, 0.0, lo_open=True, unit="s")
        if self.max_end_spread is not None:
            check_number("max_end_spread", self.max_end_spread, 0.0)

    def _check_windows(self) -> None:
        for name in ("smooth_window", "diff_window"):
            w = getattr(self, name)
            if w is None:
                continue
            check_number(name, w, 3, integer=True)
            if w % 2 == 0:
                raise ConfigError(f"{name} must be an odd number >= 3, not {w}", field=name)
        uses_diff = self.differentiate == "savgol"
        for name, w in (("smooth_window", self.smooth_window), ("diff_window", self.diff_window)):
            if w is not None and (name == "smooth_window" or uses_diff) and self.smooth_order >= w:
                raise ConfigError(
                    f"smooth_order {self.smooth_order} must be below {name} {w} (a "
                    "Savitzky-Golay polynomial needs more points than its order)",
                    field="smooth_order",
                )


@dataclass(frozen=True)
class PreprocessResult:
    """The processed demoset, figures for the summary and warnings for the user."""

    demos: DemoSet
    summary: dict[str, object]
    warnings: tuple[str, ...] = field(default=())
    differentiate: str = "none"


def _central(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Second-order central differences on a possibly non-uniform grid, (M, d)."""
    if len(t) < 3:
        return np.repeat(((x[-1] - x[0]) / (t[-1] - t[0]))[None, :], len(t), axis=0)
    return np.gradient(x, t, axis=0, edge_order=2)


def _uniform_step(t: np.ndarray, name: str) -> float:
    steps = np.diff(t)
    h = float(np.mean(steps))
    if np.max(np.abs(steps - h)) > 1e-6 * max(h, 1e-12) + 1e-12:
        raise InputError(
            f"demonstration {name}: Savitzky-Golay needs uniformly sampled time; "
            "resample first with --dt or --samples, or use --differentiate central"
        )
    return h


def _savgol(
    x: np.ndarray, window: int, order: int, deriv: int, delta: float, field: str, name: str
) -> np.ndarray:
    """The Savitzky-Golay filter as asked (never a smaller window or another method)."""
    n = len(x)
    if window > n:
        raise ConfigError(
            f"{field} {window} is longer than demonstration {name} ({n} samples); choose "
            "a window of at most that many samples, or resample with more samples",
            field=field,
        )
    return savgol(x, window, order, deriv=deriv, delta=delta)


def _resample(
    t: np.ndarray, x: np.ndarray, q: np.ndarray | None, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    t_new = np.linspace(t[0], t[-1], n)
    x_new = np.column_stack([np.interp(t_new, t, x[:, j]) for j in range(x.shape[1])])
    q_new = None if q is None else slerp(t, q, t_new)
    return t_new, x_new, q_new


def _check_quats(q: np.ndarray | None, n: int, name: str) -> None:
    """Orientations that can be interpolated: finite, none of zero length."""
    if q is None:
        return
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~(norms > 1e-12) | ~np.isfinite(norms))
    if bad.size:
        raise InputError(
            f"demonstration {n} ({name}): the orientation of sample {int(bad[0])} is "
            f"{q[bad[0]].tolist()} (x y z w), not a rotation ({bad.size} such samples); "
            "fix the recording or drop the orientation columns"
        )


def slerp(t: np.ndarray, q: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of orientations, (n, 4) quaternions x y z w.

    Between samples i and i + 1 the orientation turns at a constant rate about the fixed
    axis of the shortest rotation from q_i to q_{i+1}: ``q_i exp(u log(conj(q_i) q_{i+1}))``,
    u the fraction of the interval; a time equal to a sample's (but the first) is the end of
    the interval before it. The same rotations as ``scipy.spatial.transform.Slerp`` (and the
    same signs; within rounding), without importing scipy.spatial (0.3-0.7 s).

    Args:
        t: (m,) increasing sample times [s], m >= 2.
        q: (m, 4) quaternions x y z w at those times (normalised here; none of zero length).
        t_new: (n,) times within [t[0], t[-1]] [s].

    Raises:
        ValueError: a quaternion of zero length, or a time outside [t[0], t[-1]].
    """
    norms = np.linalg.norm(q, axis=1, keepdims=True)
    if not np.all(norms > 0.0):
        raise ValueError("zero-length quaternions cannot be interpolated")
    if t_new.size and (np.min(t_new) < t[0] or np.max(t_new) > t[-1]):
        raise ValueError("slerp interpolates within the sample times only")
    qn = (q / norms)[:, [3, 0, 1, 2]]  # w x y z
    i = np.clip(np.searchsorted(t, t_new) - 1, 0, len(t) - 2)
    u = ((t_new - t[i]) / (t[i + 1] - t[i]))[:, None]
    rel = quat_mul(qn[i] * np.array([1.0, -1.0, -1.0, -1.0]), qn[i + 1])  # conj(q_i) q_{i+1}
    rel *= np.where(rel[:, :1] < 0.0, -1.0, 1.0)  # the shorter way round
    vnorm = np.linalg.norm(rel[:, 1:], axis=1, keepdims=True)
    half = np.arctan2(vnorm, rel[:, :1])  # half the angle of the relative rotation
    tiny = vnorm < 1e-12
    scale = np.where(tiny, u, np.sin(u * half) / np.where(tiny, 1.0, vnorm))
    step = np.hstack([np.cos(u * half), rel[:, 1:] * scale])
    return quat_mul(qn[i], step)[:, [1, 2, 3, 0]]  # x y z w


def smoothed_speed(t: np.ndarray, x: np.ndarray, window: float) -> np.ndarray:
    """Speed on smoothed positions, shape (M,) [units/s] (module docstring, step 2).

    Args:
        t: (M,) increasing times [s]; x: (M, d) positions [units].
        window: Savitzky-Golay window [s] (at least 3 samples of the grid).
    """
    steps = np.diff(t)
    h = float(np.median(steps))
    n = len(t)
    if n < 3 or not h > 0:
        return np.linalg.norm(_central(t, x), axis=1)
    m = round((t[-1] - t[0]) / h) + 1
    grid = np.linspace(t[0], t[-1], max(m, 3))
    hg = float(grid[1] - grid[0])
    xg = np.column_stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])])
    w = max(3, round(window / hg) | 1)  # odd, >= 3
    w = min(w, len(grid) if len(grid) % 2 == 1 else len(grid) - 1)
    if w < 3:
        return np.linalg.norm(_central(t, x), axis=1)
    vg = savgol(xg, w, 1, deriv=1, delta=hg)
    speed_g = np.linalg.norm(vg, axis=1)
    return np.interp(t, grid, speed_g)


def _resample_count(t: np.ndarray, cfg: PreprocessConfig, name: str, total: int) -> int:
    """Samples of one resampled demonstration, checked against the limits before any
    allocation (``dt`` or ``samples`` is blamed)."""
    if cfg.samples is not None:
        count, field = cfg.samples, "samples"
    else:
        count_f = (t[-1] - t[0]) / float(cfg.dt) + 1  # type: ignore[arg-type]
        count, field = (max(2, round(count_f)) if count_f < 2**62 else 2**62), "dt"
        if count > MAX_SAMPLES_PER_DEMO:
            raise ConfigError(
                f"dt {cfg.dt:g} s would resample demonstration {name} ({t[-1] - t[0]:.6g} s) "
                f"to {count:.3g} samples, more than the limit {MAX_SAMPLES_PER_DEMO:.0e}",
                field="dt",
            )
    if total + count > MAX_SAMPLES_TOTAL:
        raise ConfigError(
            f"{field}: the resampled demonstrations would hold more than "
            f"{MAX_SAMPLES_TOTAL:.0e} samples in all",
            field=field,
        )
    return int(count)


def _trim(t: np.ndarray, x: np.ndarray, speed: float, window: float) -> slice:
    """Rows kept: from the first to the last sustained fast stretch (module doc)."""
    v = smoothed_speed(t, x, window)
    fast = v >= speed
    if not fast.any():
        return slice(0, 0)
    # stretches of consecutive fast samples; noise crosses the threshold only briefly
    edges = np.diff(np.concatenate([[0], fast.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # exclusive
    long = [
        (int(a), int(b)) for a, b in zip(starts, stops, strict=True) if t[b - 1] - t[a] >= window
    ]
    first, last = (long[0][0], long[-1][1] - 1) if long else (int(starts[0]), int(stops[-1]) - 1)
    return slice(max(first - 1, 0), min(last + 2, len(t)))


def _differentiate_method(demos: DemoSet, cfg: PreprocessConfig, warnings: list[str]) -> str:
    """The differentiation that runs: ``auto`` resolved, and ``none`` replaced by
    ``central`` when the recorded velocities no longer match changed positions (a
    warning when ``none`` was asked for explicitly)."""
    method = cfg.differentiate
    if method == "auto":
        method = "none" if demos.xdot is not None else "central"
    resampled = cfg.dt is not None or cfg.samples is not None
    keep_xdot = method == "none" and demos.xdot is not None
    if keep_xdot and (resampled or cfg.smooth_window or cfg.trim_speed is not None):
        # velocities no longer belong to the changed positions: recompute them
        method = "central"
        if cfg.differentiate == "none":  # asked for explicitly: say what ran instead
            warnings.append(
                "differentiate none: the recorded velocities no longer match the resampled, "
                "smoothed or trimmed positions, so central differences were used (recorded "
                "as differentiate_used in the manifest)"
            )
    return method


@dataclass(frozen=True)
class _Track:
    """One demonstration being processed.

    Attributes:
        t: (M,) time [s]; x: (M, d) positions [units];
        v: (M, d) velocities [units/s] or None; q: (M, 4) quaternions x y z w or None.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray | None
    q: np.ndarray | None

    def rows(self, keep: np.ndarray | slice) -> _Track:
        """The samples selected by ``keep`` (a mask or a slice)."""
        return _Track(
            self.t[keep],
            self.x[keep],
            None if self.v is None else self.v[keep],
            None if self.q is None else self.q[keep],
        )


def _track(demos: DemoSet, sl: slice) -> _Track:
    """A copy of the samples ``sl`` of ``demos``."""
    return _Track(
        demos.t[sl].copy(),
        demos.x[sl].copy(),
        None if demos.xdot is None else demos.xdot[sl].copy(),
        None if demos.quat is None else demos.quat[sl].copy(),
    )


def _check_time(t: np.ndarray, n: int, name: str) -> None:
    """Raise InputError unless ``t`` (M,) [s] increases strictly over at least 2 samples."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "repeats" if t[i] == t[i - 1] else "goes backwards"
        raise InputError(
            f"demonstration {n} ({name}): time {what} at sample {i} "
            f"({t[i - 1]:.9g} s then {t[i]:.9g} s)"
        )
    if len(t) < 2:
        raise InputError(f"demonstration {n} ({name}) has fewer than 2 distinct samples")


def _trim_track(
    tr: _Track, cfg: PreprocessConfig, n: int, name: str
) -> tuple[_Track, list[int], tuple[float, float]]:
    """Trim the slow ends (step 2): the kept track, the samples cut [first, last], and
    the smoothed speed at the first and last sample [units/s] when nothing was cut
    (NaN otherwise).

    Raises:
        InputError: fewer than 2 samples are left.
    """
    assert cfg.trim_speed is not None
    t, x = tr.t, tr.x
    sl2 = _trim(t, x, cfg.trim_speed, cfg.trim_window)
    if sl2.stop - sl2.start < 2:
        raise InputError(
            f"demonstration {n} ({name}) never moves faster than "
            f"trim_speed={cfg.trim_speed:g} (speed over {cfg.trim_window:g} s "
            "windows); nothing left after trimming"
        )
    cut = [int(sl2.start), int(len(t) - sl2.stop)]
    if sl2.start == 0 and sl2.stop == len(t):
        v_ends = smoothed_speed(t, x, cfg.trim_window)
        ends = (float(v_ends[0]), float(v_ends[-1]))
    else:
        ends = (math.nan, math.nan)
    return tr.rows(sl2), cut, ends


def _smooth_and_differentiate(tr: _Track, cfg: PreprocessConfig, method: str, name: str) -> _Track:
    """Steps 4 and 5: smooth the positions, then compute the velocities with ``method``
    (the last one set to zero), or keep ``tr.v`` for ``none``."""
    t, x, v = tr.t, tr.x, tr.v
    if cfg.smooth_window is not None:
        h = _uniform_step(t, name)
        x = _savgol(x, cfg.smooth_window, cfg.smooth_order, 0, h, "smooth_window", name)
    if method == "central":
        v = _central(t, x)
    elif method == "savgol":
        h = _uniform_step(t, name)
        v = _savgol(x, cfg.diff_window, cfg.smooth_order, 1, h, "diff_window", name)
    if method in ("central", "savgol"):
        assert v is not None
        v[-1] = 0.0
    return _Track(t, x, v, tr.q)


@dataclass
class _Processed:
    """Every demonstration after steps 1-5, and the counts for the summary.

    Attributes:
        tracks: the processed demonstrations (time not yet shifted to 0); names: theirs.
        dropped: duplicate stamps dropped in all.
        trimmed: per demonstration, samples cut [first, last] (empty without trimming).
        end_speeds: per demonstration, smoothed speed at the ends [units/s] (NaN if cut).
    """

    tracks: list[_Track] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    dropped: int = 0
    trimmed: list[list[int]] = field(default_factory=list)
    end_speeds: list[tuple[float, float]] = field(default_factory=list)


def _process_demos(demos: DemoSet, cfg: PreprocessConfig, method: str) -> _Processed:
    """Steps 1-5 on every demonstration, in order.

    Raises:
        InputError: time that does not increase, a demonstration trimmed to nothing.
        ConfigError: a resampling beyond the limits, a filter window too long.
    """
    done = _Processed()
    resampled = cfg.dt is not None or cfg.samples is not None
    total = 0
    for n, sl in enumerate(demos.slices()):
        name = demos.names[n] if demos.names else f"demo{n}"
        tr = _track(demos, sl)
        if cfg.dedup:
            keep = np.concatenate([[True], np.diff(tr.t) != 0])
            done.dropped += int(np.count_nonzero(~keep))
            tr = tr.rows(keep)
        _check_time(tr.t, n, name)
        if cfg.trim_speed is not None:
            tr, cut, ends = _trim_track(tr, cfg, n, name)
            done.trimmed.append(cut)
            done.end_speeds.append(ends)
        if resampled:
            _check_quats(tr.q, n, name)
            count = _resample_count(tr.t, cfg, name, total)
            total += count
            t, x, q = _resample(tr.t, tr.x, tr.q, count)
            tr = _Track(t, x, tr.v, q)
        done.tracks.append(_smooth_and_differentiate(tr, cfg, method, name))
        done.names.append(name)
    return done


def _untrimmed_warning(cfg: PreprocessConfig, done: _Processed, units: str) -> str | None:
    """The warning for demonstrations a requested trim removed nothing from, or None."""
    trimmed, end_speeds = done.trimmed, done.end_speeds
    untouched = [i for i, (a, b) in enumerate(trimmed) if a == 0 and b == 0]
    if not untouched:
        return None
    speeds = ", ".join(f"{i}: {end_speeds[i][0]:.3g} / {end_speeds[i][1]:.3g}" for i in untouched)
    return (
        f"trim_speed={cfg.trim_speed:g} {units}/s removed nothing from "
        f"{len(untouched)} of {len(trimmed)} demonstrations (speed at the first / "
        f"last sample [{units}/s], {cfg.trim_window:g} s windows: {speeds}); "
        "they start and end faster than the threshold"
    )


def _spread_warning(out: DemoSet, cfg: PreprocessConfig) -> str | None:
    """The warning for end points further than ``max_end_spread`` [units] from the
    attractor (step 6), or None."""
    spread = out.end_spread()
    if cfg.max_end_spread is not None and spread > cfg.max_end_spread:
        worst = int(np.argmax(np.linalg.norm(out.end_points() - out.attractor(), axis=1)))
        return (
            f"end points spread {spread:.4g} {out.units} from the attractor "
            f"(more than max_end_spread={cfg.max_end_spread:g}; worst: demonstration {worst})"
        )
    return None


def preprocess(demos: DemoSet, cfg: PreprocessConfig) -> PreprocessResult:
    """Apply the steps of ``cfg`` to every demonstration; see the module docstring.

    Args:
        demos: raw demonstrations (t [s], x [units], optional xdot and quat).
        cfg: the steps and their parameters.

    Returns:
        The processed set (time from 0 in each demonstration) with summary figures.

    Raises:
        InputError: time that does not increase, a demonstration trimmed to nothing.
    """
    demos = select_demos(demos, cfg.demos_index, cfg.every)
    warnings: list[str] = []
    method = _differentiate_method(demos, cfg, warnings)
    done = _process_demos(demos, cfg, method)
    vs = [tr.v for tr in done.tracks]
    qs = [tr.q for tr in done.tracks]
    has_v = all(v is not None for v in vs)
    has_q = all(q is not None for q in qs)
    out = DemoSet.from_demos(
        [tr.t - tr.t[0] for tr in done.tracks],
        [tr.x for tr in done.tracks],
        xdots=vs if has_v else None,  # type: ignore[arg-type]
        quats=qs if has_q else None,  # type: ignore[arg-type]
        units=demos.units,
        frame=demos.frame,
        names=done.names,
    )
    if cfg.trim_speed is not None and (msg := _untrimmed_warning(cfg, done, demos.units)):
        warnings.append(msg)
    if msg := _spread_warning(out, cfg):
        warnings.append(msg)
    trimmed = done.trimmed
    summary: dict[str, object] = {
        "duplicates_dropped": done.dropped,
        "samples_trimmed": trimmed if cfg.trim_speed is not None else None,
        "samples_trimmed_total": int(sum(a + b for a, b in trimmed)),
        "differentiate_used": method,
    }
    return PreprocessResult(
        demos=out, summary=summary, warnings=tuple(warnings), differentiate=method
    )
