"""Independent reference solver of the two-anchor models (scipy ``solve_ivp`` + events).

Used only by tests and benchmarks to validate :mod:`threep_analysis.model.solver`. It
shares no code with the fast solver: it integrates the dimensional piecewise ODE for
(x_mm, v_mm_s) with a general-purpose Runge-Kutta method (DOP853) and lets scipy locate
the phase switches as events of the dense output (Brent's method), one
``solve_ivp`` call per phase.

Phases within a propulsion stroke (local time tau in [0, T/2], v_ref = A w sin(w tau),
a_ref = A w^2 cos(w tau)):

- anchored: x' = v_ref, v' = a_ref; ends when a_ref leaves [a_minus, a_plus];
- backward slip: x' = v, v' = a_plus; ends when v rises through v_ref;
- forward glide: x' = v, v' = a_minus; ends when v falls through v_ref.

At a contact (v = v_ref) the new phase is anchored if a_minus <= a_ref <= a_plus,
backward slip if a_ref > a_plus and forward glide if a_ref < a_minus. A stroke that
starts with v > 0 starts gliding; one that starts at rest starts anchored or slipping.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

_ANCH, _SLIP, _GLIDE = "anchored", "backward_slip", "forward_glide"


_TIE = 1e-12


def _phase_at_contact(a_ref: float, a_plus: float, a_minus: float, scale: float) -> str:
    """Phase after v meets v_ref. A tie with the upper bound (within 1e-12 of the
    acceleration scale) stays anchored, because a slip with v' equal to a_ref ends
    immediately (its contact event would fire at once)."""
    if a_ref > a_plus + _TIE * scale:
        return _SLIP
    if a_ref < a_minus:
        return _GLIDE
    return _ANCH


def reference_stroke(
    v0_mm_s: float, amplitude_mm: float, omega: float, a_plus: float, a_minus: float,
    *, rtol: float = 1e-12, atol: float = 1e-12, max_step_frac: float = 1 / 64,
    record: list | None = None,
) -> tuple[float, float]:
    """Integrate one propulsion stroke from body velocity ``v0_mm_s``.

    Returns (displacement_mm, end velocity mm/s). ``omega`` in rad/s, accelerations in
    mm/s^2. ``max_step_frac`` limits steps to that fraction of the period so that two
    crossings of v_ref never fall into one step. If ``record`` is a list, tuples
    (tau0_s, tau1_s, phase) are appended.
    """
    A = amplitude_mm
    half = math.pi / omega
    vscale = A * omega
    max_step = max_step_frac * 2.0 * half

    def vref(tau: float) -> float:
        return vscale * math.sin(omega * tau)

    def aref(tau: float) -> float:
        return vscale * omega * math.cos(omega * tau)

    tau = 0.0
    x = 0.0
    v = float(v0_mm_s)
    if v > 1e-12 * vscale:
        phase = _GLIDE
    else:
        v = 0.0
        phase = _phase_at_contact(aref(0.0), a_plus, a_minus, vscale * omega)
    watch_min = False
    min_seen = False  # closest approach of the current glide already examined
    for _ in range(16):
        if tau >= half:
            break
        if phase == _ANCH:
            def rhs(t, y):
                return [vref(t), aref(t)]

            def ev_lo(t, y):
                return aref(t) - a_minus

            def ev_hi(t, y):
                return aref(t) - a_plus

            ev_lo.terminal, ev_lo.direction = True, -1
            ev_hi.terminal, ev_hi.direction = True, 1
            events = [ev_lo, ev_hi]
            y0 = [x, vref(tau)]
        else:
            acc = a_plus if phase == _SLIP else a_minus

            def rhs(t, y, acc=acc):
                return [y[1], acc]

            def ev_contact(t, y):
                return y[1] - vref(t)

            ev_contact.terminal = True
            ev_contact.direction = 1 if phase == _SLIP else -1
            events = [ev_contact]
            y0 = [x, v]
            # a glide that still approaches v_ref (d/dt (v - v_ref) < 0) may touch it only
            # briefly (two crossings within one step, invisible to sign checks): stop at
            # the closest approach as well and look there
            watch_min = phase == _GLIDE and not min_seen and acc - aref(tau) < 0.0
            if watch_min:
                def ev_min(t, y, acc=acc):
                    return acc - aref(t)

                ev_min.terminal, ev_min.direction = True, 1
                events.append(ev_min)
        # an explicit first step: scipy's automatic choice can be ~1e-17 s here (x starts
        # at 0 with a tiny atol), and over such a step a contact event that starts at
        # g = 0 cannot be told from a crossing
        first = min(max_step / 8.0, half - tau)
        dense = phase == _GLIDE and watch_min
        sol = solve_ivp(rhs, (tau, half), y0, method="DOP853", events=events,
                        rtol=rtol, atol=atol, max_step=max_step, first_step=first,
                        dense_output=dense)
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        hit = [te for te in sol.t_events if te.size]
        x, v = float(sol.y[0, -1]), float(sol.y[1, -1])
        t_end = float(sol.t[-1])
        if dense and sol.t_events[1].size and not sol.t_events[0].size and t_end < half:
            # closest approach reached without a detected contact
            def gap(t, sol=sol):
                return float(sol.sol(t)[1]) - vref(t)

            min_seen = True
            if gap(t_end) <= 0.0 and t_end - tau > 1e-12 * half:
                t_c = brentq(gap, tau, t_end, xtol=1e-16, rtol=4 * np.finfo(float).eps)
                min_seen = False
                if record is not None:
                    record.append((tau, t_c, phase))
                x = float(sol.sol(t_c)[0])
                tau = t_c
                v = vref(tau)
                phase = _phase_at_contact(aref(tau), a_plus, a_minus, vscale * omega)
            else:
                if record is not None:
                    record.append((tau, t_end, phase))
                tau = t_end  # keep gliding; v - v_ref now grows, no minimum to watch
            continue
        if record is not None:
            record.append((tau, t_end, phase))
        if not hit or t_end >= half:
            tau = half
            break
        tau = t_end
        min_seen = False
        if phase == _ANCH:
            # left the friction cone: only the lower bound can be crossed (a_ref decreases)
            phase = _GLIDE if sol.t_events[0].size else _SLIP
            v = vref(tau)
        else:
            v = vref(tau)
            phase = _phase_at_contact(aref(tau), a_plus, a_minus, vscale * omega)
    if phase == _ANCH:
        v = 0.0
    return x, max(v, 0.0)


def reference_mean_speed(
    amplitude_mm: float, a_plus_mm_s2: float, gamma: float, frequency_hz: float, *,
    beta: float = 1.0, slip_flags: np.ndarray | None = None, n_cycles: int = 10,
    n_warmup: int = 20, rtol: float = 1e-12, atol: float = 1e-12,
    max_step_frac: float = 1 / 64,
) -> float:
    """Mean speed (mm/s) from rest over gait cycles n_warmup .. n_warmup+n_cycles-1.

    Same definition as :func:`threep_analysis.model.solver.mean_speed_batch`: stroke j
    uses a_plus * beta where ``slip_flags[j]`` is true (stochastic model), a_plus
    otherwise; a_minus = -gamma * a_plus.
    """
    omega = 2.0 * math.pi * float(frequency_hz)
    a_minus = -float(gamma) * float(a_plus_mm_s2)
    n_strokes = 2 * (n_warmup + n_cycles)
    v = 0.0
    disp = 0.0
    for j in range(n_strokes):
        ap = float(a_plus_mm_s2)
        if slip_flags is not None and bool(slip_flags[j]):
            ap *= float(beta)
        dx, v = reference_stroke(v, amplitude_mm, omega, ap, a_minus, rtol=rtol, atol=atol,
                                 max_step_frac=max_step_frac)
        if j >= 2 * n_warmup:
            disp += dx
    return disp / (n_cycles / float(frequency_hz))
