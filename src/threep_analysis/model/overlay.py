"""Model overlays of Fig. 8(a): fit the stochastic model to one measured condition and
predict the others without refitting.

What is fitted, and why (see docs/model.md):

- ``force_scale_hz`` f_c, with F+max/m = A_full (2 pi f_c)^2: sets the frequency where
  the sticking claw starts to slip backward, i.e. where the curve leaves the no-slip
  line 4 A f.
- ``gamma`` = |F-max| / |F+max|: the braking bound; it controls forward glide and the
  slope of the high-frequency branch.
- ``beta`` = F+max,low / F+max,high: the thrust left to a slipping claw; with the
  measured slip probability it sets the onset, depth and length of the plateau.

Held fixed from measurements: the claw amplitude A (``amplitude_mm_full``; scaled for
other drive amplitudes with eq. 3) and the per-stroke slip probability from the claw-state
fit. F+max is a claw property, so the same value is used at every drive amplitude.
The fit is least squares on condition means weighted by the number of trials n (the
trial-level least-squares estimate for a model of the mean). The model is evaluated with
common random numbers (one fixed slip-draw sequence), which makes the objective a
deterministic, continuous function of the parameters: a coarse grid search, then bounded
Nelder-Mead.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize

from threep_analysis.atomic import write_csv, write_json
from threep_analysis.io.errors import DataError
from threep_analysis.model.kinematics import (
    ALPHA0_DEG,
    EFFECTIVE_LENGTH_RATIO,
    INPUT_AMPLITUDE_MM,
    LINK_LENGTH_MM,
    output_amplitude_ratio,
)
from threep_analysis.model.params import (
    PAPER_FORCE_SCALE_HZ,
    ClawSlipModel,
    a_plus_from_force_scale,
)
from threep_analysis.model.solver import mean_speed_batch

REQUIRED_COLUMNS: tuple[str, ...] = ("setup", "amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n")
FREE_PARAMETERS: tuple[str, ...] = ("force_scale_hz", "gamma", "beta")
DEFAULT_INITIAL: dict[str, float] = {"force_scale_hz": PAPER_FORCE_SCALE_HZ, "gamma": 1.0, "beta": 0.3}
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "force_scale_hz": (40.0, 600.0), "gamma": (0.0, 1.0), "beta": (0.02, 1.0)}
_GRID_SIZE: dict[str, int] = {"force_scale_hz": 15, "gamma": 6, "beta": 8}
CI_STEP_REL: float = 0.02
"""Finite-difference step of the CI's Jacobian, as a fraction of each parameter's bound span."""
AT_BOUND_REL: float = 1e-3
"""A fitted parameter within this fraction of its bound span from a bound is "at its bound"."""
CI_METHOD: str = (
    "approximate 95 % CI: Gauss-Newton covariance s^2 (J' W J)^-1 of the weighted LS fit "
    "(J by finite differences on the fixed slip draws, one-sided at a bound; s^2 = weighted "
    "RSS / (K - p), so lack of fit widens it), estimate +- 1.96 se clipped to the bounds; "
    "a parameter at its bound is not a free minimum and its interval is one-sided")


def _fit_ci(predict: Any, x: np.ndarray, free: Sequence[str], bnds: Mapping[str, tuple[float, float]],
            w: np.ndarray, y: np.ndarray) -> tuple[dict[str, list[float]], list[str]]:
    """Approximate 95 % CIs of the fitted parameters (see ``CI_METHOD``) and the names of
    those at a bound. ``predict`` maps a (P, p) array of parameter sets to (P, K) speeds."""
    p, k = len(free), len(y)
    lo = np.array([bnds[n][0] for n in free])
    hi = np.array([bnds[n][1] for n in free])
    span = hi - lo
    at_lo = x - lo <= AT_BOUND_REL * span
    at_hi = hi - x <= AT_BOUND_REL * span
    at_bound = [n for j, n in enumerate(free) if at_lo[j] or at_hi[j]]
    if k <= p:
        return {n: [float("nan"), float("nan")] for n in free}, at_bound
    h = CI_STEP_REL * span
    plus = np.where(at_hi, x, np.minimum(x + h, hi))
    minus = np.where(at_lo, x, np.maximum(x - h, lo))
    rows = []
    for j in range(p):
        a, b = x.copy(), x.copy()
        a[j], b[j] = plus[j], minus[j]
        rows += [a, b]
    pred = predict(np.vstack([x[None, :], *[r[None, :] for r in rows]]))
    jac = np.stack([(pred[1 + 2 * j] - pred[2 + 2 * j]) / (plus[j] - minus[j]) for j in range(p)],
                   axis=1)  # (K, p)
    s2 = float(np.sum(w * (pred[0] - y) ** 2)) / (k - p)
    try:
        cov = s2 * np.linalg.inv(jac.T @ (w[:, None] * jac))
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full(p, np.nan)
    ci = {}
    for j, n in enumerate(free):
        if not np.isfinite(se[j]):
            ci[n] = [float("nan"), float("nan")]
            continue
        ci[n] = [float(max(x[j] - 1.96 * se[j], lo[j])), float(min(x[j] + 1.96 * se[j], hi[j]))]
    return ci, at_bound


@dataclass
class OverlayResult:
    """Fitted overlay.

    ``params``: fitted and fixed model parameters, objective and settings (JSON-ready).
    ``fit``: rows of the fitted condition; ``prediction``: all other conditions. Both
    have the input columns plus ``model_amplitude_mm``, ``model_speed_mm_s``,
    ``model_sd_mm_s`` (sd over seeds), ``residual_mm_s`` (measured - model) and
    ``std_residual`` (residual / (sd / sqrt n), NaN when sd or n is missing).
    ``curves``: model speed on a fine frequency grid for every condition (dashed lines).
    """

    params: dict[str, Any]
    fit: pd.DataFrame
    prediction: pd.DataFrame
    curves: pd.DataFrame = field(default_factory=pd.DataFrame)


CURVE_STEP_HZ: float = 2.5
"""Frequency step (Hz) of the overlay's dashed-line curves (at most 400 points)."""


def curve_grid_hz(frequencies_hz: Sequence[float] | pd.Series) -> np.ndarray:
    """Curve frequencies (Hz) from the lowest to the highest measured frequency in steps
    of :data:`CURVE_STEP_HZ` (coarser when that would exceed 400 points), ending exactly
    at the highest (the paper's 10-250 Hz gives 10, 12.5, ..., 250)."""
    f = np.asarray(frequencies_hz, float)
    f = f[np.isfinite(f) & (f > 0)]
    if f.size == 0:
        return np.zeros(0)
    lo, hi = float(f.min()), float(f.max())
    n = max(int(np.ceil((hi - lo) / CURVE_STEP_HZ - 1e-9)), 1)
    n = min(n, 399)
    step = (hi - lo) / n if hi > lo else 0.0
    grid = lo + step * np.arange(n + 1)
    grid[-1] = hi
    return np.unique(grid)


def _validate(speed_table: pd.DataFrame, source: str) -> pd.DataFrame:
    missing = [c for c in REQUIRED_COLUMNS if c not in speed_table.columns]
    if missing:
        raise DataError(f"{source}: missing column(s) {missing}; expected {list(REQUIRED_COLUMNS)}")
    df = speed_table.loc[:, list(REQUIRED_COLUMNS)].copy().reset_index(drop=True)
    problems = []
    for col in ("amplitude", "frequency_hz", "mean_speed_mm_s", "sd_mm_s", "n"):
        vals = pd.to_numeric(df[col], errors="coerce")
        bad = vals.isna() & df[col].notna()
        for i in np.flatnonzero(bad.to_numpy()):
            problems.append(f"{source}: row {i}, column {col}: not a number ({df[col].iloc[i]!r})")
        df[col] = vals.astype(float)
    for col, cond, what in (("frequency_hz", lambda v: v > 0, "must be > 0"),
                            ("amplitude", lambda v: (v > 0) & (v <= 1), "must be in (0, 1]"),
                            ("mean_speed_mm_s", np.isfinite, "must be finite")):
        ok = cond(df[col].to_numpy())
        for i in np.flatnonzero(~ok):
            problems.append(f"{source}: row {i}, column {col}: {what} (got {df[col].iloc[i]})")
    if problems:
        raise DataError(problems[0] if len(problems) == 1 else
                        f"{source}: {len(problems)} problems; first: {problems[0]}", problems)
    return df


class _Model:
    """Stochastic model evaluated with fixed slip draws (common random numbers)."""

    def __init__(self, claw: ClawSlipModel, amplitude_mm_full: float, n_cycles: int,
                 n_warmup: int, seeds: Sequence[Any]) -> None:
        self.claw = claw
        self.a_full = float(amplitude_mm_full)
        self.n_cycles = int(n_cycles)
        self.n_warmup = int(n_warmup)
        self.uniform = [np.random.default_rng(s).random(2 * (self.n_warmup + self.n_cycles))
                        for s in seeds]

    def speeds(self, f_hz: np.ndarray, amp_mm: np.ndarray, fc: np.ndarray, gamma: np.ndarray,
               beta: np.ndarray) -> np.ndarray:
        """Mean speed (mm/s), shape (n_seeds, P, K) for P parameter sets, K conditions."""
        f = np.asarray(f_hz, float)[None, :]
        A = np.asarray(amp_mm, float)[None, :]
        a_plus = a_plus_from_force_scale(1.0, self.a_full) * np.asarray(fc, float)[:, None] ** 2
        g = np.asarray(gamma, float)[:, None]
        b = np.asarray(beta, float)[:, None]
        p = self.claw(f[0])
        out = []
        for u in self.uniform:
            flags = u[None, :] < p[:, None]  # (K, n_strokes), broadcast over P
            out.append(mean_speed_batch(A, a_plus, g, f, beta=b, slip_flags=flags,
                                        n_cycles=self.n_cycles, n_warmup=self.n_warmup))
        return np.stack(out)


def fit_overlay(
    speed_table: pd.DataFrame,
    claw_fit: Mapping[str, Any],
    amplitude_mm_full: float,
    *,
    fit_setup: str = "tunnel",
    fit_amplitude: float = 1.0,
    effective_length_ratio: float = EFFECTIVE_LENGTH_RATIO,
    link_length_mm: float = LINK_LENGTH_MM,
    alpha0_deg: float = ALPHA0_DEG,
    input_amplitude_mm: float = INPUT_AMPLITUDE_MM,
    free: Sequence[str] = FREE_PARAMETERS,
    initial: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    n_cycles_fit: int = 400,
    n_cycles_eval: int = 2000,
    n_warmup: int = 20,
    seeds_eval: int = 5,
    seed: int = 0,
    curve_freqs_hz: np.ndarray | None = None,
    source: str = "speed_table",
) -> OverlayResult:
    """Fit the stochastic two-anchor model to one condition and predict the others.

    ``speed_table``: one row per condition with columns ``setup, amplitude,
    frequency_hz, mean_speed_mm_s, sd_mm_s, n`` (``amplitude`` = fraction of full drive).
    ``claw_fit``: ``{"p_forward", "p_stick": {"a", "b_per_hz", "c"}}`` (Fig. 9 fit).
    ``amplitude_mm_full``: measured claw output amplitude A at full drive (mm). The rows
    with ``setup == fit_setup`` and ``amplitude == fit_amplitude`` are fitted; every other
    condition is predicted with the same parameters, its claw amplitude being
    ``amplitude_mm_full * output_amplitude_ratio(amplitude)`` (eq. 3 with L_eff =
    ``effective_length_ratio`` L). ``free`` lists the fitted parameters among
    ``force_scale_hz, gamma, beta``; the rest stay at ``initial``. The fit uses one
    slip-draw sequence (``seed``) and ``n_cycles_fit`` cycles; the reported model speeds
    average ``seeds_eval`` sequences of ``n_cycles_eval`` cycles. The dashed-line curves
    span the table's frequency range (:func:`curve_grid_hz`) unless ``curve_freqs_hz`` is
    given. Raises ``DataError`` for a malformed table or too few fit rows.
    """
    df = _validate(speed_table, source)
    free = tuple(free)
    unknown = [k for k in free if k not in FREE_PARAMETERS]
    if unknown:
        raise ValueError(f"free parameters must be among {FREE_PARAMETERS}, got {unknown}")
    init = {**DEFAULT_INITIAL, **(initial or {})}
    bnds = {**DEFAULT_BOUNDS, **(bounds or {})}
    claw = ClawSlipModel.from_claw_fit(claw_fit)
    ratio_cache: dict[float, float] = {}

    def amp_of(a: float) -> float:
        if a not in ratio_cache:
            ratio_cache[a] = output_amplitude_ratio(a, effective_length_ratio, link_length_mm,
                                                    alpha0_deg, input_amplitude_mm)
        return float(amplitude_mm_full) * ratio_cache[a]

    df["model_amplitude_mm"] = [amp_of(float(a)) for a in df["amplitude"]]
    is_fit = (df["setup"].astype(str) == fit_setup) & np.isclose(df["amplitude"], fit_amplitude)
    fit_rows = df[is_fit]
    if fit_rows["frequency_hz"].nunique() < len(free) + 1:
        raise OverlayNotFitted(
            f"{source}: need at least {len(free) + 1} frequencies with setup == {fit_setup!r} and "
            f"amplitude == {fit_amplitude} to fit {list(free)}, found {fit_rows['frequency_hz'].nunique()}")
    f_fit = fit_rows["frequency_hz"].to_numpy()
    y_fit = fit_rows["mean_speed_mm_s"].to_numpy()
    w_fit = np.where(np.isfinite(fit_rows["n"].to_numpy()) & (fit_rows["n"].to_numpy() > 0),
                     fit_rows["n"].to_numpy(), 1.0)
    amp_fit = fit_rows["model_amplitude_mm"].to_numpy()

    model_fit = _Model(claw, amplitude_mm_full, n_cycles_fit, n_warmup, [[seed, 0]])

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.atleast_2d(x)
        vals = {k: np.full(x.shape[0], float(init[k])) for k in FREE_PARAMETERS}
        for j, k in enumerate(free):
            vals[k] = x[:, j]
        return vals["force_scale_hz"], vals["gamma"], vals["beta"]

    def objective(x: np.ndarray) -> np.ndarray:
        fc, g, b = unpack(x)
        pred = model_fit.speeds(f_fit, amp_fit, fc, g, b)[0]  # (P, K)
        return np.sum(w_fit[None, :] * (pred - y_fit[None, :]) ** 2, axis=1)

    n_eval = 0
    if free:
        axes = []
        for k in free:
            lo, hi = bnds[k]
            n = _GRID_SIZE[k]
            axes.append(np.geomspace(lo, hi, n) if k == "force_scale_hz" else np.linspace(lo, hi, n))
        grid = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
        obj_grid = np.concatenate([objective(grid[i:i + 256]) for i in range(0, len(grid), 256)])
        n_eval += len(grid)
        x0 = grid[int(np.argmin(obj_grid))]
        lo = np.array([bnds[k][0] for k in free])
        hi = np.array([bnds[k][1] for k in free])
        span = hi - lo
        simplex = [x0]
        for j in range(len(free)):
            v = x0.copy()
            step = 0.1 * span[j]
            v[j] = v[j] + step if v[j] + step <= hi[j] else v[j] - step
            simplex.append(v)
        res = optimize.minimize(lambda x: float(objective(x)[0]), x0, method="Nelder-Mead",
                                bounds=list(zip(lo, hi, strict=True)),
                                options={"initial_simplex": np.array(simplex), "xatol": 1e-4,
                                         "fatol": 1e-9, "maxiter": 400 * len(free)})
        n_eval += int(res.nfev)
        x_best = res.x if res.fun <= obj_grid.min() else x0
        obj_best = float(min(res.fun, obj_grid.min()))
    else:
        x_best = np.zeros(0)
        obj_best = float(objective(np.zeros((1, 0)))[0])
    fc, g, b = (float(v[0]) for v in unpack(x_best))
    if free:
        ci, at_bound = _fit_ci(lambda xs: model_fit.speeds(f_fit, amp_fit, *unpack(xs))[0],
                               np.asarray(x_best, float), free, bnds, w_fit, y_fit)
    else:
        ci, at_bound = {}, []

    # --- final evaluation with several slip sequences ---------------------------------
    model_eval = _Model(claw, amplitude_mm_full, n_cycles_eval, n_warmup,
                        [[seed, 1000 + k] for k in range(int(seeds_eval))])
    runs = model_eval.speeds(df["frequency_hz"].to_numpy(), df["model_amplitude_mm"].to_numpy(),
                             np.array([fc]), np.array([g]), np.array([b]))[:, 0, :]
    df["model_speed_mm_s"] = runs.mean(axis=0)
    df["model_sd_mm_s"] = runs.std(axis=0, ddof=1) if runs.shape[0] > 1 else np.nan
    df["residual_mm_s"] = df["mean_speed_mm_s"] - df["model_speed_mm_s"]
    se = df["sd_mm_s"] / np.sqrt(df["n"])
    df["std_residual"] = np.where(np.isfinite(se) & (se > 0), df["residual_mm_s"] / se, np.nan)

    # --- dashed-line curves on a fine grid ----------------------------------------------
    conds = df[["setup", "amplitude", "model_amplitude_mm"]].drop_duplicates().reset_index(drop=True)
    fgrid = (curve_grid_hz(df["frequency_hz"]) if curve_freqs_hz is None
             else np.asarray(curve_freqs_hz, float))
    curve_rows = []
    for _, c in conds.iterrows():
        amps = np.full(fgrid.size, float(c["model_amplitude_mm"]))
        r = model_eval.speeds(fgrid, amps, np.array([fc]), np.array([g]), np.array([b]))[:, 0, :]
        curve_rows.append(pd.DataFrame({
            "setup": c["setup"], "amplitude": float(c["amplitude"]), "frequency_hz": fgrid,
            "model_amplitude_mm": amps, "model_speed_mm_s": r.mean(axis=0),
            "model_sd_mm_s": r.std(axis=0, ddof=1) if r.shape[0] > 1 else np.nan}))
    curves = pd.concat(curve_rows, ignore_index=True)

    fit_df = df[is_fit].reset_index(drop=True)
    pred_df = df[~is_fit].reset_index(drop=True)

    def rmse(d: pd.DataFrame) -> float:
        return float(np.sqrt(np.mean(d["residual_mm_s"] ** 2))) if len(d) else float("nan")

    per_condition = {f"{s}@{a:g}": rmse(d) for (s, a), d in pred_df.groupby(["setup", "amplitude"])}
    params = {
        "model": "stochastic",
        "fitted": {k: {"force_scale_hz": fc, "gamma": g, "beta": b}[k] for k in free},
        "values": {"force_scale_hz": fc, "gamma": g, "beta": b,
                   "a_plus_mm_s2": a_plus_from_force_scale(fc, amplitude_mm_full),
                   "amplitude_mm_full": float(amplitude_mm_full)},
        "units": {"force_scale_hz": "Hz", "gamma": "1", "beta": "1", "a_plus_mm_s2": "mm/s^2",
                  "amplitude_mm_full": "mm"},
        "free": list(free),
        "bounds": {k: list(bnds[k]) for k in free},
        "ci95": {**ci, **({"a_plus_mm_s2": [a_plus_from_force_scale(v, amplitude_mm_full)
                                            for v in ci["force_scale_hz"]]}
                          if "force_scale_hz" in ci else {})},
        "ci_method": CI_METHOD,
        "at_bound": at_bound,
        "fit_condition": {"setup": fit_setup, "amplitude": float(fit_amplitude)},
        "amplitude_ratio": {f"{a:g}": r for a, r in sorted(ratio_cache.items())},
        "transmission": {"effective_length_ratio": effective_length_ratio,
                         "link_length_mm": link_length_mm, "alpha0_deg": alpha0_deg,
                         "input_amplitude_mm": input_amplitude_mm},
        "claw_fit": {"p_forward": claw.p_forward,
                     "p_stick": {"a": claw.stick_a, "b_per_hz": claw.stick_b_per_hz, "c": claw.stick_c}},
        "objective_weighted_rss": obj_best,
        "rmse_fit_mm_s": rmse(fit_df),
        "rmse_prediction_mm_s": per_condition,
        "n_evaluations": n_eval,
        "settings": {"n_cycles_fit": n_cycles_fit, "n_cycles_eval": n_cycles_eval,
                     "n_warmup": n_warmup, "seeds_eval": seeds_eval, "seed": seed,
                     "weights": "n (trials per condition)"},
    }
    return OverlayResult(params=params, fit=fit_df, prediction=pred_df, curves=curves)


class OverlayNotFitted(DataError):
    """The measured tables are valid but do not support the overlay fit (a quantity it
    needs was not measured, too few frequencies of the fit condition are usable): the
    workflow's overlay job writes :func:`write_not_fitted` outputs instead of failing."""


NOT_FITTED: str = "not_fitted"
"""``params.json`` ``status`` of an overlay written without a fit (reason in ``reason``)."""
CURVE_COLUMNS: tuple[str, ...] = ("setup", "amplitude", "frequency_hz", "model_amplitude_mm",
                                  "model_speed_mm_s", "model_sd_mm_s")
"""Columns of ``curves.csv``."""
RESULT_COLUMNS: tuple[str, ...] = REQUIRED_COLUMNS + ("model_amplitude_mm", "model_speed_mm_s",
                                                      "model_sd_mm_s", "residual_mm_s",
                                                      "std_residual")
"""Columns of ``fit.csv`` and ``prediction.csv``."""


def write_not_fitted(out_dir: str | os.PathLike, reason: str) -> dict[str, Path]:
    """The overlay outputs of a dataset the fit cannot be run on: header-only ``fit.csv``,
    ``prediction.csv``, ``curves.csv`` and ``params.json`` with ``status``
    :data:`NOT_FITTED`, the ``reason`` and no ``values`` (readers draw no model)."""
    empty = OverlayResult({"model": "stochastic", "status": NOT_FITTED, "reason": reason,
                           "values": {}},
                          pd.DataFrame(columns=list(RESULT_COLUMNS)),
                          pd.DataFrame(columns=list(RESULT_COLUMNS)),
                          pd.DataFrame(columns=list(CURVE_COLUMNS)))
    return write_overlay(empty, out_dir)


def write_overlay(result: OverlayResult, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``fit.csv``, ``prediction.csv`` (with residuals), ``curves.csv`` and
    ``params.json`` into ``out_dir`` (atomically); returns the paths."""
    out = Path(out_dir)
    paths = {"fit": out / "fit.csv", "prediction": out / "prediction.csv",
             "curves": out / "curves.csv", "params": out / "params.json"}
    write_csv(paths["fit"], result.fit)
    write_csv(paths["prediction"], result.prediction)
    write_csv(paths["curves"], result.curves)
    write_json(paths["params"], result.params)
    return paths
