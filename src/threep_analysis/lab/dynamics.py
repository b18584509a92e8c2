"""Time-stepping core of the virtual lab (numba).

One kernel simulates the robot on card stock for every experiment: fore-aft body motion
``x`` and vertical bounce ``z`` on a compliant contact (mode near 50 Hz), two claw pairs
driven by the transmission (eq. 3 with the effective length), each pair in one of three
contact states:

* ``FREE`` - sliding forward (away from the body), Coulomb friction ``mu_claw_forward N``;
* ``SEARCH`` - sliding backward, ploughing with a rate-dependent kinetic force, until it
  has travelled the (random) distance to the next asperity, where it catches unless it is
  too fast (skips) or its tip path, lifted by the foot mode, is steeper than the fibre
  (fibre hooking: the catch loss that depends on the frequency, not the amplitude);
* ``ENGAGED`` - the pin is caught on an asperity: a pin spring (pin, foot and fibre in
  series) holds it; the hold breaks when the pin force exceeds the asperity's strength,
  which scales with the claw's normal load and grows logarithmically with loading rate.

The pins move ``foot_lever_gain`` times the transmission output (folded feet). A
folded-foot vertical mode driven by the pin acceleration moves the pin tips vertically
(fewer catches from ~80 Hz up: the plateau) and shifts the two pairs' normal loads
antisymmetrically (near the mode it unloads the propelling pin). Backward-sliding pins
plough with a kinetic force plus u^2 fibre impacts (anisotropic: larger backward than
forward), which carry the fast glide. With
``claw_slip`` = 0 the claws are a clean anisotropic Coulomb contact (deterministic
strength, kinetic = static).

The chassis skid slides with Coulomb friction; optional wall rubbing/collisions, viscous
drag and a damped tension-only wire to a force sensor (fixed or on a moving stage)
complete the force balance. Vertical forcing comes from the pin angle (claw force ->
vertical force), the inertia of the transmission and upward kicks when pins strike
asperities (~ pin speed, so the vibration grows with frequency); when the contact force
drops to zero the body is airborne and the claws lose their grip.

Units: mm, s, mN, mg (``m_eff = mass_mg * 1e-6`` in mN s^2/mm).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FREE, SEARCH, ENGAGED = 0, 1, 2

# indices into the parameter vector passed to the kernel
(P_MASS, P_W, P_KZ, P_CZ, P_SHARE, P_LEFF, P_ALPHA0, P_LIMAX, P_OMEGA, P_PHASE,
 P_OFFSET, P_MU_S, P_MU_F, P_KP, P_CP, P_H0, P_KAPPA, P_R0, P_KIN, P_UREF, P_KV,
 P_MIN, P_RUBF, P_CV, P_KW, P_ANCH0, P_ANCHV, P_V0, P_SLIP, P_RES, P_INER, P_USKIP,
 P_CIMP, P_FOOT, P_KPL, P_MULAND, P_LSRCH, P_GAIN, P_JCATCH, P_HDET, P_CBACK,
 P_WFOOT, P_ZFOOT, P_CW, P_WAVE, P_FSLOPE, P_FSHAPE, P_FHOLD, P_RSRCH, P_NP) = range(50)

_V_REG = 0.5  # mm/s, Coulomb regularisation speed
_U_HYS = 2.0  # mm/s, hysteresis to leave SEARCH for FREE
_TAU_RATE = 3e-4  # s, low-pass of the loading rate


@njit(cache=True)
def _fwd(u, nc, n_load, p):
    """Forward-sliding resistance (mN): Coulomb plus asperity impacts growing as u^2."""
    return p[P_MU_F] * nc * math.tanh(u / _V_REG) + p[P_CIMP] * n_load * u * u


@njit(cache=True)
def _claw(c, x, u, nc, nc0, dt, st, anc, sst, slen, hh, rate, fprev, idx,
          h_draws, s_draws, r_draws, p, hit, lift, urel):
    """Force (mN, + = propulsive) of claw pair ``c`` at ground position ``x``, velocity ``u``."""
    n_load = nc / nc0
    slip = p[P_SLIP]
    if st[c] == ENGAGED:
        delta = anc[c] - x
        if nc <= 0.0 or (delta <= 0.0 and p[P_FHOLD] <= 0.0):
            st[c] = FREE
        else:
            f = p[P_KP] * delta - p[P_CP] * u
            if p[P_FHOLD] <= 0.0 and f < 0.0:
                f = 0.0
            af = abs(f)
            r = (af - fprev[c]) / dt
            if r < 0.0:
                r = 0.0
            rate[c] += (r - rate[c]) * min(1.0, dt / _TAU_RATE)
            fprev[c] = af
            if slip > 0.0:
                cap = hh[c] * n_load * (1.0 + p[P_KAPPA] * math.log(1.0 + rate[c] / p[P_R0]))
            else:
                cap = p[P_HDET] * n_load
            if f < 0.0:
                # pulled forward past its anchor: while its foot still strokes backward
                # (relative to the body) the hooked pin brakes the body up to the forward
                # hold; once the stroke reverses, or beyond that force, it lifts out
                if urel < 0.0 and -f <= p[P_FHOLD] * cap:
                    return f
                st[c] = FREE
            elif f <= cap:
                return f
            else:
                # the asperity gives way: slide backward to the next one
                st[c] = SEARCH
                sst[c] = x
                k = idx[c] % s_draws.shape[0]
                slen[c] = s_draws[k] * slip
                idx[c] += 1
    if st[c] == FREE:
        if u >= 0.0:
            return -_fwd(u, nc, n_load, p)
        # stroke reversal: the pin, which rode forward over the fibres, falls back onto
        # the last one it passed (a ratchet), a shorter search than after a broken hold
        st[c] = SEARCH
        sst[c] = x
        k = idx[c] % s_draws.shape[0]
        slen[c] = s_draws[k] * slip * p[P_RSRCH]
        idx[c] += 1
    # SEARCH
    if u > _U_HYS:
        st[c] = FREE
        return -_fwd(u, nc, n_load, p)
    if slip <= 0.0:
        # claw_slip off: clean anisotropic Coulomb contact. Sliding backward the pin
        # resists with its full (deterministic) strength; it re-seats when it stops.
        if u < -_V_REG:
            return p[P_HDET] * n_load
        st[c] = ENGAGED
        anc[c] = x
        hh[c] = p[P_H0]
        rate[c] = 0.0
        fprev[c] = 0.0
        return 0.0
    if sst[c] - x >= slen[c] and u < 0.0:
        # reached an asperity: a fast pin skips over it, an unloaded pin cannot catch
        k = idx[c] % h_draws.shape[0]
        hit[c] = -u * min(n_load, 2.0)  # the pin strikes the asperity (caught or skipped)
        pc = 1.0 / (1.0 + (-u * slip / p[P_USKIP]) ** 4)
        if lift != 0.0 and p[P_FSLOPE] > 0.0:
            # the foot mode moves the pin tip vertically at ``lift`` while it slides
            # backward at -u: the pin hooks the fibre only if the fibre is steeper than
            # its path (fibre slopes log-logistic: median P_FSLOPE, shape P_FSHAPE)
            pc /= 1.0 + (abs(lift) / (p[P_FSLOPE] * (-u) + 1e-9)) ** p[P_FSHAPE]
        if nc <= p[P_MIN] * nc0 or r_draws[k] > pc:
            sst[c] = x
            slen[c] = s_draws[k] * slip
            idx[c] += 1
        else:
            st[c] = ENGAGED
            anc[c] = x
            hh[c] = p[P_H0] * h_draws[k]
            idx[c] += 1
            rate[c] = 0.0
            fprev[c] = 0.0
            return 0.0
    if u >= 0.0:
        return -_fwd(u, nc, n_load, p)
    au = -u
    return ((p[P_KIN] * p[P_H0] * (1.0 + p[P_KPL] * math.log(1.0 + au / p[P_UREF]))
             * min(1.0, au / _V_REG) + p[P_CBACK] * au * au) * n_load)


@njit(cache=True)
def _stroke(t, om, ph, amp, q0, lsq, lc, cosine, lo_max):
    """Transmission output ``(Lo, dLo/dt, d2Lo/dt2)`` at time ``t`` (mm, mm/s, mm/s^2).

    ``cosine`` = 0: eq. 3 of the input ``amp (1 - cos(w t - ph)) / 2`` (the lab's drive);
    ``cosine`` = 1: a pure cosine of the same peak-to-peak ``lo_max`` (verification drive:
    the two-anchor model's l = A cos wt).
    """
    cs = math.cos(om * t - ph)
    sn = math.sin(om * t - ph)
    if cosine > 0.0:
        return (lo_max * (1.0 - cs) / 2.0, lo_max * om * sn / 2.0,
                lo_max * om * om * cs / 2.0)
    li = amp * (1.0 - cs) / 2.0
    dli = amp * om * sn / 2.0
    ddli = amp * om * om * cs / 2.0
    q = q0 + 2.0 * lc * li - li * li
    if q < 1e-12:
        q = 1e-12
    sq = math.sqrt(q)
    g = lc - li
    return (sq - lsq, g * dli / sq,
            (-dli * dli + g * ddli) / sq - g * g * dli * dli / (q * sq))


@njit(cache=True)
def _coulomb_solve(v, c, fo, b, fp, fm, f_out):
    """Implicit (exact) Coulomb step for rigid contacts.

    Finds the body velocity ``v'`` at the end of the step from
    ``c (v' - v) = fo + sum_j F_j(v')`` where contact ``j`` gives ``+fp[j]`` while it
    slides backward (``v' < b[j]``), ``-fm[j]`` while it slides forward (``v' > b[j]``)
    and any force in ``[-fm[j], fp[j]]`` when it is stationary on the ground
    (``v' = b[j]``: ``b`` is the body velocity that keeps contact ``j`` at rest). The
    right side is monotone in ``v'``, so the solution is unique. Forces go to ``f_out``;
    returns ``v'``. ``c`` = mass / dt (mN s/mm), forces in mN, velocities in mm/s.
    """
    n = b.shape[0]
    order = np.argsort(b)
    tol = 1e-9 * (1.0 + np.max(np.abs(b)))
    k = 0
    while k <= n:
        lower = -1e300 if k == 0 else b[order[k - 1]]
        upper = 1e300 if k == n else b[order[k]]
        tot = fo
        for jj in range(n):
            j = order[jj]
            tot += -fm[j] if jj < k else fp[j]
        vn = v + tot / c
        if lower <= vn <= upper:
            for jj in range(n):
                j = order[jj]
                f_out[j] = -fm[j] if jj < k else fp[j]
            return vn
        if k == n:
            break
        # the group of contacts stationary at b[order[k]]
        bk = b[order[k]]
        kend = k
        while kend + 1 < n and b[order[kend + 1]] - bk <= tol:
            kend += 1
        req = c * (bk - v) - fo
        sp = 0.0
        sm = 0.0
        for jj in range(n):
            j = order[jj]
            if jj < k:
                req += fm[j]
            elif jj > kend:
                req -= fp[j]
            else:
                sp += fp[j]
                sm += fm[j]
        if -sm <= req <= sp:
            for jj in range(n):
                j = order[jj]
                if jj < k:
                    f_out[j] = -fm[j]
                elif jj > kend:
                    f_out[j] = fp[j]
                elif req >= 0.0:
                    f_out[j] = req * fp[j] / sp if sp > 0.0 else 0.0
                else:
                    f_out[j] = req * fm[j] / sm if sm > 0.0 else 0.0
            return bk
        k = kend + 1
    # unreachable for consistent input (monotone); keep the explicit estimate
    for j in range(n):
        f_out[j] = 0.0
    return v + fo / c


@njit(cache=True)
def simulate(p, dt, n_steps, rec_stride, h_draws_f, s_draws_f, r_draws_f, h_draws_r, s_draws_r,
             r_draws_r, wall_s, wall_loss, wall_len):
    """Integrate the robot (semi-implicit Euler, fixed ``dt`` in s) for ``n_steps``.

    Returns arrays sampled every ``rec_stride`` steps (first sample at t = 0):
    ``out`` (n_rec, 11) with columns body x, body v, body z (relative to the resting
    height), front claw x, rear claw x, front claw ground velocity, rear claw ground
    velocity, sensor tension, normal force, front force, rear force; and ``states``
    (n_rec, 2) with the claw contact states.
    """
    n_rec = n_steps // rec_stride + 1
    out = np.full((n_rec, 11), np.nan)
    states = np.zeros((n_rec, 2), dtype=np.int8)
    m = p[P_MASS]
    w = p[P_W]
    kz = p[P_KZ]
    cz = p[P_CZ]
    z_rest = -w / kz
    nc0 = p[P_SHARE] * w
    lsq = p[P_LEFF] * math.sin(p[P_ALPHA0])
    lc = p[P_LEFF] * math.cos(p[P_ALPHA0])
    q0 = lsq * lsq
    st = np.zeros(2, dtype=np.int64)
    anc = np.zeros(2)
    sst = np.zeros(2)
    slen = np.zeros(2)
    hh = np.zeros(2)
    rate = np.zeros(2)
    fprev = np.zeros(2)
    idx_f = np.zeros(2, dtype=np.int64)
    hit = np.zeros(2)
    yf = 0.0
    yfv = 0.0
    x = 0.0
    v = p[P_V0]
    z = z_rest
    vz = 0.0
    wall_i = 0
    rub_until = -1e9
    om = p[P_OMEGA]
    ph = p[P_PHASE]
    amp = p[P_LIMAX]
    wave = p[P_WAVE]
    lo_max = math.sqrt(max(q0 + 2.0 * lc * amp - amp * amp, 1e-12)) - lsq
    rigid = p[P_SLIP] <= 0.0
    cb = np.zeros(3)
    cfp = np.zeros(3)
    cfm = np.zeros(3)
    cf = np.zeros(3)
    for i in range(n_steps + 1):
        t = i * dt
        # transmission output (eq. 3) and its derivatives
        lo, vlo, alo = _stroke(t, om, ph, amp, q0, lsq, lc, wave, lo_max)
        # vertical contact
        if z < 0.0:
            nn = -kz * z - cz * vz
            if nn < 0.0:
                nn = 0.0
        else:
            nn = 0.0
        nc = p[P_SHARE] * nn
        ns = nn - 2.0 * nc
        # folded feet: the pins move ``gain`` times the transmission output
        gn = p[P_GAIN]
        xf = x + p[P_OFFSET] + gn * lo
        xr = x - p[P_OFFSET] - gn * lo
        uf = v + gn * vlo
        ur = v - gn * vlo
        # claw feet: the foot inertia modulates each claw's normal load (antisymmetric)
        # folded-foot vertical mode: deflection y driven by the pin acceleration
        # (y'' + 2 zeta w y' + w^2 y = gain * Lo''); load change = foot mass * w^2 y
        wf = p[P_WFOOT]
        if wf > 0.0:
            yfa = gn * alo - 2.0 * p[P_ZFOOT] * wf * yfv - wf * wf * yf
            yfv += yfa * dt
            yf += yfv * dt
            dn = p[P_RES] * p[P_FOOT] * 1e-6 * wf * wf * yf
        else:
            dn = p[P_RES] * p[P_FOOT] * 1e-6 * gn * alo
        ncf = nc - dn if nc - dn > 0.0 else 0.0
        ncr = nc + dn if nc + dn > 0.0 else 0.0
        if nc <= 0.0:
            ncf = 0.0
            ncr = 0.0
        hit[0] = 0.0
        hit[1] = 0.0
        fs = -p[P_MU_S] * ns * math.tanh(v / _V_REG)
        fd = -p[P_CV] * v
        fw = 0.0
        if wall_i < wall_s.shape[0] and x >= wall_s[wall_i]:
            v *= 1.0 - wall_loss[wall_i]
            rub_until = x + wall_len[wall_i]
            wall_i += 1
        if x < rub_until:
            fw = -p[P_RUBF] * math.tanh(v / _V_REG)
        tension = 0.0
        if p[P_KW] > 0.0:
            dw = x - (p[P_ANCH0] + p[P_ANCHV] * t)
            if dw > 0.0:
                tension = p[P_KW] * dw + p[P_CW] * (v - p[P_ANCHV])
                if tension < 0.0:
                    tension = 0.0
        if rigid:
            # claw_slip off: rigid pins and exact anisotropic Coulomb contacts (the
            # deterministic two-anchor model's bounds): a claw pair holds up to its
            # deterministic strength and slides forward with mu_claw_forward N; the skid
            # is Coulomb. The step is solved implicitly (no regularisation).
            lo_n, _, _ = _stroke(t + dt, om, ph, amp, q0, lsq, lc, wave, lo_max)
            wv = gn * (lo_n - lo) / dt
            cb[0] = -wv
            cb[1] = wv
            cb[2] = 0.0
            cfp[0] = p[P_HDET] * ncf / nc0
            cfp[1] = p[P_HDET] * ncr / nc0
            cfm[0] = p[P_MU_F] * ncf
            cfm[1] = p[P_MU_F] * ncr
            cfp[2] = p[P_MU_S] * ns
            cfm[2] = cfp[2]
            vn = _coulomb_solve(v, m / dt, fd + fw - tension, cb, cfp, cfm, cf)
            ff = cf[0]
            fr = cf[1]
            fs = cf[2]
            for c in range(2):
                tol = 1e-9 * (1.0 + abs(wv))
                st[c] = ENGAGED if abs(vn - cb[c]) <= tol else (SEARCH if vn < cb[c] else FREE)
            kick = 0.0
        else:
            lift = p[P_RES] * yfv  # pin-tip vertical speed from the foot mode (mm/s)
            ff = _claw(0, xf, uf, ncf, nc0, dt, st, anc, sst, slen, hh, rate, fprev, idx_f,
                       h_draws_f, s_draws_f, r_draws_f, p, hit, lift, gn * vlo)
            fr = _claw(1, xr, ur, ncr, nc0, dt, st, anc, sst, slen, hh, rate, fprev, idx_f,
                       h_draws_r, s_draws_r, r_draws_r, p, hit, -lift, -gn * vlo)
            # asperity strikes: a 45-degree pin hitting an asperity at speed |u| redirects
            # part of the foot's momentum upward (vertical kick on the body, ~ |u|)
            kick = hit[0] + hit[1]
        fz = p[P_RES] * (p[P_KV] * (fr - ff) + p[P_INER] * 1e-6 * gn * alo)
        if i % rec_stride == 0:
            k = i // rec_stride
            out[k, 0] = x
            out[k, 1] = v
            out[k, 2] = z - z_rest
            out[k, 3] = xf
            out[k, 4] = xr
            out[k, 5] = uf
            out[k, 6] = ur
            out[k, 7] = tension
            out[k, 8] = nn
            out[k, 9] = ff
            out[k, 10] = fr
            states[k, 0] = st[0]
            states[k, 1] = st[1]
        ax = (ff + fr + fs + fd + fw - tension) / m
        az = (nn - w + fz) / m
        v += ax * dt
        x += v * dt
        vz += az * dt + p[P_RES] * p[P_JCATCH] * kick
        z_old = z
        z += vz * dt
        if z_old >= 0.0 and z < 0.0 and p[P_RES] > 0.0:
            # touchdown after a bounce: the skid edge and pins strike the paper and
            # dissipate forward momentum in proportion to the impact speed
            dv = p[P_MULAND] * (-vz)
            if dv > abs(v):
                dv = abs(v)
            v -= math.copysign(dv, v)
            # the impact shakes the pins off their asperities: they must search again,
            # skidding over the fibres for a longer distance before they can re-seat
            for c in range(2):
                if True:
                    st[c] = SEARCH
                    sst[c] = xf if c == 0 else xr
                    kk = idx_f[c] % s_draws_f.shape[0]
                    sd = s_draws_f[kk] if c == 0 else s_draws_r[kk]
                    slen[c] = sd * p[P_SLIP] + p[P_LSRCH] * (-vz) / 30.0
                    idx_f[c] += 1
    return out, states


def param_vector(p: dict, d: dict, effects: dict, *, frequency_hz: float = 1.0,
                 amplitude: float = 0.0, tunnel: bool = False, wire_stiffness_mN_per_mm: float = 0.0,
                 anchor0_mm: float = 0.0, anchor_speed_mm_s: float = 0.0,
                 v0_mm_s: float = 0.0, cosine_output: bool = False) -> np.ndarray:
    """Kernel parameter vector for one trial (constants ``p``, derived ``d``, ``effects``)."""
    from threep_analysis.lab.transmission import effective_length_mm, rolloff_gain

    g, ph = rolloff_gain(frequency_hz, p, effects["amplitude_rolloff"])
    v = np.zeros(P_NP)
    v[P_MASS] = p["mass_mg"] * 1e-6
    v[P_W] = d["weight_mN"]
    v[P_KZ] = d["vertical_stiffness_mN_per_mm"]
    v[P_CZ] = d["vertical_damping_mN_s_per_mm"]
    v[P_SHARE] = p["claw_load_share"]
    v[P_LEFF] = effective_length_mm(p, effects["transmission_compliance"])
    v[P_ALPHA0] = np.deg2rad(p["alpha0_deg"])
    v[P_LIMAX] = amplitude * float(g) * p["input_swing_um"] * 1e-3
    v[P_OMEGA] = 2 * np.pi * frequency_hz
    v[P_PHASE] = float(ph)
    v[P_OFFSET] = p["claw_offset_mm"]
    v[P_MU_S] = p["mu_skid"]
    v[P_MU_F] = p["mu_claw_forward"]
    v[P_KP] = p["pin_stiffness_mN_per_mm"]
    v[P_CP] = d["pin_damping_mN_s_per_mm"]
    v[P_H0] = p["asperity_strength_mN"]
    v[P_KAPPA] = p["rate_strengthening"]
    v[P_R0] = p["rate_ref_mN_s"]
    v[P_KIN] = p["kinetic_ratio"]
    v[P_KV] = p["pin_vertical_coupling"]
    v[P_MIN] = p["catch_min_load_ratio"]
    v[P_RUBF] = p["wall_rub_force_mN"] if tunnel else 0.0
    v[P_CV] = p["velocity_drag_mN_per_mm_s"] * effects["velocity_drag"]
    v[P_KW] = wire_stiffness_mN_per_mm
    v[P_CW] = 2.0 * p["wire_damping_ratio"] * np.sqrt(wire_stiffness_mN_per_mm * p["mass_mg"] * 1e-6)
    v[P_ANCH0] = anchor0_mm
    v[P_ANCHV] = anchor_speed_mm_s
    v[P_V0] = v0_mm_s
    v[P_WAVE] = 1.0 if cosine_output else 0.0
    v[P_SLIP] = effects["claw_slip"]
    v[P_RES] = effects["body_resonance"]
    v[P_INER] = p["inertial_coupling_mg"]
    v[P_USKIP] = p["catch_skip_speed_mm_s"]
    v[P_UREF] = p["plough_speed_ref_mm_s"]
    v[P_LSRCH] = p["landing_search_mm"]
    v[P_MULAND] = p["landing_friction"]
    v[P_KPL] = p["plough_strengthening"]
    v[P_FOOT] = p["foot_load_coupling_mg"]
    v[P_CIMP] = p["forward_impact_drag_mN_s2_per_mm2"] * min(effects["claw_slip"], 1.0)
    v[P_CBACK] = p["backward_impact_drag_mN_s2_per_mm2"] * min(effects["claw_slip"], 1.0)
    v[P_GAIN] = p["foot_lever_gain"]
    v[P_WFOOT] = 2 * np.pi * p["foot_mode_hz"]
    v[P_ZFOOT] = p["foot_damping_ratio"]
    v[P_JCATCH] = p["catch_kick_ratio"]
    v[P_FSLOPE] = p["fibre_slope_median"]
    v[P_FSHAPE] = p["fibre_slope_shape"]
    v[P_FHOLD] = p["hold_forward_ratio"]
    v[P_RSRCH] = p["reversal_search_ratio"]
    v[P_HDET] = p["asperity_strength_mN"] * (1.0 + p["rate_strengthening"] * np.log1p(
        p["deterministic_rate_mN_s"] / p["rate_ref_mN_s"]))
    return v


def draw_contacts(rng: np.random.Generator, p: dict, slip: float, n: int):
    """Pre-drawn asperity strengths (multipliers of the median) and spacings (mm).

    The lognormal spread and the spacing scale with the ``claw_slip`` strength; with
    strength 0 every asperity has the median strength and is caught at once.
    """
    sig = np.sqrt(np.log1p(p["asperity_strength_cv"] ** 2)) * slip
    h = np.exp(sig * rng.standard_normal(n))
    s = rng.exponential(p["asperity_spacing_mm"], n)
    r = rng.random(n)
    return h, s, r
