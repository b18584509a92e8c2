"""The effect library: candidate unmodelled effects, each an extension of the sim with a few
physical parameters, and the composite model (sim + effects) in scikit-learn style.

Effects (fitting coordinates in brackets; see docs/gap.md for the physics):

- ``transmission_compliance`` (transmission): effective link L_eff = r L [r]; changes the
  bench output and, through the claw amplitude, the locomotion.
- ``amplitude_rolloff`` (transmission): actuator second-order low-pass with corner f_c
  and damping ratio zeta [log10 f_c, zeta]; output amplitude falls with frequency above
  f_c (and rises towards a resonant peak below it when zeta < 0.71).
- ``claw_slip`` (locomotion): the stochastic model (eqs. 17-19): a propulsion stroke slips
  with probability clip(s p(f)) and then has thrust beta F+max [beta, s]. p is the
  *measured* per-stroke slip probability of the condition (claw states:
  p_backward / (p_stick + p_backward), claws/fractions.csv), as in the paper, which
  parameterized the stochastic model with its measured Fig. 9(b) fits; without claw
  states the paper's fits. s = 1 means the speeds agree with the measured claw states.
  Third parameter: the engagement loss d (mm): a claw slides back by d before it catches
  an asperity at each stroke (below the 35 mm/s tracking threshold at low frequency), so
  the effective claw amplitude is A - d [beta, s, d].
- ``body_resonance`` (locomotion): thrust lost while a vertical body mode lifts the claws:
  speed factor 1 - k e / A with e the measured vertical-sd excess over its trend
  (``observables.vertical_excess_mm``) and A the claw stroke amplitude [k]. The fraction
  of the stroke with the pins lifted grows with the vertical excursion relative to the
  stroke, so the same vertical response costs more at reduced drive amplitude.
- ``wall_contact`` (locomotion): extra resistance in tunnel runs only: fractional speed
  loss c0 + c1 v / (100 mm/s) (constant rubbing plus collisions whose rate and cost grow
  with speed) [c0, c1] (an effective model).
- ``velocity_drag`` (locomotion): resistance k v growing with speed, in the exact solver
  as a constant resistive acceleration k v_mean per phase, iterated to a fixed point
  [log10 k (1/s)].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from threep_analysis.gap import sim
from threep_analysis.gap.observables import Observations

TOLERANCE_REL: float = 0.03
"""Default gap resolution: discrepancies below 3 % of the predicted value (speed, output
amplitude, bench output range) count as no gap (see docs/gap.md, "tolerance")."""


class Effect:
    """Base class of an effect: parameter names, bounds and starting points in fitting
    coordinates, and ``apply`` that modifies the transmission or locomotion state."""

    name: str = ""
    subsystem: str = ""
    names: tuple[str, ...] = ()
    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    null: tuple[float, ...] | None = None
    """Parameters (fitting coordinates) at which the effect does nothing (None: none)."""

    def starts(self, obs: Observations) -> list[np.ndarray]:
        """Starting points (fitting coordinates); may depend on the data design."""
        return [0.5 * (np.asarray(self.lower) + np.asarray(self.upper))]

    def apply(self, x: np.ndarray, ts: sim.TransmissionState | None, ls: sim.LocoState | None) -> None:
        """Modify the states in place with this effect's parameters ``x``."""
        raise NotImplementedError

    def physical(self, x: np.ndarray) -> dict[str, float]:
        """Fitted values in physical units (names carry the units)."""
        return dict(zip(self.names, map(float, x), strict=True))


class TransmissionCompliance(Effect):
    name = "transmission_compliance"
    subsystem = "transmission"
    names = ("length_ratio",)
    lower = (0.2,)
    upper = (1.3,)

    def starts(self, obs):
        return [np.array([v]) for v in (0.5, 0.7, 0.9)]

    def apply(self, x, ts, ls):
        ts.length_ratio = float(x[0])

    def physical(self, x):
        return {"effective_length_ratio": float(x[0])}


class AmplitudeRolloff(Effect):
    """Second-order actuator response with corner f_c and damping ratio zeta, both fitted:
    the amplitude falls above f_c and, for zeta < 0.71, first rises towards a resonant
    peak below it (a lightly damped bimorph)."""

    name = "amplitude_rolloff"
    subsystem = "transmission"
    names = ("log10_corner_hz", "damping_ratio")
    lower = (1.5, 0.2)
    upper = (4.0, 1.5)

    def starts(self, obs):
        return [np.array([c, z]) for c in (2.2, 2.6, 3.2) for z in (0.5, 0.7, 1.0)]

    def apply(self, x, ts, ls):
        ts.corner_hz = float(10 ** x[0])
        ts.damping_ratio = float(x[1])

    def physical(self, x):
        return {"corner_hz": float(10 ** x[0]), "damping_ratio": float(x[1])}


class ClawSlip(Effect):
    name = "claw_slip"
    subsystem = "locomotion"
    names = ("beta", "slip_scale", "engagement_loss_mm")
    lower = (0.0, 0.3, 0.0)
    upper = (1.0, 3.0, 0.5)

    null = (1.0, 1.0, 0.0)

    def starts(self, obs):
        return [np.array(s) for s in ((0.1, 1.0, 0.0), (0.3, 1.0, 0.05), (0.6, 1.0, 0.0),
                                      (0.2, 0.6, 0.1), (0.2, 1.6, 0.1))]

    def apply(self, x, ts, ls):
        ls.slip = (float(x[0]), float(x[1]))
        ls.engagement_loss_mm = float(x[2])

    def physical(self, x):
        return {"beta": float(x[0]), "slip_probability_scale": float(x[1]),
                "engagement_loss_mm": float(x[2])}


MIN_LOAD_FRACTION: float = 0.05
"""Floor of the claw-engagement factor of ``body_resonance`` (the thrust never vanishes)."""


class BodyResonance(Effect):
    name = "body_resonance"
    subsystem = "locomotion"
    names = ("loss_per_excess_over_amplitude",)
    lower = (0.0,)
    upper = (20.0,)

    null = (0.0,)

    def starts(self, obs):
        return [np.array([v]) for v in (0.3, 1.0, 3.0)]

    def apply(self, x, ts, ls):
        k = float(x[0])

        def factor(c):
            e = np.nan_to_num(np.asarray(c.vertical_excess_mm, float), nan=0.0) \
                if c.vertical_excess_mm is not None else np.zeros(np.shape(c.frequency_hz))
            a = np.asarray(c.claw_amplitude_mm, float) if c.claw_amplitude_mm is not None \
                else np.full(np.shape(e), np.nan)
            a = np.where(np.isfinite(a) & (a > 0), a, 1.0)
            return np.maximum(1.0 - k * e / a, MIN_LOAD_FRACTION)

        ls.factors.append(factor)

    def physical(self, x):
        return {"loss_per_excess_over_amplitude": float(x[0])}


class WallContact(Effect):
    name = "wall_contact"
    subsystem = "locomotion"
    names = ("loss_const", "loss_per_100mm_s")
    lower = (-0.1, -0.05)
    upper = (0.6, 0.3)

    null = (0.0, 0.0)

    def starts(self, obs):
        return [np.array(v) for v in ((0.0, 0.0), (0.02, 0.01), (0.1, 0.0))]

    def apply(self, x, ts, ls):
        c0, c1 = float(x[0]), float(x[1])
        ls.speed_losses.append(lambda cc, v: np.where(cc.setup == "tunnel", c0 + c1 * v / 100.0, 0.0))

    def physical(self, x):
        return {"tunnel_loss_const": float(x[0]), "tunnel_loss_per_100mm_s": float(x[1])}


class VelocityDrag(Effect):
    name = "velocity_drag"
    subsystem = "locomotion"
    names = ("log10_k_per_s",)
    lower = (-1.0, )
    upper = (3.5,)

    null = (-9.0,)

    def starts(self, obs):
        return [np.array([v]) for v in (0.0, 1.0, 2.0)]

    def apply(self, x, ts, ls):
        ls.drag_per_s = float(10 ** x[0])

    def physical(self, x):
        return {"drag_k_per_s": float(10 ** x[0])}


LIBRARY: dict[str, type[Effect]] = {c.name: c for c in (
    TransmissionCompliance, AmplitudeRolloff, ClawSlip, BodyResonance, WallContact, VelocityDrag)}
"""All candidate effects by name."""
TRANSMISSION_EFFECTS = ("transmission_compliance", "amplitude_rolloff")
LOCOMOTION_EFFECTS = ("claw_slip", "body_resonance", "wall_contact", "velocity_drag")


def make_effects(names: Sequence[str]) -> list[Effect]:
    """Effect instances by name (unknown names raise ``ValueError``)."""
    bad = [n for n in names if n not in LIBRARY]
    if bad:
        raise ValueError(f"unknown effect(s) {bad}; known: {sorted(LIBRARY)}")
    return [LIBRARY[n]() for n in names]


# --------------------------------------------------------------------------------------
# composite models


@dataclass
class FitResult:
    theta: np.ndarray
    cost: float


class TransmissionModel:
    """Rigid-link transmission + transmission effects (scikit-learn style).

    ``fit(obs_train)`` fits the effects' parameters on the training bench samples and sweep
    trials (weighted LS; each observable's squared residuals divided by its noise variance
    plus (tolerance * scale)^2 and by its number of points, so the bench's many samples do
    not drown the sweep); ``predict(obs)`` returns (bench output per sample, sweep
    amplitude per trial); ``score(obs)`` the held-out statistic (see :meth:`statistic`).
    Fitted: ``theta_``, ``params_``, ``offsets_`` (per bench trial, mm), ``noise_``.
    """

    subsystem = "transmission"

    def __init__(self, effects: Sequence[str] = (), tolerance_rel: float = TOLERANCE_REL) -> None:
        self.effects = tuple(effects)
        self.tolerance_rel = tolerance_rel

    def _effects(self) -> list[Effect]:
        return make_effects(self.effects)

    def state(self, theta: np.ndarray | None = None) -> sim.TransmissionState:
        """Transmission state for parameters ``theta`` (default: the fitted ones)."""
        th = self.theta_ if theta is None else theta
        ts = sim.TransmissionState()
        i = 0
        for e in self._effects():
            k = len(e.names)
            e.apply(th[i:i + k], ts, None)
            i += k
        return ts

    def set_noise(self, obs: Observations) -> TransmissionModel:
        """Estimate the noise levels (model-free) from ``obs``; call before ``fit``."""
        nb = sim.bench_noise_mm(obs.bench) if obs.bench is not None and not obs.bench.empty else (1e-3, 1e-3)
        ss = 1e-3
        if obs.sweep is not None and len(obs.sweep) >= 3:
            a = obs.sweep.sort_values("frequency_hz")["amplitude_mm"].to_numpy(float)
            d = np.diff(a)
            ss = float(max(np.median(np.abs(d - np.median(d))) * 1.4826 / np.sqrt(2), 1e-5))
        scale_b = float(np.ptp(obs.bench["output_mm"])) if obs.bench is not None and not obs.bench.empty else 1.0
        scale_s = float(np.mean(obs.sweep["amplitude_mm"])) if obs.sweep is not None and not obs.sweep.empty else 1.0
        self.noise_ = {"bench_input_mm": nb[0], "bench_output_mm": nb[1], "sweep_mm": ss,
                       "bench_scale_mm": scale_b, "sweep_scale_mm": scale_s}
        return self

    def _sig(self, tol: float | None = None) -> tuple[float, float]:
        t = self.tolerance_rel if tol is None else tol
        n = self.noise_
        sb = np.sqrt(n["bench_output_mm"] ** 2 + n["bench_input_mm"] ** 2 + (t * n["bench_scale_mm"]) ** 2)
        ss = np.sqrt(n["sweep_mm"] ** 2 + (t * n["sweep_scale_mm"]) ** 2)
        return float(sb), float(ss)

    def residuals(self, theta: np.ndarray, obs: Observations, offsets: dict | None = None,
                  tol: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Standardized residuals (bench samples, sweep trials) at ``theta``."""
        bp, sp, _ = sim.transmission_baseline_predict(obs.geometry, self.state(theta), obs, offsets)
        sb, ss = self._sig(tol)
        rb = np.zeros(0) if bp is None else (obs.bench["output_mm"].to_numpy(float) - bp) / sb
        rs = np.zeros(0) if sp is None else (obs.sweep["amplitude_mm"].to_numpy(float) - sp) / ss
        return rb, rs

    def fit(self, obs: Observations, start: np.ndarray | None = None, max_nfev: int = 100
            ) -> TransmissionModel:
        """Fit on ``obs`` (training split). ``start`` warm-starts (bootstrap refits)."""
        if not hasattr(self, "noise_"):
            self.set_noise(obs)
        effs = self._effects()
        names = [f"{e.name}.{n}" for e in effs for n in e.names]
        lo = np.array([v for e in effs for v in e.lower], float)
        hi = np.array([v for e in effs for v in e.upper], float)
        if start is not None:
            starts = [np.asarray(start, float)]
        else:
            per = [e.starts(obs) for e in effs]
            starts = [np.concatenate(c) for c in _product(per)] if per else [np.zeros(0)]

        def resid(th):
            rb, rs = self.residuals(th, obs)
            return np.concatenate([rb / np.sqrt(max(rb.size, 1)), rs / np.sqrt(max(rs.size, 1))])

        th, cost = sim.fit_least_squares(resid, sim.ParamSpec(names, lo, hi, starts), max_nfev)
        self.theta_ = th
        self.param_names_ = names
        self.cost_ = cost
        _, _, self.offsets_ = sim.transmission_baseline_predict(obs.geometry, self.state(th), obs)
        self.params_ = self.physical()
        return self

    def physical(self) -> dict[str, dict[str, float]]:
        out, i = {}, 0
        for e in self._effects():
            k = len(e.names)
            out[e.name] = e.physical(self.theta_[i:i + k])
            i += k
        return out

    def predict(self, obs: Observations) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(bench output per sample of ``obs``, sweep amplitude per trial of ``obs``), mm.
        Bench offsets: the fitted per-trial offsets (trials fitted on train)."""
        bp, sp, _ = sim.transmission_baseline_predict(obs.geometry, self.state(), obs, self.offsets_)
        return bp, sp

    def statistic(self, obs: Observations, tol: float | None = None) -> dict[str, float]:
        """Held-out statistic: T = mean squared standardized residual of the bench plus
        that of the sweep (each observable weighted equally), ``chi2`` = the sum of the
        squared standardized residuals (the scale of absolute changes, as the locomotion
        statistic's T), and RMSEs in mm."""
        rb, rs = self.residuals(self.theta_, obs, self.offsets_, tol)
        sb, ss = self._sig(tol)
        t = (float(np.mean(rb**2)) if rb.size else 0.0) + (float(np.mean(rs**2)) if rs.size else 0.0)
        return {"T": t, "chi2": float(np.sum(rb**2) + np.sum(rs**2)),
                "bench_rmse_mm": float(np.sqrt(np.mean((rb * sb) ** 2))) if rb.size else float("nan"),
                "sweep_rmse_mm": float(np.sqrt(np.mean((rs * ss) ** 2))) if rs.size else float("nan"),
                "n_bench": int(rb.size), "n_sweep": int(rs.size)}

    def score(self, obs: Observations) -> float:
        """Held-out score: sqrt(T) (standardized RMS; lower is better)."""
        return float(np.sqrt(self.statistic(obs)["T"]))


DISCREPANCY_LENGTH_HZ: float = 30.0
"""Correlation length (Hz) of the declared sim discrepancy (see :func:`discrepancy_cov`)."""
NUGGET_FRACTION: float = 1.0 / 3.0
"""Independent (per-condition) part of the declared discrepancy, as a fraction of the
tolerance (1 % of speed at the default 3 %): without it the smooth kernel is nearly
singular and sub-percent wiggles would be called significant."""


def discrepancy_cov(cond: pd.DataFrame, scale: np.ndarray, tol: float,
                    length_hz: float = DISCREPANCY_LENGTH_HZ,
                    nugget_fraction: float = NUGGET_FRACTION) -> np.ndarray:
    """Covariance of the declared sim discrepancy between conditions (mm/s)^2.

    The reduced-order sim is trusted to ``tol`` (relative) in speed, with a discrepancy
    that is (i) smooth in frequency (squared-exponential, correlation length
    ``length_hz``), (ii) the same for every setup at the same drive (amplitude and
    frequency; the setups differ only by what the setup does to the robot), and (iii)
    independent between drive amplitudes. ``scale`` is the speed that sets each
    condition's size (mm/s). Setup-specific or narrow-band structure is therefore
    never absorbed by the tolerance beyond an independent per-condition part of
    ``nugget_fraction * tol``; smooth, common structure below ``tol`` is."""
    f = cond["frequency_hz"].to_numpy(float)
    a = cond["amplitude"].to_numpy(float)
    k = np.exp(-0.5 * ((f[:, None] - f[None, :]) / length_hz) ** 2) * np.isclose(a[:, None], a[None, :])
    sc = np.asarray(scale, float)
    c = (tol**2) * k * np.outer(sc, sc)
    c[np.diag_indices_from(c)] += (nugget_fraction * tol * sc) ** 2
    return c


class LocomotionModel:
    """Deterministic two-anchor sim + locomotion effects (scikit-learn style).

    The claw amplitude comes from a fixed, already fitted transmission state ``ts``.
    Parameters: log10 F+max/m (mm/s^2), log10 gamma, then the effects'. ``fit(obs_train)``
    is weighted least squares on the training condition means with variances
    noise(v)^2 / n + (tol v)^2 (trial noise from ``sim.noise_model``); the held-out
    statistic uses the full covariance with :func:`discrepancy_cov`; fitted ``theta_``, ``params_``, ``noise_``; ``predict_conditions``
    gives the mean speed (mm/s) per condition; ``score`` the held-out standardized RMS.
    """

    subsystem = "locomotion"

    def __init__(self, effects: Sequence[str] = (), ts: sim.TransmissionState | None = None,
                 tolerance_rel: float = TOLERANCE_REL, fixed_base: tuple[float, float] | None = None
                 ) -> None:
        self.effects = tuple(effects)
        self.ts = ts or sim.TransmissionState()
        self.tolerance_rel = tolerance_rel
        self.fixed_base = fixed_base

    def _effects(self) -> list[Effect]:
        return make_effects(self.effects)

    def state(self, theta: np.ndarray | None = None) -> sim.LocoState:
        th = self.theta_ if theta is None else theta
        if self.fixed_base is not None:
            ap, g, i = self.fixed_base[0], self.fixed_base[1], 0
        else:
            ap, g, i = 10 ** th[0], 10 ** th[1], 2
        ls = sim.LocoState(a_plus_mm_s2=float(ap), gamma=float(g))
        for e in self._effects():
            k = len(e.names)
            e.apply(th[i:i + k], None, ls)
            i += k
        return ls

    def predict_conditions(self, cond: pd.DataFrame, geo, theta: np.ndarray | None = None,
                           mc: tuple[int, int] | None = None) -> np.ndarray:
        """Mean speed (mm/s) for each row (setup, amplitude, frequency_hz) of ``cond``.
        ``mc`` = (stream, n_cycles) evaluates a stochastic model with an independent
        stroke sequence and more cycles (default: the fits' common random numbers)."""
        kw = {} if mc is None else {"stream": int(mc[0]), "n_cycles_stochastic": int(mc[1])}
        return sim.loco_speed(geo, self.ts, self.state(theta), sim.loco_inputs(cond), **kw)

    def cov(self, cond: pd.DataFrame, tol: float | None = None) -> np.ndarray:
        """Covariance of condition means about the model (noise + declared discrepancy),
        scaled by the measured condition means."""
        t = self.tolerance_rel if tol is None else tol
        s0, r = self.noise_
        y = np.abs(cond["mean"].to_numpy(float))
        n = cond["n"].to_numpy(float)
        c = discrepancy_cov(cond, y, t)
        c[np.diag_indices_from(c)] += (s0**2 + (r * y) ** 2) / n + 1e-12
        return c

    def input_sd(self, cond: pd.DataFrame, geo) -> np.ndarray:
        """Standard deviation (mm/s) of each condition's predicted mean speed that comes from
        the sampling error of its measured slip-probability input (claw-slip models only;
        zeros otherwise): |dv/dp| c sqrt(p (1 - p) / n), with dv/dp a central difference at
        the fitted parameters and c the training trials' pooled slip-probability scatter
        (:func:`sim.slip_probability_sd_coef`). Near p = 1 the prediction depends on 1 - p,
        so an input error of 0.01 moves it by several % (errors in variables)."""
        c = float(getattr(self, "p_sd_coef_", 0.0))
        if c <= 0 or self.state().slip is None or "claw_p_slip" not in cond.columns:
            return np.zeros(len(cond))
        p = cond["claw_p_slip"].to_numpy(float)
        ok = np.isfinite(p)
        if not ok.any():
            return np.zeros(len(cond))
        eps = 0.01
        hi, lo = np.clip(p + eps, 0.0, 1.0), np.clip(p - eps, 0.0, 1.0)  # NaN stays NaN
        vh = self.predict_conditions(cond.assign(claw_p_slip=hi), geo)
        vl = self.predict_conditions(cond.assign(claw_p_slip=lo), geo)
        dvdp = np.divide(vh - vl, hi - lo, out=np.zeros(len(cond)), where=ok & (hi > lo))
        pc = np.clip(p, 0.0, 1.0)
        q = np.where(ok, pc * (1.0 - pc), 0.0)
        return np.abs(dvdp) * c * np.sqrt(q / cond["n"].to_numpy(float))

    def _whitener(self, cond: pd.DataFrame, tol: float | None = None,
                  extra_var: np.ndarray | None = None) -> np.ndarray:
        """Cholesky factor of :meth:`cov`, plus ``extra_var`` (mm/s)^2 on its diagonal."""
        from scipy.linalg import cholesky

        c = self.cov(cond, tol)
        if extra_var is not None:
            c[np.diag_indices_from(c)] += extra_var
        return cholesky(c, lower=True)

    def fit(self, obs: Observations, start: np.ndarray | None = None, max_nfev: int = 40,
            noise: tuple[float, float] | None = None, warm: LocomotionModel | None = None
            ) -> LocomotionModel:
        """Fit on the training trials of ``obs``. ``start`` warm-starts (bootstrap refits);
        ``warm`` is a fitted model whose effects are a prefix of this one's: its parameters,
        extended by each start of the added effects, join the multi-start (forward
        selection), so a combination is never fitted worse than its parent."""

        self.noise_ = noise if noise is not None else sim.noise_model(obs.loco)
        self.p_sd_coef_ = sim.slip_probability_sd_coef(obs.loco)
        cond = sim.condition_means(obs.loco)
        y = cond["mean"].to_numpy(float)
        # fit with per-condition weights (noise/n + (tol y)^2, uncorrelated): a consistent,
        # robust estimate. The correlated declared discrepancy is used only in the held-out
        # statistic and the test: under GLS with it, smooth offsets of several tol become
        # cheaper than narrow features and the fit drifts (measured on a seed-12 dataset).
        sig = np.sqrt(np.diag(self.cov(cond)))
        effs = self._effects()
        base_names = [] if self.fixed_base is not None else ["log10_a_plus_mm_s2", "log10_gamma"]
        names = base_names + [f"{e.name}.{k}" for e in effs for k in e.names]
        lo = np.array(([] if self.fixed_base else [2.5, -2.0]) + [v for e in effs for v in e.lower])
        hi = np.array(([] if self.fixed_base else [6.5, 1.0]) + [v for e in effs for v in e.upper])
        geo = obs.geometry

        def resid(th):
            return (y - self.predict_conditions(cond, geo, th)) / sig

        if start is not None:
            starts = [np.asarray(start, float)]
        else:
            base = [np.zeros(0)] if self.fixed_base else [
                np.array([a, g]) for a in np.linspace(3.0, 6.0, 7) for g in (-1.0, -0.5, 0.0, 0.5)]
            if effs and not self.fixed_base:
                plain = LocomotionModel((), self.ts, self.tolerance_rel)
                plain.noise_ = self.noise_
                bc = [float(np.sum(((y - plain.predict_conditions(cond, geo, b)) / sig) ** 2))
                      for b in base]
                base = [base[i] for i in np.argsort(bc)[:2]]
            if effs and not self.fixed_base:
                # the stochastic / loss effects trade off against the thrust scale: also
                # start each effect from every base grid point ranked best for it alone
                base = base + [b for b in _rank_base(self, cond, geo, sig, y) if
                               not any(np.array_equal(b, x) for x in base)]
            starts = [np.concatenate(c) for c in _product([base] + [e.starts(obs) for e in effs])]
            if warm is not None and tuple(warm.effects) == self.effects[:len(warm.effects)]:
                rest = [e.starts(obs) for e in effs[len(warm.effects):]]
                starts = [np.concatenate((warm.theta_, *c)) for c in _product(rest)] + starts
        th, cost = sim.fit_least_squares(resid, sim.ParamSpec(names, lo, hi, starts), max_nfev,
                                         diff_step=2e-3)
        self.theta_ = th
        self.param_names_ = names
        self.cost_ = cost
        self.params_ = self.physical()
        return self

    def without(self, name: str) -> np.ndarray:
        """Fitted parameters with effect ``name`` switched off (its ``null`` values)."""
        th = np.array(self.theta_, float)
        i = 0 if self.fixed_base is not None else 2
        for e in self._effects():
            k = len(e.names)
            if e.name == name and e.null is not None:
                th[i:i + k] = e.null
            i += k
        return th

    def physical(self) -> dict[str, dict[str, float]]:
        th = self.theta_
        if self.fixed_base is not None:
            out = {"sim": {"a_plus_mm_s2": self.fixed_base[0], "gamma": self.fixed_base[1]}}
            i = 0
        else:
            out = {"sim": {"a_plus_mm_s2": float(10 ** th[0]), "gamma": float(10 ** th[1])}}
            i = 2
        for e in self._effects():
            k = len(e.names)
            out[e.name] = e.physical(th[i:i + k])
            i += k
        return out

    def statistic(self, obs: Observations, tol: float | None = None) -> dict[str, float]:
        """Held-out statistic over conditions: T = r' Sigma^-1 r with r the residuals of the
        condition means and Sigma = noise/n + declared discrepancy (:meth:`cov`; ``tol`` =
        0 gives the strict statistic, without the discrepancy; ``chi2`` = T, a sum already) + the
        variance that the sampling error of a claw-slip model's measured slip-probability
        inputs puts on its predictions (:meth:`input_sd`, on the diagonal), plus the
        unweighted RMSE (mm/s) of the condition means (the speed-vs-frequency gap metric)."""
        return self.statistics(obs, (tol,))[0]

    def statistics(self, obs: Observations, tols: Sequence[float | None]) -> list[dict[str, float]]:
        """:meth:`statistic` for each tolerance in ``tols`` (e.g. ``(None, 0.0)`` for the
        statistic and its strict version), sharing the prediction and the input errors."""
        from scipy.linalg import solve_triangular

        cond = sim.condition_means(obs.loco)
        p = self.predict_conditions(cond, obs.geometry)
        y = cond["mean"].to_numpy(float)
        extra = self.input_sd(cond, obs.geometry) ** 2  # the inputs' own sampling error
        rmse = float(np.sqrt(np.mean((y - p) ** 2))) if len(y) else float("nan")
        out = []
        for tol in tols:
            w = solve_triangular(self._whitener(cond, tol, extra), y - p, lower=True)
            out.append({"T": float(w @ w), "chi2": float(w @ w), "n_conditions": int(len(y)),
                        "rmse_mm_s": rmse})
        return out

    def score(self, obs: Observations) -> float:
        """Held-out score sqrt(T / n_conditions) (standardized RMS; lower is better)."""
        s = self.statistic(obs)
        return float(np.sqrt(s["T"] / max(s["n_conditions"], 1)))


def _rank_base(model: LocomotionModel, cond: pd.DataFrame, geo, sig: np.ndarray, y: np.ndarray,
               n: int = 2) -> list[np.ndarray]:
    """The ``n`` base grid points (log10 a_plus, log10 gamma) with the lowest cost when the
    model's effects sit at their first start (coarse multi-start for effects that trade
    off against the thrust scale)."""
    effs = model._effects()
    mid = np.concatenate([e.starts(None)[0] for e in effs]) if effs else np.zeros(0)
    grid = [np.array([a, g]) for a in np.linspace(3.0, 6.0, 7) for g in (-1.0, -0.5, 0.0, 0.5)]
    cost = []
    for b in grid:
        r = (y - model.predict_conditions(cond, geo, np.concatenate([b, mid]))) / sig
        cost.append(float(r @ r) if np.all(np.isfinite(r)) else np.inf)
    return [grid[i] for i in np.argsort(cost)[:n]]


def _product(lists: list[list[np.ndarray]]) -> list[tuple[np.ndarray, ...]]:
    out: list[tuple[np.ndarray, ...]] = [()]
    for lst in lists:
        out = [o + (x,) for o in out for x in lst]
    return out
