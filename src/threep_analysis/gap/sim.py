"""The baseline sim of the gap diagnosis and the machinery that extends it with effects.

Two subsystems, each a forward model with its own calibrated parameters:

- **transmission**: the rigid-link four-bar (eq. 3 with the design link length L and
  alpha0 from dataset.yaml). Bench prediction: output = eq. 3(input) + a per-trial
  offset (the bench records displacements from an arbitrary origin). Sweep prediction:
  half peak-to-peak output = eq. 3(amplitude * Li_max) / 2, flat in frequency (the input
  swings from the rest configuration inward, as in ``model.kinematics``). The rigid
  link has no free parameter besides the offsets.
- **locomotion**: the deterministic two-anchor model (``model.solver.mean_speed_batch``,
  exact event-driven) driven with the claw amplitude A measured from the claw tracks
  (half peak-to-peak of the claw-body distance, median per condition: the drive
  kinematics are an input of the sim, like the drive frequency). Without claw tracks A
  comes from the transmission subsystem's final model (eq. 3 with its effects). Own parameters: F+max/m (``a_plus_mm_s2``)
  and gamma = |F-max|/|F+max| (the chassis resistance, mu- g = gamma a_plus), both
  recalibrated on the training split.

An effect (``gap.effects``) adds a few physical parameters and hooks into one of these
forward models; a :class:`Model` is the baseline plus a list of effects, fitted jointly
on the training split by weighted least squares (multi-start, then ``least_squares``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize

from threep_analysis.gap.observables import Geometry, Observations
from threep_analysis.model.kinematics import output_displacement_mm
from threep_analysis.model.params import PAPER_FORCE_SCALE_HZ, a_plus_from_force_scale
from threep_analysis.model.solver import mean_speed_batch

PAPER_A_PLUS_MM_S2: float = a_plus_from_force_scale(PAPER_FORCE_SCALE_HZ)
"""Paper default F+max/m = 0.89 mm (2 pi 150 Hz)^2."""
PAPER_GAMMA: float = 1.0
"""Paper default |F-max|/|F+max| of the deterministic model."""

N_CYCLES_DET: int = 20
N_WARMUP: int = 30


@dataclass
class LocoInputs:
    """What the locomotion forward model needs per condition (arrays of equal length)."""

    setup: np.ndarray
    amplitude: np.ndarray
    frequency_hz: np.ndarray
    claw_amplitude_mm: np.ndarray | None = None
    """Measured claw stroke amplitude per condition (mm); NaN/None: from the transmission."""
    p_slip: np.ndarray | None = None
    """Measured per-stroke backward-slip probability per condition (claw states); NaN/None:
    the paper's Fig. 9(b) fit (``model.params.ClawSlipModel``)."""
    vertical_excess_mm: np.ndarray | None = None
    """Measured vertical-sd excess over its trend per condition (mm); NaN/None: 0."""


@dataclass
class TransmissionState:
    """Transmission parameters as set by the baseline and its effects."""

    length_ratio: float = 1.0
    corner_hz: float = np.inf
    damping_ratio: float = 0.7

    def gain(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Second-order low-pass |H(f)| of the actuator input (1 when no roll-off)."""
        f = np.asarray(frequency_hz, float)
        if not np.isfinite(self.corner_hz):
            return np.ones_like(f)
        r = f / self.corner_hz
        return 1.0 / np.sqrt((1.0 - r**2) ** 2 + (2.0 * self.damping_ratio * r) ** 2)


def claw_amplitude_mm(geo: Geometry, ts: TransmissionState, amplitude: np.ndarray,
                      frequency_hz: np.ndarray) -> np.ndarray:
    """Claw (output) amplitude A = half peak-to-peak of eq. 3 over the input swing
    [0, amplitude * |H(f)| * Li_max], with the effective link length ratio * L (mm)."""
    li = np.asarray(amplitude, float) * ts.gain(frequency_hz) * geo.input_amplitude_mm
    return 0.5 * output_displacement_mm(li, ts.length_ratio * geo.link_length_mm, geo.alpha0_deg)


@dataclass
class LocoState:
    """Locomotion parameters as set by the baseline and its effects (per-unit-mass forces
    in mm/s^2). Effects add: ``slip`` (beta, scale s: a stroke slips with probability
    clip(s p(f)), p the measured per-stroke slip probability), ``drag_per_s`` (k: extra
    resistance k v), ``factors`` and ``speed_losses`` callables."""

    a_plus_mm_s2: float
    gamma: float
    slip: tuple[float, float, float] | None = None
    drag_per_s: float = 0.0
    engagement_loss_mm: float = 0.0
    factors: list = field(default_factory=list)
    speed_losses: list = field(default_factory=list)


N_CYCLES_STOCHASTIC: int = 300
"""Simulated gait cycles per condition of the stochastic (claw-slip) prediction. With
stratified stroke uniforms (:func:`stroke_uniforms`) the Monte-Carlo sd of a condition's
predicted mean is then a few % of the held-out standard error (measured on
development datasets: median 3-15 %, 100 iid cycles 40-65 %)."""
MC_SEED: int = 12345
_U_CACHE: dict[tuple[int, int, int], np.ndarray] = {}


def stroke_uniforms(n_warmup_strokes: int, n_strokes: int, stream: int = 0,
                    seed: int = MC_SEED) -> np.ndarray:
    """Uniforms deciding each simulated stroke's slip (stroke j slips when u_j < p).

    Warm-up strokes: iid. Measured strokes: stratified (Latin hypercube in one
    dimension): u = (pi_j + V_j) / n with pi a random permutation of 0..n-1 and V iid
    uniform, so the number of slipping strokes in the averaging window is n p to within
    one for every p (no binomial count noise, which dominates the Monte-Carlo error of
    the mean speed when p is near 0 or 1), while the order stays exchangeable (each stroke
    slips with probability p; pairs are dependent only at O(1/n)). ``stream`` selects an
    independent sequence (0: the common random numbers of the fits)."""
    key = (int(n_warmup_strokes), int(n_strokes), int(stream))
    if key not in _U_CACHE:
        rng = np.random.default_rng([int(seed), int(stream)])
        w = rng.random(key[0])
        m = (rng.permutation(key[1]) + rng.random(key[1])) / key[1]
        _U_CACHE[key] = np.concatenate([w, m])
    return _U_CACHE[key]


def loco_speed(geo: Geometry, ts: TransmissionState, ls: LocoState, x: LocoInputs,
               n_cycles_stochastic: int | None = None, stream: int = 0) -> np.ndarray:
    """Mean speed (mm/s) per condition of the two-anchor model with the given states.

    Stochastic slip uses one fixed sequence of uniforms per stroke (common random numbers,
    so the prediction is a deterministic function of the parameters; stratified, see
    :func:`stroke_uniforms`; ``stream`` > 0 gives an independent sequence;
    ``n_cycles_stochastic`` None: :data:`N_CYCLES_STOCHASTIC` at call time): stroke j slips when
    u_j < clip(s p), p the per-stroke slip probability of :func:`slip_probability`. A speed-proportional resistance k v is
    included as a constant resistive acceleration k v_mean per stroke phase, iterated to a
    fixed point (3 passes): thrust bound a_plus - k v, braking bound gamma a_plus + k v.
    """
    f = np.asarray(x.frequency_hz, float)
    A = claw_amplitude_mm(geo, ts, x.amplitude, f)
    if x.claw_amplitude_mm is not None:
        am = np.asarray(x.claw_amplitude_mm, float)
        A = np.where(np.isfinite(am) & (am > 0), am, A)
    A = np.where(np.isfinite(A) & (A > 0), A, 1e-6)
    if ls.engagement_loss_mm > 0:  # claw_slip: lost motion before the claw catches
        A = np.maximum(A - ls.engagement_loss_mm, 0.05 * A)
    ap0 = np.full(f.shape, ls.a_plus_mm_s2)
    am0 = ls.gamma * ap0
    flags = None
    beta = 1.0
    n_cyc = N_CYCLES_DET
    if ls.slip is not None:
        beta, scale = ls.slip
        n_cyc = N_CYCLES_STOCHASTIC if n_cycles_stochastic is None else int(n_cycles_stochastic)
        u = stroke_uniforms(2 * N_WARMUP, 2 * n_cyc, stream)
        p = np.clip(scale * slip_probability(x), 0.0, 1.0)
        flags = u[None, :] < p[:, None]
    v = np.zeros_like(f)
    n_pass = 3 if ls.drag_per_s > 0 else 1
    for _ in range(n_pass):
        r = ls.drag_per_s * np.maximum(v, 0.0)
        ap = np.maximum(ap0 - r, 0.02 * ap0)
        gam = (am0 + r) / ap
        v = mean_speed_batch(A, ap, gam, f, beta=beta, slip_flags=flags, n_cycles=n_cyc,
                             n_warmup=N_WARMUP)
    for fac in ls.factors:
        v = v * fac(x)
    for loss in ls.speed_losses:  # fractional losses that depend on the speed itself
        v = v * (1.0 - loss(x, v))
    return v


def slip_probability(x: LocoInputs) -> np.ndarray:
    """Per-stroke backward-slip probability per condition: the measured one (claw states,
    ``x.p_slip``) where finite, else the paper's Fig. 9(b) fit P_backward / (P_stick +
    P_backward) at the drive frequency (``model.params.ClawSlipModel``)."""
    from threep_analysis.model.params import ClawSlipModel

    f = np.asarray(x.frequency_hz, float)
    prior = np.asarray(ClawSlipModel()(f), float) * np.ones_like(f)
    if x.p_slip is None:
        return prior
    m = np.asarray(x.p_slip, float)
    return np.where(np.isfinite(m), m, prior)


@dataclass
class ParamSpec:
    """Free parameters of a model: names, bounds, starts (all in fitting coordinates)."""

    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    starts: list[np.ndarray]


def fit_least_squares(resid, spec: ParamSpec, max_nfev: int = 200, diff_step: float = 1e-3
                      ) -> tuple[np.ndarray, float]:
    """Minimize ||resid(x)||^2 within bounds from every start; returns (best x, cost).

    Starts are first ranked by their cost; the best three are refined with bounded
    ``scipy.optimize.least_squares`` (trf, finite-difference Jacobian with relative step
    ``diff_step``, which also bridges the small steps of the common-random-number
    stochastic objective)."""
    if not spec.names:
        r = resid(np.zeros(0))
        return np.zeros(0), float(r @ r)
    costs = []
    for s in spec.starts:
        r = resid(np.clip(s, spec.lower, spec.upper))
        costs.append(float(r @ r) if np.all(np.isfinite(r)) else np.inf)
    order = np.argsort(costs)[:3]
    best_x, best_c = np.clip(spec.starts[order[0]], spec.lower, spec.upper), costs[order[0]]
    for i in order:
        x0 = np.clip(spec.starts[i], spec.lower, spec.upper)
        x0 = np.minimum(np.maximum(x0, spec.lower + 1e-9), spec.upper - 1e-9)
        try:
            sol = optimize.least_squares(resid, x0, bounds=(spec.lower, spec.upper),
                                         method="trf", diff_step=diff_step, max_nfev=max_nfev,
                                         x_scale="jac")
        except ValueError:
            continue
        c = float(2.0 * sol.cost)
        if c < best_c:
            best_x, best_c = sol.x, c
    return np.asarray(best_x, float), best_c


def loco_inputs(df: pd.DataFrame) -> LocoInputs:
    """Condition arrays from a table with setup, amplitude, frequency_hz columns (and the
    optional measured ``claw_amplitude_mm``)."""
    def col(name):
        return df[name].to_numpy(float) if name in df.columns else None

    return LocoInputs(df["setup"].to_numpy(str), df["amplitude"].to_numpy(float),
                      df["frequency_hz"].to_numpy(float), col("claw_amplitude_mm"),
                      col("claw_p_slip"), col("vertical_excess_mm"))


def condition_means(loco: pd.DataFrame, value: str = "speed_mm_s") -> pd.DataFrame:
    """Per condition (setup, amplitude, frequency_hz): mean, sd (ddof 1, NaN if n = 1), n,
    and the medians of the measured claw amplitude (mm), per-stroke slip probability and
    vertical-sd excess (mm) when the table has them (inputs of the sim and its effects)."""
    key = ["setup", "amplitude", "frequency_hz"]
    spec = {"mean": (value, "mean"), "sd": (value, "std"), "n": (value, "count")}
    for extra in ("claw_amplitude_mm", "claw_p_slip", "vertical_excess_mm"):
        if extra in loco.columns and extra != value:
            spec[extra] = (extra, "median")
    return loco.groupby(key, sort=True).agg(**spec).reset_index()


def slip_probability_sd_coef(loco: pd.DataFrame) -> float:
    """Trial-to-trial scatter of the measured per-stroke slip probability, as c in
    sd(p) = c sqrt(p (1 - p)) (binomial-like), pooled over the conditions with >= 2 trials
    and 0.02 <= p <= 0.98. 0 without claw states or replicates."""
    if "claw_p_slip" not in loco.columns:
        return 0.0
    g = loco.groupby(["setup", "amplitude", "frequency_hz"])["claw_p_slip"]
    m, v, n = g.mean(), g.var(ddof=1), g.count()
    q = m * (1.0 - m)
    ok = (n >= 2) & np.isfinite(v) & (m >= 0.02) & (m <= 0.98)
    if ok.sum() < 2:
        return 0.0
    w = (n[ok] - 1).to_numpy(float)
    return float(np.sqrt(np.sum(w * (v[ok] / q[ok]).to_numpy(float)) / np.sum(w)))


def noise_model(loco: pd.DataFrame) -> tuple[float, float]:
    """Trial-to-trial speed scatter sigma(v)^2 = s0^2 + (r v)^2 (mm/s, 1), fitted by
    non-negative least squares to the within-condition variances (conditions with >= 2
    trials). Returns (s0, r); with no replicates (0.5 mm/s, 0.01) is returned and the
    caller must say so."""
    c = condition_means(loco)
    c = c[c["n"] >= 2]
    if len(c) < 2:
        return 0.5, 0.01
    X = np.column_stack([np.ones(len(c)), c["mean"].to_numpy(float) ** 2])
    y = c["sd"].to_numpy(float) ** 2
    coef, _ = optimize.nnls(X, y)
    s0 = float(np.sqrt(max(coef[0], 1e-6)))
    r = float(np.sqrt(max(coef[1], 0.0)))
    return max(s0, 1e-3), r


def bench_noise_mm(bench: pd.DataFrame) -> tuple[float, float]:
    """Measurement noise sd (mm) of bench input and output, model-free: from the second
    differences of each trial's time series (sd of the white-noise part = MAD-sd of the
    second difference / sqrt(6)); the smooth drive contributes negligibly at the bench
    sampling rates."""
    out = []
    for col in ("input_mm", "output_mm"):
        d2 = []
        for _, g in bench.sort_values("time_s").groupby("trial"):
            d2.append(np.diff(g[col].to_numpy(float), 2))
        d = np.concatenate(d2) if d2 else np.zeros(1)
        mad = np.median(np.abs(d - np.median(d))) * 1.4826
        out.append(float(max(mad / np.sqrt(6.0), 1e-6)))
    return out[0], out[1]


def transmission_baseline_predict(geo: Geometry, ts: TransmissionState, obs: Observations,
                                  offsets: dict[str, float] | None = None
                                  ) -> tuple[np.ndarray | None, np.ndarray | None, dict[str, float]]:
    """(bench output prediction per sample, sweep amplitude prediction per trial,
    per-trial bench offsets). Offsets are the mean residual per trial when not given."""
    bp = sp = None
    offs: dict[str, float] = dict(offsets or {})
    if obs.bench is not None and not obs.bench.empty:
        lo = output_displacement_mm(obs.bench["input_mm"].to_numpy(float),
                                    ts.length_ratio * geo.link_length_mm, geo.alpha0_deg)
        lo = np.nan_to_num(lo, nan=0.0)
        if offsets is None:
            res = obs.bench["output_mm"].to_numpy(float) - lo
            offs = pd.Series(res).groupby(obs.bench["trial"].to_numpy()).mean().to_dict()
        bp = lo + obs.bench["trial"].map(offs).fillna(0.0).to_numpy(float)
    if obs.sweep is not None and not obs.sweep.empty:
        sp = claw_amplitude_mm(geo, ts, obs.sweep["amplitude"].to_numpy(float),
                               obs.sweep["frequency_hz"].to_numpy(float))
    return bp, sp, offs
