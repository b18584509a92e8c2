"""Constant-acceleration Kalman filter + Rauch-Tung-Striebel smoother for 1-D tracks.

State ``[x, v, a]`` (mm, mm/s, mm/s^2) driven by continuous white-noise jerk with spectral
density ``q`` (mm^2/s^5); measurement ``y = x + e``, ``e ~ N(0, r)`` with ``r`` in mm^2.
Frames whose measurement is NaN (tracking dropouts) are predicted through (no update).

Noise levels are estimated from the data, not hand-set:

* ``r`` (measurement variance) from the robust scale of the 4th difference of the
  position series (the high-pass residual): ``sigma = 1.4826 * MAD(diff4 y) / sqrt(70)``.
  For motions sampled well above their bandwidth (here 20x the drive frequency) the
  signal contributes little to the 4th difference; the MAD is robust to occasional
  tracking glitches.
* ``q`` by maximising the Whittle (frequency-domain) Gaussian likelihood of the 3rd
  difference of the series under the white-noise-jerk model, with ``r`` fixed. The 3rd
  difference of the model is a stationary MA process whose spectrum is
  ``q dt^5 B(w) + r D(w)`` (B the quintic B-spline autocovariance, D = (2 - 2 cos w)^3),
  so the likelihood is cheap to evaluate on a Welch periodogram of the valid contiguous
  runs: one FFT pass and a vectorised grid search, no repeated filter passes. This is the
  asymptotic equivalent of the innovations likelihood of the same state-space model.

The filter/smoother kernel is numba-compiled (``cache=True``): one forward and one
backward pass, O(n).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

_DIFF4_VAR = 70.0  # var(diff^4 e) / var(e) for white e
_MAD_TO_SD = 1.482602218505602


@njit(cache=True)
def _ca_rts(y, dt, q, r, xs_out, ps_out):  # pragma: no cover - compiled
    """:func:`_ca_rts_ll` with the log-likelihood and covariances (see there)."""
    return _ca_rts_ll(y, dt, q, r, xs_out, ps_out, True, True)


@njit(cache=True)
def _ca_rts_ll(y, dt, q, r, xs_out, ps_out, want_ll, want_cov):  # pragma: no cover
    """Forward KF + RTS smoother, unrolled scalar code (covariances as 6 unique entries).

    The covariance recursions do not depend on the data, only on the dropout pattern.
    Once the filter covariance has converged (relative change < 1e-12 between two
    consecutive updated frames) it is frozen at its steady state until the next dropout,
    and the smoother gain and smoothed covariance are frozen likewise while both ends are
    steady; this skips most of the flops on long valid runs and changes results only at
    the 1e-12 level (checked against :func:`_ca_rts_reference` in the tests).

    Writes the smoothed state (n,3) and the diagonal of the smoothed covariance (n,3).
    Returns the innovations log-likelihood of the valid samples, or NaN when
    ``want_ll`` is False (its ``log`` per frame is then skipped; nothing else changes).
    ``want_cov`` False skips the smoothed-covariance recursion of the backward pass (a
    third of the work; the smoothed state does not depend on it) and ``ps_out`` is NaN."""
    n = y.shape[0]
    h = dt
    g = 0.5 * dt * dt
    h2 = dt * dt
    h3 = h2 * dt
    q00 = q * h3 * h2 / 20.0
    q01 = q * h2 * h2 / 8.0
    q02 = q * h3 / 6.0
    q11 = q * h3 / 3.0
    q12 = q * h2 / 2.0
    q22 = q * dt
    tol = 1e-12
    xf = np.empty((n, 3))
    pf = np.empty((n, 6))
    xp = np.empty((n, 3))
    pp = np.empty((n, 6))
    steady = np.zeros(n, dtype=np.bool_)  # pf[k] and pp[k] are the steady-state values
    x0 = 0.0
    for k in range(n):
        if not np.isnan(y[k]):
            x0 = y[k]
            break
    a0 = x0
    a1 = 0.0
    a2 = 0.0
    p00 = r * 1e4 + 1e-12
    p01 = 0.0
    p02 = 0.0
    p11 = 1e4 * r / h2 + 1e-12
    p12 = 0.0
    p22 = 1e4 * r / (h2 * h2) + 1e-12
    # steady-state values (valid once have_ss)
    have_ss = False
    ss = False
    sp00 = sp01 = sp02 = sp11 = sp12 = sp22 = 0.0  # predicted
    sf00 = sf01 = sf02 = sf11 = sf12 = sf22 = 0.0  # filtered
    sk0 = sk1 = sk2 = 0.0
    sS = 1.0
    prev_valid = False
    loglik = 0.0
    log2pi = np.log(2.0 * np.pi)
    logsS = 0.0
    for k in range(n):
        yk = y[k]
        valid = not np.isnan(yk)
        if k > 0:
            a0 = a0 + h * a1 + g * a2
            a1 = a1 + h * a2
            if ss and valid:
                p00 = sp00
                p01 = sp01
                p02 = sp02
                p11 = sp11
                p12 = sp12
                p22 = sp22
            else:
                ss = False
                r00 = p00 + h * p01 + g * p02
                r01 = p01 + h * p11 + g * p12
                r02 = p02 + h * p12 + g * p22
                r11 = p11 + h * p12
                r12 = p12 + h * p22
                n00 = r00 + h * r01 + g * r02 + q00
                n01 = r01 + h * r02 + q01
                n02 = r02 + q02
                n11 = r11 + h * r12 + q11
                n12 = r12 + q12
                n22 = p22 + q22
                p00 = n00
                p01 = n01
                p02 = n02
                p11 = n11
                p12 = n12
                p22 = n22
        xp[k, 0] = a0
        xp[k, 1] = a1
        xp[k, 2] = a2
        if not ss:
            pp[k, 0] = p00
            pp[k, 1] = p01
            pp[k, 2] = p02
            pp[k, 3] = p11
            pp[k, 4] = p12
            pp[k, 5] = p22
        if valid:
            nu = yk - a0
            if ss:
                if want_ll:
                    loglik += -0.5 * (log2pi + logsS + nu * nu / sS)
                a0 += sk0 * nu
                a1 += sk1 * nu
                a2 += sk2 * nu
                steady[k] = True
            else:
                S = p00 + r
                if want_ll:
                    loglik += -0.5 * (log2pi + np.log(S) + nu * nu / S)
                k0 = p00 / S
                k1 = p01 / S
                k2 = p02 / S
                a0 += k0 * nu
                a1 += k1 * nu
                a2 += k2 * nu
                b0 = p00
                b1 = p01
                b2 = p02
                e00 = p00 - k0 * b0
                e01 = p01 - k0 * b1
                e02 = p02 - k0 * b2
                e11 = p11 - k1 * b1
                e12 = p12 - k1 * b2
                e22 = p22 - k2 * b2
                # convergence: same updated covariance as the previous updated frame (or
                # as the known steady state after a gap)
                if prev_valid:
                    if have_ss:
                        c00, c01, c02, c11, c12, c22 = sf00, sf01, sf02, sf11, sf12, sf22
                    else:
                        c00, c01, c02 = pf[k - 1, 0], pf[k - 1, 1], pf[k - 1, 2]
                        c11, c12, c22 = pf[k - 1, 3], pf[k - 1, 4], pf[k - 1, 5]
                    if (
                        abs(e00 - c00) <= tol * abs(c00)
                        and abs(e01 - c01) <= tol * abs(c01)
                        and abs(e02 - c02) <= tol * abs(c02)
                        and abs(e11 - c11) <= tol * abs(c11)
                        and abs(e12 - c12) <= tol * abs(c12)
                        and abs(e22 - c22) <= tol * abs(c22)
                    ):
                        if not have_ss:
                            have_ss = True
                            sp00, sp01, sp02 = p00, p01, p02
                            sp11, sp12, sp22 = p11, p12, p22
                            sf00, sf01, sf02 = e00, e01, e02
                            sf11, sf12, sf22 = e11, e12, e22
                            sk0, sk1, sk2 = k0, k1, k2
                            sS = S
                            logsS = np.log(S)
                        ss = True
                p00, p01, p02, p11, p12, p22 = e00, e01, e02, e11, e12, e22
        else:
            ss = False
        prev_valid = valid
        xf[k, 0] = a0
        xf[k, 1] = a1
        xf[k, 2] = a2
        if steady[k]:
            p00, p01, p02, p11, p12, p22 = sf00, sf01, sf02, sf11, sf12, sf22
        else:
            pf[k, 0] = p00
            pf[k, 1] = p01
            pf[k, 2] = p02
            pf[k, 3] = p11
            pf[k, 4] = p12
            pf[k, 5] = p22
    # steady-state predicted/filtered covariances fill the skipped rows
    if have_ss:
        for k in range(n):
            if steady[k]:
                pp[k, 0] = sp00
                pp[k, 1] = sp01
                pp[k, 2] = sp02
                pp[k, 3] = sp11
                pp[k, 4] = sp12
                pp[k, 5] = sp22
                pf[k, 0] = sf00
                pf[k, 1] = sf01
                pf[k, 2] = sf02
                pf[k, 3] = sf11
                pf[k, 4] = sf12
                pf[k, 5] = sf22
    # RTS backward pass; s* smoothed state, S** smoothed covariance
    s0 = a0
    s1 = a1
    s2 = a2
    S00 = p00
    S01 = p01
    S02 = p02
    S11 = p11
    S12 = p12
    S22 = p22
    xs_out[n - 1, 0] = s0
    xs_out[n - 1, 1] = s1
    xs_out[n - 1, 2] = s2
    ps_out[n - 1, 0] = S00
    ps_out[n - 1, 1] = S11
    ps_out[n - 1, 2] = S22
    have_c = False
    C00 = C01 = C02 = C10 = C11 = C12 = C20 = C21 = C22 = 0.0
    have_ps = False
    bss = False
    T00 = T01 = T02 = T11 = T12 = T22 = 0.0  # steady smoothed covariance
    for k in range(n - 2, -1, -1):
        gain_ss = have_ss and steady[k] and steady[k + 1]
        if not (gain_ss and have_c):
            b00 = pp[k + 1, 0]
            b01 = pp[k + 1, 1]
            b02 = pp[k + 1, 2]
            b11 = pp[k + 1, 3]
            b12 = pp[k + 1, 4]
            b22 = pp[k + 1, 5]
            c00 = b11 * b22 - b12 * b12
            c01 = b02 * b12 - b01 * b22
            c02 = b01 * b12 - b02 * b11
            c11 = b00 * b22 - b02 * b02
            c12 = b01 * b02 - b00 * b12
            c22 = b00 * b11 - b01 * b01
            det = b00 * c00 + b01 * c01 + b02 * c02
            idet = 1.0 / det
            i00 = c00 * idet
            i01 = c01 * idet
            i02 = c02 * idet
            i11 = c11 * idet
            i12 = c12 * idet
            i22 = c22 * idet
            f00 = pf[k, 0]
            f01 = pf[k, 1]
            f02 = pf[k, 2]
            f11 = pf[k, 3]
            f12 = pf[k, 4]
            f22 = pf[k, 5]
            m00 = f00 + h * f01 + g * f02
            m01 = f01 + h * f02
            m02 = f02
            m10 = f01 + h * f11 + g * f12
            m11 = f11 + h * f12
            m12 = f12
            m20 = f02 + h * f12 + g * f22
            m21 = f12 + h * f22
            m22 = f22
            C00 = m00 * i00 + m01 * i01 + m02 * i02
            C01 = m00 * i01 + m01 * i11 + m02 * i12
            C02 = m00 * i02 + m01 * i12 + m02 * i22
            C10 = m10 * i00 + m11 * i01 + m12 * i02
            C11 = m10 * i01 + m11 * i11 + m12 * i12
            C12 = m10 * i02 + m11 * i12 + m12 * i22
            C20 = m20 * i00 + m21 * i01 + m22 * i02
            C21 = m20 * i01 + m21 * i11 + m22 * i12
            C22 = m20 * i02 + m21 * i12 + m22 * i22
            have_c = gain_ss
        if not gain_ss:
            bss = False
        d0 = s0 - xp[k + 1, 0]
        d1 = s1 - xp[k + 1, 1]
        d2 = s2 - xp[k + 1, 2]
        s0 = xf[k, 0] + C00 * d0 + C01 * d1 + C02 * d2
        s1 = xf[k, 1] + C10 * d0 + C11 * d1 + C12 * d2
        s2 = xf[k, 2] + C20 * d0 + C21 * d1 + C22 * d2
        if bss:
            S00, S01, S02, S11, S12, S22 = T00, T01, T02, T11, T12, T22
        elif want_cov:
            D00 = S00 - pp[k + 1, 0]
            D01 = S01 - pp[k + 1, 1]
            D02 = S02 - pp[k + 1, 2]
            D11 = S11 - pp[k + 1, 3]
            D12 = S12 - pp[k + 1, 4]
            D22 = S22 - pp[k + 1, 5]
            E00 = C00 * D00 + C01 * D01 + C02 * D02
            E01 = C00 * D01 + C01 * D11 + C02 * D12
            E02 = C00 * D02 + C01 * D12 + C02 * D22
            E10 = C10 * D00 + C11 * D01 + C12 * D02
            E11 = C10 * D01 + C11 * D11 + C12 * D12
            E12 = C10 * D02 + C11 * D12 + C12 * D22
            E20 = C20 * D00 + C21 * D01 + C22 * D02
            E21 = C20 * D01 + C21 * D11 + C22 * D12
            E22 = C20 * D02 + C21 * D12 + C22 * D22
            n00 = pf[k, 0] + E00 * C00 + E01 * C01 + E02 * C02
            n01 = pf[k, 1] + E00 * C10 + E01 * C11 + E02 * C12
            n02 = pf[k, 2] + E00 * C20 + E01 * C21 + E02 * C22
            n11 = pf[k, 3] + E10 * C10 + E11 * C11 + E12 * C12
            n12 = pf[k, 4] + E10 * C20 + E11 * C21 + E12 * C22
            n22 = pf[k, 5] + E20 * C20 + E21 * C21 + E22 * C22
            if gain_ss:
                if have_ps:
                    c00, c01, c02, c11, c12, c22 = T00, T01, T02, T11, T12, T22
                else:
                    c00, c01, c02, c11, c12, c22 = S00, S01, S02, S11, S12, S22
                if (
                    abs(n00 - c00) <= tol * abs(c00)
                    and abs(n01 - c01) <= tol * abs(c01)
                    and abs(n02 - c02) <= tol * abs(c02)
                    and abs(n11 - c11) <= tol * abs(c11)
                    and abs(n12 - c12) <= tol * abs(c12)
                    and abs(n22 - c22) <= tol * abs(c22)
                ):
                    if not have_ps:
                        have_ps = True
                        T00, T01, T02, T11, T12, T22 = n00, n01, n02, n11, n12, n22
                    bss = True
            S00, S01, S02, S11, S12, S22 = n00, n01, n02, n11, n12, n22
        xs_out[k, 0] = s0
        xs_out[k, 1] = s1
        xs_out[k, 2] = s2
        ps_out[k, 0] = S00
        ps_out[k, 1] = S11
        ps_out[k, 2] = S22
    if not want_cov:
        ps_out[:, :] = np.nan
    return loglik if want_ll else np.nan


@njit(cache=True)
def _ca_rts_reference(y, dt, q, r, xs_out, ps_out):  # pragma: no cover - compiled
    """Reference (no steady-state shortcut) forward KF + RTS smoother, kept for tests.

    Writes the smoothed state (n,3) and the diagonal of the smoothed covariance (n,3).
    Returns the innovations log-likelihood of the valid samples."""
    n = y.shape[0]
    h = dt
    g = 0.5 * dt * dt
    h2 = dt * dt
    h3 = h2 * dt
    q00 = q * h3 * h2 / 20.0
    q01 = q * h2 * h2 / 8.0
    q02 = q * h3 / 6.0
    q11 = q * h3 / 3.0
    q12 = q * h2 / 2.0
    q22 = q * dt
    xf = np.empty((n, 3))
    pf = np.empty((n, 6))
    xp = np.empty((n, 3))
    pp = np.empty((n, 6))
    x0 = 0.0
    for k in range(n):
        if not np.isnan(y[k]):
            x0 = y[k]
            break
    a0 = x0
    a1 = 0.0
    a2 = 0.0
    p00 = r * 1e4 + 1e-12
    p01 = 0.0
    p02 = 0.0
    p11 = 1e4 * r / h2 + 1e-12
    p12 = 0.0
    p22 = 1e4 * r / (h2 * h2) + 1e-12
    loglik = 0.0
    log2pi = np.log(2.0 * np.pi)
    for k in range(n):
        if k > 0:
            a0 = a0 + h * a1 + g * a2
            a1 = a1 + h * a2
            # rows of F P
            r00 = p00 + h * p01 + g * p02
            r01 = p01 + h * p11 + g * p12
            r02 = p02 + h * p12 + g * p22
            r11 = p11 + h * p12
            r12 = p12 + h * p22
            n00 = r00 + h * r01 + g * r02 + q00
            n01 = r01 + h * r02 + q01
            n02 = r02 + q02
            n11 = r11 + h * r12 + q11
            n12 = r12 + q12
            n22 = p22 + q22
            p00 = n00
            p01 = n01
            p02 = n02
            p11 = n11
            p12 = n12
            p22 = n22
        xp[k, 0] = a0
        xp[k, 1] = a1
        xp[k, 2] = a2
        pp[k, 0] = p00
        pp[k, 1] = p01
        pp[k, 2] = p02
        pp[k, 3] = p11
        pp[k, 4] = p12
        pp[k, 5] = p22
        yk = y[k]
        if not np.isnan(yk):
            S = p00 + r
            nu = yk - a0
            loglik += -0.5 * (log2pi + np.log(S) + nu * nu / S)
            k0 = p00 / S
            k1 = p01 / S
            k2 = p02 / S
            a0 += k0 * nu
            a1 += k1 * nu
            a2 += k2 * nu
            b0 = p00
            b1 = p01
            b2 = p02
            p00 -= k0 * b0
            p01 -= k0 * b1
            p02 -= k0 * b2
            p11 -= k1 * b1
            p12 -= k1 * b2
            p22 -= k2 * b2
        xf[k, 0] = a0
        xf[k, 1] = a1
        xf[k, 2] = a2
        pf[k, 0] = p00
        pf[k, 1] = p01
        pf[k, 2] = p02
        pf[k, 3] = p11
        pf[k, 4] = p12
        pf[k, 5] = p22
    # RTS backward pass; s* smoothed state, S** smoothed covariance
    s0 = a0
    s1 = a1
    s2 = a2
    S00 = p00
    S01 = p01
    S02 = p02
    S11 = p11
    S12 = p12
    S22 = p22
    xs_out[n - 1, 0] = s0
    xs_out[n - 1, 1] = s1
    xs_out[n - 1, 2] = s2
    ps_out[n - 1, 0] = S00
    ps_out[n - 1, 1] = S11
    ps_out[n - 1, 2] = S22
    for k in range(n - 2, -1, -1):
        # inverse of the predicted covariance at k+1
        b00 = pp[k + 1, 0]
        b01 = pp[k + 1, 1]
        b02 = pp[k + 1, 2]
        b11 = pp[k + 1, 3]
        b12 = pp[k + 1, 4]
        b22 = pp[k + 1, 5]
        c00 = b11 * b22 - b12 * b12
        c01 = b02 * b12 - b01 * b22
        c02 = b01 * b12 - b02 * b11
        c11 = b00 * b22 - b02 * b02
        c12 = b01 * b02 - b00 * b12
        c22 = b00 * b11 - b01 * b01
        det = b00 * c00 + b01 * c01 + b02 * c02
        i00 = c00 / det
        i01 = c01 / det
        i02 = c02 / det
        i11 = c11 / det
        i12 = c12 / det
        i22 = c22 / det
        f00 = pf[k, 0]
        f01 = pf[k, 1]
        f02 = pf[k, 2]
        f11 = pf[k, 3]
        f12 = pf[k, 4]
        f22 = pf[k, 5]
        # M = Pf F'  (M[i, j] = sum_m Pf[i, m] F[j, m])
        m00 = f00 + h * f01 + g * f02
        m01 = f01 + h * f02
        m02 = f02
        m10 = f01 + h * f11 + g * f12
        m11 = f11 + h * f12
        m12 = f12
        m20 = f02 + h * f12 + g * f22
        m21 = f12 + h * f22
        m22 = f22
        # C = M inv(Pp)
        C00 = m00 * i00 + m01 * i01 + m02 * i02
        C01 = m00 * i01 + m01 * i11 + m02 * i12
        C02 = m00 * i02 + m01 * i12 + m02 * i22
        C10 = m10 * i00 + m11 * i01 + m12 * i02
        C11 = m10 * i01 + m11 * i11 + m12 * i12
        C12 = m10 * i02 + m11 * i12 + m12 * i22
        C20 = m20 * i00 + m21 * i01 + m22 * i02
        C21 = m20 * i01 + m21 * i11 + m22 * i12
        C22 = m20 * i02 + m21 * i12 + m22 * i22
        d0 = s0 - xp[k + 1, 0]
        d1 = s1 - xp[k + 1, 1]
        d2 = s2 - xp[k + 1, 2]
        s0 = xf[k, 0] + C00 * d0 + C01 * d1 + C02 * d2
        s1 = xf[k, 1] + C10 * d0 + C11 * d1 + C12 * d2
        s2 = xf[k, 2] + C20 * d0 + C21 * d1 + C22 * d2
        # D = Ps(k+1) - Pp(k+1)
        D00 = S00 - b00
        D01 = S01 - b01
        D02 = S02 - b02
        D11 = S11 - b11
        D12 = S12 - b12
        D22 = S22 - b22
        # E = C D
        E00 = C00 * D00 + C01 * D01 + C02 * D02
        E01 = C00 * D01 + C01 * D11 + C02 * D12
        E02 = C00 * D02 + C01 * D12 + C02 * D22
        E10 = C10 * D00 + C11 * D01 + C12 * D02
        E11 = C10 * D01 + C11 * D11 + C12 * D12
        E12 = C10 * D02 + C11 * D12 + C12 * D22
        E20 = C20 * D00 + C21 * D01 + C22 * D02
        E21 = C20 * D01 + C21 * D11 + C22 * D12
        E22 = C20 * D02 + C21 * D12 + C22 * D22
        # Ps = Pf + E C'
        S00 = f00 + E00 * C00 + E01 * C01 + E02 * C02
        S01 = f01 + E00 * C10 + E01 * C11 + E02 * C12
        S02 = f02 + E00 * C20 + E01 * C21 + E02 * C22
        S11 = f11 + E10 * C10 + E11 * C11 + E12 * C12
        S12 = f12 + E10 * C20 + E11 * C21 + E12 * C22
        S22 = f22 + E20 * C20 + E21 * C21 + E22 * C22
        xs_out[k, 0] = s0
        xs_out[k, 1] = s1
        xs_out[k, 2] = s2
        ps_out[k, 0] = S00
        ps_out[k, 1] = S11
        ps_out[k, 2] = S22
    return loglik


@njit(cache=True)
def _ca_loglik(y, dt, q, r):  # pragma: no cover - compiled
    """Innovations log-likelihood of the forward filter only (for held-out scoring)."""
    n = y.shape[0]
    xs = np.empty((n, 3))
    ps = np.empty((n, 3))
    return _ca_rts(y, dt, q, r, xs, ps)


def median_exact(a: np.ndarray) -> float:
    """``np.median`` of a 1-D float array with less overhead: NaN if ``a`` is empty or
    holds a NaN, else the middle order statistic (``np.partition`` at the middle; for an
    even size the largest value below it is the other one) and the mean of two as
    ``(lo + hi) / 2``, which is how ``np.median`` averages them. Equal to ``np.median``
    bit for bit (tested) -- at most the sign of a zero median could differ, if ``a`` mixes
    -0.0 and 0.0 at the middle."""
    m = a.size
    if m == 0 or np.isnan(a).any():
        return float("nan")
    h = m // 2
    part = np.partition(a, h)
    if m % 2:
        return float(part[h])
    return float((part[:h].max() + part[h]) / 2.0)


def measurement_sd_mm(y_mm: np.ndarray) -> float:
    """Robust measurement-noise sd (mm) from the 4th difference of a position series.

    Uses only 4th differences whose 5 samples are all valid (NaN gaps excluded).
    ``sigma = 1.4826 * median(|d4|) / sqrt(70)`` (the MAD of white Gaussian noise after a
    4th-order difference). Assumes the motion is sampled well above its bandwidth so its
    own 4th difference is small compared with the noise. Returns NaN if fewer than 5
    valid 4th differences exist.
    """
    y = np.ascontiguousarray(y_mm, dtype=float)
    if y.size < 9:
        return float("nan")
    d4 = _abs_diff4(y)  # |4th differences| whose 5 samples are all valid (compiled)
    if d4.size < 5:
        return float("nan")
    return float(_MAD_TO_SD * median_exact(d4) / np.sqrt(_DIFF4_VAR))


@njit(cache=True)
def _abs_diff4(y):  # pragma: no cover - compiled
    """|y[i+4] - 4 y[i+3] + 6 y[i+2] - 4 y[i+1] + y[i]| where finite (np.diff order)."""
    n = y.shape[0] - 4
    out = np.empty(max(n, 0))
    m = 0
    for i in range(n):
        # same operation order as np.diff(y, n=4)
        a1 = y[i + 1] - y[i]
        a2 = y[i + 2] - y[i + 1]
        a3 = y[i + 3] - y[i + 2]
        a4 = y[i + 4] - y[i + 3]
        b1 = a2 - a1
        b2 = a3 - a2
        b3 = a4 - a3
        d = (b3 - b2) - (b2 - b1)
        if np.isfinite(d):
            out[m] = abs(d)
            m += 1
    return out[:m]


@lru_cache(maxsize=16)
def _hann(seg: int) -> np.ndarray:
    return np.hanning(seg)


@lru_cache(maxsize=16)
def _hann_power(seg: int) -> float:
    return float(np.sum(_hann(seg) ** 2))


def _welch_d3(y: np.ndarray, seg: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Hann-windowed Welch periodogram of the 3rd difference over valid runs.

    Returns (omega in rad/sample, mean periodogram, number of segments)."""
    win = _hann(seg)
    block = _d3_segments(np.ascontiguousarray(y, dtype=float), seg, win)  # compiled
    if block.shape[0] == 0:
        return np.empty(0), np.empty(0), 0
    spec = np.abs(np.fft.rfft(block, axis=1)) ** 2 / _hann_power(seg)
    omega = 2.0 * np.pi * np.arange(spec.shape[1]) / seg
    return omega[1:], spec.mean(axis=0)[1:], int(block.shape[0])


@njit(cache=True)
def _d3_segments(y, seg, win):  # pragma: no cover - compiled
    """Windowed segments (one per row) of the 3rd difference of ``y``: every run of finite
    3rd differences is cut into whole ``seg``-sample segments from its start; rows in
    run order. Same arithmetic as ``np.diff(y, n=3)`` (three first differences) times
    ``win``."""
    n = y.shape[0] - 3
    if n <= 0:
        return np.empty((0, seg))
    d3 = np.empty(n)
    for i in range(n):
        a1 = y[i + 1] - y[i]
        a2 = y[i + 2] - y[i + 1]
        a3 = y[i + 3] - y[i + 2]
        d3[i] = (a3 - a2) - (a2 - a1)
    # count the segments, then fill
    m = 0
    run = 0
    for i in range(n + 1):
        if i < n and np.isfinite(d3[i]):
            run += 1
        else:
            m += run // seg
            run = 0
    out = np.empty((m, seg))
    r = 0
    start = 0
    for i in range(n + 1):
        if i < n and np.isfinite(d3[i]):
            continue
        for s in range((i - start) // seg):
            o = start + s * seg
            for j in range(seg):
                out[r, j] = d3[o + j] * win[j]
            r += 1
        start = i + 1
    return out


@lru_cache(maxsize=16)
def _whittle_basis(seg: int) -> tuple[np.ndarray, np.ndarray]:
    """Expected Hann-windowed periodogram of diff^3 of unit jerk noise (B) and of unit white
    measurement noise (D) at the nonzero Fourier frequencies of a ``seg``-sample segment.

    Exact for the MA(3) process diff^3 y: E[P(w)] = sum_tau c(tau) rho_w(tau) cos(w tau),
    with rho_w the normalised window autocorrelation (this includes window leakage)."""
    win = np.hanning(seg)
    rho = np.array([np.sum(win[: seg - k] * win[k:]) for k in range(4)]) / np.sum(win**2)
    omega = 2.0 * np.pi * np.arange(1, seg // 2 + 1) / seg
    cos_t = np.cos(np.arange(4)[None, :] * omega[:, None])
    c_sig = np.array([11.0 / 20.0, 13.0 / 60.0, 1.0 / 120.0, 0.0])
    c_noise = np.array([20.0, -15.0, 6.0, -1.0])
    mult = np.array([1.0, 2.0, 2.0, 2.0]) * rho
    return cos_t @ (c_sig * mult), cos_t @ (c_noise * mult)


@lru_cache(maxsize=16)
def _whittle_grid(seg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """log10(lam) grid, sum_k log(lam B_k + D_k) and 1/(lam B_k + D_k) for a segment size."""
    b, d = _whittle_basis(seg)
    log_lam = np.linspace(-8.0, 8.0, 641)
    m = (10.0**log_lam)[:, None] * b[None, :] + d[None, :]
    return log_lam, np.sum(np.log(m), axis=1), 1.0 / m


def jerk_psd_whittle(y_mm: np.ndarray, dt_s: float, r_mm2: float, seg: int = 128) -> float:
    """Process-noise jerk spectral density q (mm^2/s^5) by Whittle likelihood, ``r`` fixed.

    Maximises ``-sum(log S_k + P_k / S_k)`` with ``S_k = q dt^5 B(w_k) + r D(w_k)`` on the
    Welch periodogram of the 3rd difference (Hann window, segments of ``seg`` samples from
    the valid runs; shorter segments are tried if the gaps leave no full segment). Grid
    search on log10(q) followed by parabolic refinement. Returns NaN if no segment of at
    least 16 samples exists.
    """
    y = np.asarray(y_mm, dtype=float)
    omega = np.empty(0)
    per = np.empty(0)
    while seg >= 16:
        omega, per, m = _welch_d3(y, seg)
        if m > 0:
            break
        seg //= 2
    if omega.size == 0:
        return float("nan")
    # E[P_k] = r (lam B_k + D_k): exact expected windowed periodogram (see _whittle_basis)
    # lam = q dt^5 / r on a fixed fine grid over 16 decades; with S = r (lam B + D) the
    # negative log-likelihood is sum log(lam B + D) + (P / r) . 1/(lam B + D) + const,
    # i.e. one cached matrix-vector product per series, then a parabolic step
    log_lam, log_s, inv_s = _whittle_grid(seg)
    nll = log_s + (inv_s @ per) / r_mm2
    i = int(np.argmin(nll))
    best = log_lam[i]
    if 0 < i < log_lam.size - 1:
        y0, y1, y2 = nll[i - 1], nll[i], nll[i + 1]
        den = y0 - 2.0 * y1 + y2
        if den > 0:
            best = log_lam[i] + 0.5 * (y0 - y2) / den * (log_lam[1] - log_lam[0])
    return float(10.0**best * r_mm2 / dt_s**5)


@njit(cache=True)
def _any_finite(y):  # pragma: no cover - compiled
    """``np.any(np.isfinite(y))`` with an early exit."""
    for i in range(y.shape[0]):
        if np.isfinite(y[i]):
            return True
    return False


@njit(cache=True)
def _sd_from_var(ps):  # pragma: no cover - compiled
    """``np.sqrt(np.maximum(ps[:, j], 0.0))`` for j = 0, 1 as contiguous arrays (same
    values: NaN stays NaN; on a tie, -0.0 vs 0.0, ``np.maximum`` returns its second operand, 0.0)."""
    n = ps.shape[0]
    a = np.empty(n)
    b = np.empty(n)
    for i in range(n):
        x = ps[i, 0]
        a[i] = np.sqrt(x if (x > 0.0 or np.isnan(x)) else 0.0)
        x = ps[i, 1]
        b[i] = np.sqrt(x if (x > 0.0 or np.isnan(x)) else 0.0)
    return a, b


@dataclass(frozen=True)
class SmoothResult:
    """Smoothed track: position (mm), velocity (mm/s), acceleration (mm/s^2) and the
    smoothed standard deviations of position and velocity."""

    position_mm: np.ndarray
    velocity_mm_s: np.ndarray
    accel_mm_s2: np.ndarray
    position_sd_mm: np.ndarray
    velocity_sd_mm_s: np.ndarray
    measurement_sd_mm: float
    jerk_psd: float
    loglik: float


def smooth_ca(
    y_mm: np.ndarray,
    dt_s: float,
    measurement_sd: float | None = None,
    jerk_psd: float | None = None,
    compute_loglik: bool = True,
    compute_sd: bool = True,
) -> SmoothResult:
    """Kalman/RTS-smooth a 1-D position series (mm) sampled every ``dt_s`` seconds.

    NaN samples are dropouts (predicted through). ``measurement_sd`` (mm) and ``jerk_psd``
    (mm^2/s^5) are estimated from the data when None (see the module docstring). If the
    series has no usable samples the result is all-NaN; if noise cannot be estimated
    (too short), a DataError-free fallback uses the sample sd of first differences.
    ``compute_loglik=False`` skips the innovations log-likelihood (``loglik`` is then NaN;
    every other field is unchanged), which saves a ``log`` per frame. ``compute_sd=False``
    skips the smoothed covariances (``position_sd_mm`` and ``velocity_sd_mm_s`` are then
    NaN; the smoothed position, velocity and acceleration are unchanged), about a third
    of the smoother's work.
    """
    y = np.ascontiguousarray(y_mm, dtype=float)
    n = y.size
    if n == 0 or not _any_finite(y):
        nan = np.full(n, np.nan)
        return SmoothResult(nan, nan, nan, nan, nan, float("nan"), float("nan"), float("nan"))
    sd = measurement_sd_mm(y) if measurement_sd is None else float(measurement_sd)
    if not np.isfinite(sd) or sd <= 0:
        d1 = np.diff(y)
        d1 = d1[np.isfinite(d1)]
        sd = float(np.std(d1) / np.sqrt(2.0)) if d1.size > 1 else 1e-3
        sd = max(sd, 1e-9)
    r = sd * sd
    q = jerk_psd_whittle(y, dt_s, r) if jerk_psd is None else float(jerk_psd)
    if not np.isfinite(q) or q <= 0:
        q = r / dt_s**5  # unit signal-to-noise ratio per sample
    xs = np.empty((n, 3))
    ps = np.empty((n, 3))
    ll = _ca_rts_ll(y, float(dt_s), q, r, xs, ps, bool(compute_loglik), bool(compute_sd))
    if compute_sd:
        pos_sd, vel_sd = _sd_from_var(ps)  # sqrt(maximum(var, 0)) of columns 0, 1 (compiled)
    else:
        pos_sd = vel_sd = np.full(n, np.nan)
    return SmoothResult(
        position_mm=xs[:, 0],
        velocity_mm_s=xs[:, 1],
        accel_mm_s2=xs[:, 2],
        position_sd_mm=pos_sd,
        velocity_sd_mm_s=vel_sd,
        measurement_sd_mm=sd,
        jerk_psd=q,
        loglik=float(ll),
    )


class KalmanSmoother:
    """sklearn-style wrapper of :func:`smooth_ca`.

    Parameters: ``dt_s`` sample interval (s); ``measurement_sd`` (mm) and ``jerk_psd``
    (mm^2/s^5) fixed values or None to estimate. ``fit(y)`` sets ``position_``,
    ``velocity_``, ``position_sd_``, ``velocity_sd_``, ``measurement_sd_``, ``jerk_psd_``.
    ``score(y)`` is the mean innovations log-likelihood per valid sample of another series
    under the fitted noise levels (higher is better).
    """

    def __init__(
        self, dt_s: float, measurement_sd: float | None = None, jerk_psd: float | None = None
    ) -> None:
        self.dt_s = dt_s
        self.measurement_sd = measurement_sd
        self.jerk_psd = jerk_psd

    def fit(self, y_mm: np.ndarray) -> KalmanSmoother:
        res = smooth_ca(y_mm, self.dt_s, self.measurement_sd, self.jerk_psd)
        self.result_ = res
        self.position_ = res.position_mm
        self.velocity_ = res.velocity_mm_s
        self.position_sd_ = res.position_sd_mm
        self.velocity_sd_ = res.velocity_sd_mm_s
        self.measurement_sd_ = res.measurement_sd_mm
        self.jerk_psd_ = res.jerk_psd
        return self

    def score(self, y_mm: np.ndarray) -> float:
        y = np.ascontiguousarray(y_mm, dtype=float)
        nvalid = int(np.sum(np.isfinite(y)))
        if nvalid == 0:
            return float("nan")
        ll = _ca_loglik(y, float(self.dt_s), self.jerk_psd_, self.measurement_sd_**2)
        return float(ll / nvalid)
