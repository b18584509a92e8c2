"""Fast, exact, event-driven solver of the two-anchor models (numba).

Nondimensional form used inside the kernels: phase theta = omega t, body velocity
u = v / (A omega), accelerations in units of A omega^2. Over one propulsion stroke
(theta in [0, pi], claw 1 for the first half-cycle, claw 2 for the second; the two
strokes are mirror images so every stroke is computed the same way) the no-slip
reference is u_ref = sin(theta) with acceleration cos(theta) (eq. 16), and the body is

- anchored: u = sin(theta) while alpha_minus <= cos(theta) <= alpha_plus;
- backward slip (propelling claw slides back, u < u_ref): du/dtheta = alpha_plus;
- forward glide (both claws slide forward, u > u_ref): du/dtheta = alpha_minus;

with alpha_plus = a_plus / (A omega^2) and alpha_minus = -gamma a_plus / (A omega^2).
Between events the motion is closed form (linear in theta, or sin); switching times
are roots of u0 + alpha (theta - theta0) = sin(theta), found by safeguarded Newton
iterations that converge monotonically (the residual is convex or concave on the
bracket) to machine precision. See docs/model.md for the derivation of the switching
rules.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

ANCHORED: int = 0
BACKWARD_SLIP: int = 1
FORWARD_GLIDE: int = 2
PHASE_NAMES: tuple[str, str, str] = ("anchored", "backward_slip", "forward_glide")

_PI = math.pi
_MAX_ITER = 100


@nb.njit(cache=True, inline="always")
def _line_sin_root(p: float, q: float, a: float, b: float, x: float) -> float:
    """Root of g(x) = sin(x) - p - q x in the bracket [a, b] (g(a), g(b) of opposite sign
    or zero), starting from x in [a, b].

    Halley iterations (cubic convergence; g'' = -sin x is free), safeguarded by the
    bracket: a step that leaves it is replaced by bisection, so convergence is
    guaranteed even at a tangential (double) root. Returns after the first Halley step
    below 1e-9 (its error is O(step^3), i.e. at rounding level) or once the bracket is
    narrower than 1e-15."""
    ga = math.sin(a) - p - q * a
    if ga == 0.0:
        return a
    pos_a = ga > 0.0
    for _ in range(_MAX_ITER):
        s = math.sin(x)
        c = math.cos(x)
        g = s - p - q * x
        if g == 0.0:
            return x
        if (g > 0.0) == pos_a:
            a = x
        else:
            b = x
        lo = min(a, b)
        hi = max(a, b)
        d = c - q
        den = 2.0 * d * d + g * s
        if den != 0.0:
            xn = x - 2.0 * g * d / den
            if abs(xn - x) < 1e-9:
                # converged: the error after this Halley step is O(step^3)
                return min(max(xn, lo), hi)
            if not (xn > lo and xn < hi):
                xn = 0.5 * (a + b)
        else:
            xn = 0.5 * (a + b)
        x = xn
        if hi - lo < 1e-15:
            break
    return x


@nb.njit(cache=True, inline="always")
def _glide_root(u0: float, am: float, tm: float) -> float:
    """First theta in (0, pi] with u0 + am*theta = sin(theta), or -1.0 if none.

    h(theta) = u0 + am*theta - sin(theta) is convex on [0, pi], h(0) = u0 > 0, and
    decreasing up to theta_m = arccos(am) (pi if am <= -1), passed in as ``tm``. A root
    exists iff h(theta_m) <= 0 and it is then the unique root in [0, theta_m].
    """
    h_m = u0 + am * tm - math.sin(tm)
    if h_m > 0.0:
        return -1.0
    if h_m == 0.0:  # tangential contact (e.g. gamma = 0 at terminal velocity)
        return tm
    x0 = u0 / (1.0 - am)  # first Newton step from 0; lies left of the root (convexity)
    if x0 > tm:
        x0 = tm
    return _line_sin_root(u0, am, 0.0, tm, x0)


@nb.njit(cache=True, inline="always")
def _slip_root(th0: float, u0: float, ap: float, lo: float) -> float:
    """First theta in (th0, pi] with sin(theta) = u0 + ap*(theta - th0) after a backward
    slip that starts at (th0, u0 <= sin th0) with cos(th0) > ap.

    k(theta) = sin(theta) - u0 - ap (theta - th0) is concave, k(pi) <= 0 and the root lies
    in [max(th0, arccos(ap)), pi] (``lo`` = arccos(ap), 0 if ap >= 1), where k decreases.
    """
    a = lo if lo > th0 else th0
    p = u0 - ap * th0
    if -p - ap * _PI >= 0.0:  # k(pi) == 0: degenerate ap = 0, u0 = 0
        return _PI
    return _line_sin_root(p, ap, a, _PI, 0.5 * (a + _PI))


@nb.njit(cache=True, inline="always")
def _put(seg: np.ndarray, j: int, t0: float, t1: float, ph: int, u: float, sl: float) -> None:
    seg[j, 0] = t0
    seg[j, 1] = t1
    seg[j, 2] = ph
    seg[j, 3] = u
    seg[j, 4] = sl


@nb.njit(cache=True)
def _stroke(u0: float, ap: float, lo: float, am: float, te: float, seg: np.ndarray,
            record: bool) -> tuple[float, float, int]:
    """Advance one propulsion stroke theta in [0, pi] from start velocity u0 >= 0.

    ``ap``/``am`` are the nondimensional force bounds of this stroke, ``lo`` = arccos(ap)
    (0 if ap >= 1) and ``te`` = arccos(am) (pi if am <= -1): the phase where an anchored
    body starts to glide. Returns (displacement X = integral of u dtheta, end velocity,
    number of segments). When ``record`` is set, row j of ``seg`` (shape (4, 5))
    receives (theta_start, theta_end, phase, u_start, slope) of segment j; anchored
    segments follow u = sin(theta) and have slope NaN.
    """
    X = 0.0
    th = 0.0
    u = u0
    nseg = 0
    # --- phase at stroke start ---------------------------------------------------
    if u > 0.0:
        # forward glide until the rising reference catches the body (or to stroke end)
        r = _glide_root(u, am, te)
        if r < 0.0:
            if record:
                _put(seg, nseg, 0.0, _PI, FORWARD_GLIDE, u, am)
                nseg += 1
            u_end = u + am * _PI
            if u_end < 0.0:
                u_end = 0.0
            return u * _PI + 0.5 * am * _PI * _PI, u_end, nseg
        if record:
            _put(seg, nseg, 0.0, r, FORWARD_GLIDE, u, am)
            nseg += 1
        X += u * r + 0.5 * am * r * r
        th = r
        u = math.sin(r)
        phase = BACKWARD_SLIP if math.cos(r) > ap else ANCHORED
    else:
        u = 0.0
        phase = BACKWARD_SLIP if 1.0 > ap else ANCHORED
    # --- backward slip: accelerate at ap until the body catches the reference ----------
    if phase == BACKWARD_SLIP:
        r = _slip_root(th, u, ap, lo)
        d = r - th
        if record:
            _put(seg, nseg, th, r, BACKWARD_SLIP, u, ap)
            nseg += 1
        X += u * d + 0.5 * ap * d * d
        th = r
        if r >= _PI:
            return X, 0.0, nseg
        u = math.sin(r)
        phase = FORWARD_GLIDE if math.cos(r) < am else ANCHORED
    # --- anchored: follow the reference until cos(theta) < am -------------------------
    if phase == ANCHORED:
        t_end = te if te > th else th
        if record:
            _put(seg, nseg, th, t_end, ANCHORED, math.sin(th), np.nan)
            nseg += 1
        if t_end >= _PI:
            cos_end = -1.0
        elif t_end == te:
            cos_end = am  # cos(arccos(am)) without the round trip
        else:
            cos_end = math.cos(t_end)
        X += math.cos(th) - cos_end
        if t_end >= _PI:
            return X, 0.0, nseg
        th = t_end
        u = math.sin(t_end)
    # --- forward glide to the end of the stroke (no re-contact: sin is concave) -------
    d = _PI - th
    if record and d > 0.0:
        _put(seg, nseg, th, _PI, FORWARD_GLIDE, u, am)
        nseg += 1
    X += u * d + 0.5 * am * d * d
    u_end = u + am * d
    if u_end < 0.0:
        u_end = 0.0
    return X, u_end, nseg


@nb.njit(cache=True, inline="always")
def _acos_or(x: float, below: float, above: float) -> float:
    if x <= -1.0:
        return below
    if x >= 1.0:
        return above
    return math.acos(x)


@nb.njit(cache=True)
def _run_one(ap_high: float, am: float, beta: float, slip_row: np.ndarray, stochastic: bool,
             n_warm: int, n_avg: int, early_exit: bool) -> tuple[float, float, int]:
    """Mean of u over strokes n_warm .. n_warm+n_avg-1 from rest; returns (mean u, final
    start velocity, strokes simulated).

    Strokes that start at rest (after an anchored stroke end) depend only on the force
    bounds, so they are computed once per bound and reused."""
    seg = np.empty((4, 5))
    te = _acos_or(am, _PI, 0.0)
    ap_low = ap_high * beta
    lo_h = _acos_or(ap_high, _PI, 0.0)
    lo_l = _acos_or(ap_low, _PI, 0.0)
    X0_h, u0_h, _ = _stroke(0.0, ap_high, lo_h, am, te, seg, False)
    X0_l, u0_l, _ = _stroke(0.0, ap_low, lo_l, am, te, seg, False)
    u = 0.0
    n_tot = n_warm + n_avg
    Xs = 0.0
    for j in range(n_tot):
        low = stochastic and slip_row[j]
        if u == 0.0:
            if low:
                X = X0_l
                u_new = u0_l
            else:
                X = X0_h
                u_new = u0_h
        elif low:
            X, u_new, _ = _stroke(u, ap_low, lo_l, am, te, seg, False)
        else:
            X, u_new, _ = _stroke(u, ap_high, lo_h, am, te, seg, False)
        if j >= n_warm:
            Xs += X
        if early_exit and (not stochastic) and u_new == u:
            # exact periodic orbit reached: every remaining stroke repeats this one
            if j < n_warm:
                Xs = X * n_avg
            else:
                Xs += X * (n_tot - 1 - j)
            return Xs / (n_avg * _PI), u_new, j + 1
        u = u_new
    return Xs / (n_avg * _PI), u, n_tot


@nb.njit(cache=True, parallel=True)
def _batch_kernel(ap_high: np.ndarray, am: np.ndarray, beta: np.ndarray, slip: np.ndarray,
                  stochastic: bool, n_warm: int, n_avg: int, early_exit: bool,
                  out_u: np.ndarray, out_strokes: np.ndarray) -> None:
    n = ap_high.shape[0]
    for i in nb.prange(n):
        row = slip[i] if stochastic else slip[0]
        m, _, ns = _run_one(ap_high[i], am[i], beta[i], row, stochastic, n_warm, n_avg, early_exit)
        out_u[i] = m
        out_strokes[i] = ns


@nb.njit(cache=True)
def _segments_kernel(ap_high: float, am: float, beta: float, slip_row: np.ndarray,
                     stochastic: bool, n_strokes: int) -> tuple[np.ndarray, np.ndarray]:
    """All phase segments of n_strokes strokes from rest: rows (stroke, theta0, theta1,
    phase, u0, slope) and the per-stroke start velocity."""
    out = np.empty((4 * n_strokes, 6))
    u_start = np.empty(n_strokes)
    seg = np.empty((4, 5))
    te = _acos_or(am, _PI, 0.0)
    u = 0.0
    k = 0
    for j in range(n_strokes):
        ap = ap_high
        if stochastic and slip_row[j]:
            ap = ap_high * beta
        u_start[j] = u
        _, u_new, ns = _stroke(u, ap, _acos_or(ap, _PI, 0.0), am, te, seg, True)
        for s in range(ns):
            out[k, 0] = j
            for c in range(5):
                out[k, c + 1] = seg[s, c]
            k += 1
        u = u_new
    return out[:k], u_start


def nondimensional(amplitude_mm: np.ndarray | float, a_plus_mm_s2: np.ndarray | float,
                   gamma: np.ndarray | float, frequency_hz: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """(alpha_plus, alpha_minus) = (a_plus, -gamma a_plus) / (A omega^2), broadcast."""
    omega = 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)
    scale = np.asarray(amplitude_mm, dtype=float) * omega**2
    ap = np.asarray(a_plus_mm_s2, dtype=float) / scale
    am = -np.asarray(gamma, dtype=float) * ap
    return ap, am


def mean_speed_batch(
    amplitude_mm: np.ndarray | float,
    a_plus_mm_s2: np.ndarray | float,
    gamma: np.ndarray | float,
    frequency_hz: np.ndarray | float,
    *,
    beta: np.ndarray | float = 1.0,
    slip_flags: np.ndarray | None = None,
    n_cycles: int = 50,
    n_warmup: int = 50,
    early_exit: bool = True,
    return_strokes: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Mean body speed (mm/s) for many parameter sets at once (exact event-driven solver).

    Inputs broadcast to one shape (the parameter sets). The body starts at rest at the
    start of claw 1's stroke (omega t = 0); the first ``n_warmup`` gait cycles are
    discarded and the mean speed is displacement / time over the next ``n_cycles``
    cycles (2 strokes per cycle). ``slip_flags`` (bool, shape (n_sets, 2*(n_warmup +
    n_cycles)) or broadcastable rows) selects the stochastic model: stroke j of set i
    uses F+max,low = beta * a_plus where ``slip_flags[i, j]`` is true. ``early_exit``
    stops a deterministic run as soon as the stroke-start velocity repeats exactly
    (a periodic orbit), which does not change the result. Runs in parallel over sets.

    With ``return_strokes`` also returns the number of strokes actually simulated.
    """
    A, ap_in, g, f, b = np.broadcast_arrays(
        np.asarray(amplitude_mm, float), np.asarray(a_plus_mm_s2, float),
        np.asarray(gamma, float), np.asarray(frequency_hz, float), np.asarray(beta, float))
    shape = A.shape
    if np.any(f <= 0) or np.any(A <= 0) or np.any(ap_in < 0) or np.any(g < 0) or np.any(b < 0):
        raise ValueError("need frequency_hz > 0, amplitude_mm > 0, a_plus_mm_s2 >= 0, gamma >= 0, beta >= 0")
    if n_cycles < 1 or n_warmup < 0:
        raise ValueError(f"need n_cycles >= 1 and n_warmup >= 0, got {n_cycles}, {n_warmup}")
    ap, am = nondimensional(A, ap_in, g, f)
    ap = np.ascontiguousarray(ap.ravel())
    am = np.ascontiguousarray(am.ravel())
    bb = np.ascontiguousarray(b.ravel())
    n_strokes = 2 * (n_warmup + n_cycles)
    stochastic = slip_flags is not None
    if stochastic:
        flags = np.asarray(slip_flags, dtype=bool)
        if flags.ndim < 1 or flags.ndim > len(shape) + 1:
            raise ValueError(f"slip_flags must have shape (*sets, n_strokes) with sets broadcastable "
                             f"to {shape}; got {flags.shape}")
        if flags.shape[-1] < n_strokes:
            raise ValueError(f"slip_flags needs {n_strokes} strokes per set, has {flags.shape[-1]}")
        flags = np.broadcast_to(flags[..., :n_strokes], (*shape, n_strokes)).reshape(-1, n_strokes)
        flags = np.ascontiguousarray(flags)
    else:
        flags = np.zeros((1, 1), dtype=bool)
    out_u = np.empty(ap.size)
    out_s = np.empty(ap.size, dtype=np.int64)
    _batch_kernel(ap, am, bb, flags, stochastic, int(2 * n_warmup), int(2 * n_cycles),
                  bool(early_exit and not stochastic), out_u, out_s)
    omega = 2.0 * np.pi * f.ravel()
    speed = (out_u * A.ravel() * omega).reshape(shape)
    if return_strokes:
        return speed, out_s.reshape(shape)
    return speed


def stroke_segments(
    amplitude_mm: float, a_plus_mm_s2: float, gamma: float, frequency_hz: float, n_cycles: int,
    *, beta: float = 1.0, slip_flags: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Phase segments of ``n_cycles`` gait cycles from rest, for traces and tests.

    Returns (segments, u_start): ``segments`` rows are (stroke, theta0, theta1, phase,
    u0, slope) in nondimensional units (theta within the stroke, u = v / (A omega));
    ``u_start`` is the nondimensional velocity at each stroke start.
    """
    ap, am = nondimensional(amplitude_mm, a_plus_mm_s2, gamma, frequency_hz)
    n_strokes = 2 * int(n_cycles)
    stochastic = slip_flags is not None
    flags = (np.ascontiguousarray(np.asarray(slip_flags, bool)[:n_strokes]) if stochastic
             else np.zeros(1, dtype=bool))
    if stochastic and flags.size < n_strokes:
        raise ValueError(f"slip_flags needs {n_strokes} strokes, has {flags.size}")
    return _segments_kernel(float(ap), float(am), float(beta), flags, stochastic, n_strokes)
