"""Stage functions of the measurement pipeline (called by thin Snakemake rules).

Each stage reads the tidy tracks / raw force files of one experiment family, runs the
estimators of :mod:`threep_analysis.measure`, writes its tables and a ``<stage>.json``
(summary entries + excluded trials with reasons) atomically. Bad data raise
:class:`~threep_analysis.io.errors.DataError` (file, row/column, problem) or exclude the
trial with a stated reason; nothing is dropped silently.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.atomic import atomic_path, write_csv
from threep_analysis.io.dataset import Dataset, load_dataset
from threep_analysis.io.errors import DataError
from threep_analysis.io.plan import MIN_CLAW_FIT_FREQUENCIES
from threep_analysis.io.validate import FORCE
from threep_analysis.measure import claws as claws_mod
from threep_analysis.measure import friction as fr
from threep_analysis.measure import locomotion as loco
from threep_analysis.measure import stats
from threep_analysis.measure import transmission as tr
from threep_analysis.measure.summary import entry, excluded, write_stage_json
from threep_analysis.tables import read_result_csv
from threep_analysis.units import weight_mN

PathLike = str | os.PathLike


def _read_tracks(path: PathLike) -> pd.DataFrame:
    p = Path(path)
    try:
        df = pd.read_parquet(p)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is bad input
        raise DataError(f"{p}: cannot read tracks table ({exc})") from None
    for c in ("trial", "frame", "time_s"):
        if c not in df.columns:
            raise DataError(f"{p}: missing column {c!r}")
    return df


def _cols(df: pd.DataFrame, role: str, path: PathLike, dims: str = "xyz") -> np.ndarray:
    names = [f"{role}_{d}_mm" for d in dims]
    missing = [c for c in names if c not in df.columns]
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)}")
    return df[names].to_numpy(dtype=float)


def _known(info: pd.DataFrame, trial: str, path: PathLike) -> None:
    if trial not in info.index:
        raise DataError(f"{path}: trial {trial!r} is not in trials.csv")


def _robot(ds: Dataset, key: str) -> float:
    try:
        return float(ds.meta["robot"][key])
    except (KeyError, TypeError, ValueError):
        raise DataError(f"dataset.yaml, key robot.{key}: missing or not a number") from None


def _saturation(force_mN: np.ndarray, rating_mN: float | None) -> str | None:
    """Reason to exclude a force trace that sits at the sensor rating (a saturated sensor
    reads flat at its limit, so its peaks are clipped): None when fewer than 2 samples are
    within 1e-6 of +-rating_mN (validation already rejects samples beyond it)."""
    if rating_mN is None or not np.isfinite(rating_mN) or rating_mN <= 0:
        return None
    at = int(np.count_nonzero(np.abs(force_mN) >= rating_mN * (1.0 - 1e-6)))
    if at < 2:
        return None
    return f"sensor saturated: {at} samples at the {rating_mN:g} mN rating (peaks clipped)"


def _local_max_fraction(t: np.ndarray, f: np.ndarray, peak_t: np.ndarray) -> np.ndarray:
    """Per peak time, whether the trace sample there is >= both neighbours (bool)."""
    ok = np.isfinite(t) & np.isfinite(f)
    t, f = t[ok], f[ok]
    i = np.clip(np.searchsorted(t, peak_t), 1, max(t.size - 2, 1))
    return (f[i] >= f[i - 1]) & (f[i] >= f[np.minimum(i + 1, t.size - 1)])


def _is_3d(g: pd.DataFrame, roles: tuple[str, ...]) -> bool:
    """Whether a trial's track of ``roles`` has z coordinates (a 3-D xyzpts track; a
    single-camera bench xypts has none)."""
    return all(f"{r}_z_mm" in g.columns and bool(np.isfinite(g[f"{r}_z_mm"].to_numpy(float)).any())
               for r in roles)


def _principal_projection(xy: np.ndarray) -> np.ndarray:
    """Positions projected on the principal direction of motion (sign: net displacement
    positive), relative to the first valid sample."""
    ok = np.all(np.isfinite(xy), axis=1)
    out = np.full(xy.shape[0], np.nan)
    if ok.sum() < 2:
        return out
    c = xy[ok] - xy[ok].mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    d = vt[0]
    proj = (xy - xy[ok][0]) @ d
    if np.nansum(np.diff(proj[ok])) < 0:
        proj = -proj
    out[ok] = proj[ok]
    return out


# --------------------------------------------------------------------------------------
# transmission


BENCH_COLUMNS: tuple[str, ...] = ("trial", "time_s", "input_mm", "output_mm", "fitted_mm")
"""Columns of ``transmission/bench.csv``."""
SWEEP_COLUMNS: tuple[str, ...] = ("trial", "role", "frequency_hz", "amplitude", "amplitude_mm",
                                  "n_cycles")
"""Columns of ``transmission/sweep.csv``."""


def run_transmission(
    dataset_dir: PathLike,
    tracks_bench_parquet: PathLike | None,
    tracks_sweep_parquet: PathLike | None,
    out_dir: PathLike,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict:
    """Bench fit of eq. 3 and sweep flatness. Writes ``out_dir/bench.csv`` (per sample:
    trial, time_s, input_mm, output_mm, fitted_mm), ``out_dir/sweep.csv`` (per trial and
    output role: trial, role, frequency_hz, amplitude, amplitude_mm, n_cycles) and
    ``out_dir/transmission.json``. Either tracks file may be None (stage part skipped);
    both tables are always written, with the header only when there is nothing to put in
    them (no tracks of that kind, or no usable trial), so the stage's outputs are fixed."""
    out = Path(out_dir)
    ds = load_dataset(dataset_dir, validate=False)
    link = _robot(ds, "link_length_mm")
    alpha0 = _robot(ds, "alpha0_deg")
    q: dict[str, dict] = {}
    excl: list[dict] = []
    notes: list[str] = []
    info = ds.trials.set_index("trial")
    bench_table = pd.DataFrame(columns=list(BENCH_COLUMNS))
    sweep = pd.DataFrame(columns=list(SWEEP_COLUMNS))
    if tracks_bench_parquet is not None:
        df = _read_tracks(tracks_bench_parquet)
        li_all, lo_all, g_all, t_all, f_all = [], [], [], [], []
        for trial, g in df.groupby("trial", sort=True):  # per trial
            _known(info, trial, tracks_bench_parquet)
            if _is_3d(g, ("input", "output")):  # a 3-D track in mm, in any lab frame:
                # each point on its own direction of motion (signs: the fit tries all four)
                inp = _principal_projection(_cols(g, "input", tracks_bench_parquet, "xyz"))
                outp = _principal_projection(_cols(g, "output", tracks_bench_parquet, "xyz"))
            else:  # the bench camera's image axes: input along x, output along y
                inp = _cols(g, "input", tracks_bench_parquet, "x")[:, 0]
                outp = _cols(g, "output", tracks_bench_parquet, "y")[:, 0]
            ok = np.isfinite(inp) & np.isfinite(outp)
            if ok.sum() < 20:
                excl.append(excluded(trial, "transmission", f"only {ok.sum()} tracked frames"))
                continue
            i0 = int(np.argmax(ok))
            f_tr = float(info.loc[trial, "frequency_hz"])
            tt_tr = g["time_s"].to_numpy(float)
            if float(info.loc[trial, "amplitude"]) == 0.0:
                excl.append(excluded(trial, "transmission",
                                     "drive amplitude 0 in trials.csv: no input motion to fit"))
                continue
            if np.isfinite(f_tr) and f_tr > 0:
                # rest = first tracked frame (data contract), taken from the periodic fit so
                # the pixel noise of one sample does not become an input offset (eq. 3 is
                # nonlinear, so an input offset biases L_eff; the output offset is fitted)
                fit_in = tr.periodic_fit(tt_tr, inp, f_tr)
                ptp_in = float(np.ptp(fit_in))
                noise_in = float(np.nanstd(inp - fit_in))
                if not ptp_in > 10.0 * noise_in:  # an undriven input is noise only
                    excl.append(excluded(
                        trial, "transmission",
                        f"input does not move (periodic peak-to-peak {ptp_in:.3g} mm vs "
                        f"noise sd {noise_in:.3g} mm): drive off?"))
                    continue
                rest_in = fit_in[i0]
                rest_out = tr.periodic_fit(tt_tr, outp, f_tr)[i0]
            else:
                rest_in, rest_out = inp[i0], outp[i0]
            li_all.append(inp - rest_in)
            lo_all.append(outp - rest_out)
            g_all.append(np.full(g.shape[0], trial, dtype=object))
            t_all.append(g["time_s"].to_numpy(float))
            f_all.append(np.full(g.shape[0], float(info.loc[trial, "frequency_hz"])))
        if not li_all:
            notes.append("no usable bench trials: effective length not estimated")
        if li_all:
            li = np.concatenate(li_all)
            lo = np.concatenate(lo_all)
            gg = np.concatenate(g_all).astype(str)
            tt = np.concatenate(t_all)
            ff = np.concatenate(f_all)
            periodic = bool(np.all(np.isfinite(ff)) and np.all(ff > 0))
            # sign conventions of the image axes are not fixed by the contract: fit all
            # four sign combinations and keep the best (eq. 3 is strongly asymmetric)
            best = None
            for si in (1.0, -1.0):
                for so in (1.0, -1.0):
                    fit = tr.EffectiveLengthFit(alpha0, link, n_boot=50, seed=seed)
                    try:
                        fit.fit(
                            si * li, so * lo, gg, tt if periodic else None, ff if periodic else None
                        )
                    except ValueError:
                        continue
                    if best is None or fit.rmse_mm_ < best[0]:
                        best = (fit.rmse_mm_, si, so)
            if best is None:
                raise DataError(f"{tracks_bench_parquet}: eq. 3 fit failed for every sign")
            _, si, so = best
            fit = tr.EffectiveLengthFit(alpha0, link, n_boot=n_boot, seed=seed)
            fit.fit(si * li, so * lo, gg, tt if periodic else None, ff if periodic else None)
            q["transmission.effective_length_ratio"] = entry(
                "transmission.effective_length_ratio",
                fit.ratio_,
                fit.ci95_,
                fit.method_ + (f"; input sign {si:+.0f}, output sign {so:+.0f}"),
                len(set(gg)),
                se_ls=fit.se_ratio_ls_,
                rmse_mm=fit.rmse_mm_,
            )
            if fit.ratio_ > 1.0:  # a flexure only shortens the effective link
                notes.append(f"effective length ratio {fit.ratio_:.3g} > 1: the fitted link is "
                             "longer than the design link; check robot.link_length_mm and "
                             "alpha0_deg in dataset.yaml against the robot that was recorded")
            fitted = np.full(li.size, np.nan)
            okk = np.isfinite(li) & np.isfinite(lo)
            offs = np.array([fit.offsets_mm_.get(x, 0.0) for x in gg])
            fitted[okk] = fit.predict(si * li[okk]) + offs[okk]
            bench_table = pd.DataFrame({"trial": gg, "time_s": tt, "input_mm": si * li,
                                        "output_mm": so * lo, "fitted_mm": fitted})
    if tracks_sweep_parquet is not None:
        df = _read_tracks(tracks_sweep_parquet)
        rows = []
        roles = sorted({c[: -len("_x_mm")] for c in df.columns if c.endswith("_x_mm")})
        for trial, g in df.groupby("trial", sort=True):
            _known(info, trial, tracks_sweep_parquet)
            f_hz = float(info.loc[trial, "frequency_hz"])
            amp_cmd = float(info.loc[trial, "amplitude"])
            t = g["time_s"].to_numpy(float)
            for role in roles:
                xy = _cols(g, role, tracks_sweep_parquet, "xy")
                s = _principal_projection(xy)
                if not np.isfinite(f_hz) or f_hz <= 0:
                    excl.append(excluded(trial, "transmission", "sweep trial has no frequency"))
                    break
                # as many harmonics as the frame rate allows (up to 7; >= 2 n + 4 samples
                # per cycle): the lab's output waveform is sharper than (1 - cos), 5
                # harmonics were -0.1 % (outside the CI), 7 are -0.02 %
                spc = 1.0 / (f_hz * float(np.median(np.diff(t)))) if t.size > 1 else 0.0
                nh = int(np.clip((int(round(spc)) - 6) // 2, 3, 7))
                amps = tr.output_amplitude(t, s, f_hz, n_harmonics=nh)
                good = amps[np.isfinite(amps)]
                if good.size < 3:
                    excl.append(
                        excluded(
                            trial, "transmission", f"{role}: fewer than 3 complete tracked cycles"
                        )
                    )
                    continue
                rows.append(
                    {
                        "trial": trial,
                        "role": role,
                        "frequency_hz": f_hz,
                        "amplitude": amp_cmd,
                        "amplitude_mm": float(np.mean(good)),
                        "n_cycles": int(good.size),
                    }
                )
        sweep = pd.DataFrame(rows, columns=list(SWEEP_COLUMNS))
        full = sweep[np.isclose(sweep["amplitude"].astype(float), 1.0)]
        if full.empty and not sweep.empty:
            full = sweep[sweep["amplitude"] == sweep["amplitude"].max()]
            notes.append("no full-amplitude sweep trials; used the largest amplitude")
        per_trial = full.groupby("trial", sort=True).agg(
            frequency_hz=("frequency_hz", "first"), amplitude_mm=("amplitude_mm", "mean")
        )
        if len(per_trial) >= 3:
            flat = tr.amplitude_flatness(
                per_trial["frequency_hz"],
                per_trial["amplitude_mm"],
                per_trial.index.to_numpy(),
                n_boot=n_boot,
                seed=seed,
            )
            m = (
                "output amplitude = half peak-to-peak of a 7-harmonic fit per cycle (fewer "
                "below 20 frames per cycle), mean of "
                "the output roles per trial; " + flat.method
            )
            q["transmission.amplitude_flatness"] = entry(
                "transmission.amplitude_flatness",
                flat.rel_slope_per_100hz,
                flat.rel_slope_ci95,
                m,
                flat.n_trials,
            )
            q["transmission.amplitude_max_rel_deviation"] = entry(
                "transmission.amplitude_max_rel_deviation",
                flat.max_rel_deviation,
                flat.max_rel_deviation_ci95,
                m + "; note: a max of |deviations| is biased upward by noise",
                flat.n_trials,
            )
            q["transmission.output_amplitude_mm"] = entry(
                "transmission.output_amplitude_mm",
                flat.mean_amplitude_mm,
                flat.mean_amplitude_ci95,
                m,
                flat.n_trials,
                sd=float(per_trial["amplitude_mm"].std(ddof=1)),
            )
        else:
            notes.append(f"only {len(per_trial)} usable sweep trials: flatness not estimated")
    write_csv(out / "bench.csv", bench_table)
    write_csv(out / "sweep.csv", sweep)
    write_stage_json(out / "transmission.json", "transmission", q, excl, notes)
    return q


# --------------------------------------------------------------------------------------
# friction


STOPPING_COLUMNS = ["trial", "decel_mm_s2", "se_decel_mm_s2", "mu_minus", "v0_mm_s",
                    "t_release_s", "t_stop_s", "rmse_mm"]
"""Columns of ``friction/stopping.csv`` (one constant-deceleration fit per trial)."""


def _force_reader(ds, forces_parquet: PathLike | None):
    """``read(trial) -> DataFrame`` of ``time_s, force_mN[, stage_mm]``: from the checked
    forces table when given, else from the raw file (checked on reading)."""
    from threep_analysis.io.forces import load_force

    if forces_parquet is None:
        return lambda tid: load_force(ds, tid)
    p = Path(forces_parquet)
    try:
        df = pd.read_parquet(p)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is bad input
        raise DataError(f"{p}: cannot read forces table ({exc})") from None
    miss = [c for c in ("trial", "time_s", "force_mN") if c not in df.columns]
    if miss:
        raise DataError(f"{p}: missing column(s) {', '.join(miss)}")
    traces = {str(t): g.drop(columns=["trial", "experiment"], errors="ignore")
              .dropna(axis=1, how="all").reset_index(drop=True)
              for t, g in df.groupby("trial", sort=True)}

    def read(tid: str) -> pd.DataFrame:
        if tid not in traces:
            raise DataError(f"{p}: no force trace of trial {tid!r} (re-run ingest-forces)")
        return traces[tid]

    return read


def run_friction(
    dataset_dir: PathLike,
    stopping_csv: PathLike | None,
    out_dir: PathLike,
    n_boot: int = 2000,
    seed: int = 0,
    forces_parquet: PathLike | None = None,
) -> dict:
    """Drag peaks, self-pull per-cycle peaks, mu+ and the force asymmetry ratio mu+/mu-.

    Force traces come from ``forces_parquet`` (``tracks/forces.parquet`` of
    :func:`threep_analysis.pipeline.ingest_forces`, already checked), or, without it, are
    read and checked with :func:`threep_analysis.io.forces.load_force`.
    ``stopping_csv``: the stopping fits ``friction/stopping.csv`` written by
    :func:`run_stopping` (mu- for the ratio), or None (no ratio). Writes
    ``out_dir/peaks.csv`` (trial, experiment, time_s, force_mN) and
    ``out_dir/friction.json``; the workflow runs the two stages separately so that a force
    file does not re-run what depends on the stopping fits only."""
    out = Path(out_dir)
    ds = load_dataset(dataset_dir, validate=forces_parquet is None, experiments=sorted(FORCE))
    read = _force_reader(ds, forces_parquet)
    mass = _robot(ds, "mass_mg")
    w = weight_mN(mass)
    rating = ((ds.meta.get("instruments") or {}).get("force_sensor") or {}).get("rating_mN")
    rating = float(rating) if isinstance(rating, int | float) else None
    q: dict[str, dict] = {}
    excl: list[dict] = []
    notes: list[str] = []
    peak_rows = []
    trials = ds.trials
    # drag
    drag_ids = trials.loc[trials["experiment"] == "claw_drag", "trial"].tolist()
    drag_vals = []
    for tid in drag_ids:
        f = read(tid)
        sat = _saturation(f["force_mN"].to_numpy(float), rating)
        if sat:
            excl.append(excluded(tid, "friction", f"drag trace: {sat}"))
            continue
        pk = fr.drag_peaks(f["time_s"].to_numpy(float), f["force_mN"].to_numpy(float))
        if pk.n < 2:
            excl.append(excluded(tid, "friction", f"drag trace: {pk.n} stick-slip peak(s) found"))
            continue
        drag_vals.append(pk.force_mN)
        peak_rows += [
            {"trial": tid, "experiment": "claw_drag", "time_s": a, "force_mN": b}
            for a, b in zip(pk.time_s, pk.force_mN, strict=True)
        ]
    if drag_vals:
        v = np.concatenate(drag_vals)
        q["friction.drag_peak_force_mN"] = entry(
            "friction.drag_peak_force_mN",
            float(np.mean(v)),
            stats.bootstrap_ci(v, np.mean, n_boot, seed),
            f"stick-slip peaks (data-driven drop threshold); {v.size} peaks pooled; CI: "
            f"percentile bootstrap over peaks ({n_boot} resamples)",
            len(drag_vals),
            sd=float(np.std(v, ddof=1)) if v.size > 1 else None,
            n_peaks=v.size,
        )
    # self-pull
    sp_ids = trials.loc[trials["experiment"] == "claw_self_pull", "trial"].tolist()
    sp_vals, sp_quiet, sp_local = [], [], []
    for tid in sp_ids:
        f_hz = float(trials.loc[trials["trial"] == tid, "frequency_hz"].iloc[0])
        if not np.isfinite(f_hz) or f_hz <= 0:
            raise DataError(
                f"trials.csv, trial {tid}, column frequency_hz: self-pull needs the drive frequency"
            )
        f = read(tid)
        sat = _saturation(f["force_mN"].to_numpy(float), rating)
        if sat:
            excl.append(excluded(tid, "friction", f"self-pull: {sat}"))
            continue
        tt, ff = f["time_s"].to_numpy(float), f["force_mN"].to_numpy(float)
        cp = fr.cycle_peak_set(tt, ff, f_hz, windows="drive")
        cq = fr.cycle_peak_set(tt, ff, f_hz, windows="quiet")
        pk = cp.force_mN
        sp_quiet.append(cq.force_mN)
        sp_local.append(_local_max_fraction(tt, ff, cp.time_s))
        if pk.size < 3:
            excl.append(excluded(tid, "friction", f"self-pull: only {pk.size} complete cycles"))
            continue
        sp_vals.append(pk)
        peak_rows += [
            {"trial": tid, "experiment": "claw_self_pull", "time_s": a, "force_mN": b}
            for a, b in zip(cp.time_s, pk, strict=True)
        ]
    num_reps = None
    if sp_vals:
        v = np.concatenate(sp_vals)
        reps = stats.bootstrap_distribution(v, np.mean, n_boot, seed)
        ci = stats._percentile_ci(reps, 0.95)
        meth = (
            f"max force per drive period (windows from the first sample); {v.size} cycles "
            f"pooled; CI: percentile bootstrap over cycles ({n_boot} resamples)"
        )
        vq = np.concatenate(sp_quiet) if sp_quiet else np.empty(0)
        local = float(np.mean(np.concatenate(sp_local))) if sp_local else float("nan")
        notes.append(
            f"self-pull: {100 * local:.0f} % of the per-period maxima are local maxima of "
            "the trace (the others are shoulders of a pull that straddles a period "
            "boundary); with whole-spike windows (cut at the quietest drive phase, each pull "
            f"once) the mean per-cycle peak is {float(np.mean(vq)) if vq.size else float('nan'):.4g} mN"
        )
        q["friction.self_pull_peak_force_mN"] = entry(
            "friction.self_pull_peak_force_mN",
            float(np.mean(v)),
            ci,
            meth,
            len(sp_vals),
            sd=float(np.std(v, ddof=1)),
            n_cycles=v.size,
            local_max_fraction=local,
            whole_spike_mean_mN=float(np.mean(vq)) if vq.size else None,
        )
        num_reps = reps / w
        q["friction.mu_plus"] = entry(
            "friction.mu_plus",
            float(np.mean(v)) / w,
            (ci[0] / w, ci[1] / w),
            f"self-pull peak force / body weight ({mass:g} mg); " + meth,
            len(sp_vals),
        )
    write_csv(
        out / "peaks.csv",
        pd.DataFrame(peak_rows, columns=["trial", "experiment", "time_s", "force_mN"]),
    )
    if stopping_csv is not None and num_reps is not None:
        fits = read_result_csv(stopping_csv)
        if len(fits):
            mm = fr.mu_minus_from_decelerations(fits["decel_mm_s2"].to_numpy(float),
                                                fits["se_decel_mm_s2"].to_numpy(float),
                                                mass, n_boot, seed + 1)
            q["friction.force_asymmetry_ratio"] = entry(
                "friction.force_asymmetry_ratio",
                q["friction.mu_plus"]["value"] / mm.mu_minus,
                fr.ratio_ci(num_reps, mm.replicates),
                "mu+ / mu-; CI: percentile of the ratio of independent bootstrap replicates",
                len(sp_vals) + mm.n_trials,
            )
    write_stage_json(out / "friction.json", "friction", q, excl, notes)
    return q


def run_stopping(
    dataset_dir: PathLike,
    tracks_stopping_parquet: PathLike,
    out_dir: PathLike,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict:
    """Stopping tests: a constant-deceleration fit per trial (cruise, then uniform
    deceleration to rest), mu- = mean deceleration / g and the resistive force mu- m g.
    A trial the model does not describe (:func:`~threep_analysis.measure.friction.
    stop_model_problem`: back-and-forth motion, no rest phase, a misfit beyond the tracking
    noise) is not fitted but listed in ``excluded_trials`` with the reason.

    Writes ``out_dir/stopping.csv`` (:data:`STOPPING_COLUMNS`, then trials.csv's extra
    columns) and ``out_dir/stopping.json``
    (stage ``stopping``: ``friction.mu_minus``, ``friction.resistive_force_mN``)."""
    out = Path(out_dir)
    ds = load_dataset(dataset_dir, validate=False)
    mass = _robot(ds, "mass_mg")
    q: dict[str, dict] = {}
    excl: list[dict] = []
    stop_rows = []
    fits = []
    df = _read_tracks(tracks_stopping_parquet)
    for tid, g in df.groupby("trial", sort=True):
        xy = _cols(g, "body", tracks_stopping_parquet, "xy")
        s = _principal_projection(xy)
        t = g["time_s"].to_numpy(float)
        try:
            r = fr.fit_stopping(t, s)
        except ValueError as exc:
            excl.append(excluded(tid, "friction", f"stopping fit: {exc}"))
            continue
        problem = fr.stop_model_problem(t, s, r)  # a track the model does not describe
        if problem is not None:
            excl.append(excluded(tid, "friction", f"stopping: {problem}"))
            continue
        fits.append(r)
        stop_rows.append({"trial": tid, "decel_mm_s2": r.decel_mm_s2,
                          "se_decel_mm_s2": r.se_decel_mm_s2, "mu_minus": r.mu_minus,
                          "v0_mm_s": r.v0_mm_s, "t_release_s": r.t_release_s,
                          "t_stop_s": r.t_stop_s, "rmse_mm": r.rmse_mm})
    stop_table, notes = _carry_extra_columns(pd.DataFrame(stop_rows, columns=STOPPING_COLUMNS),
                                             ds.trials.set_index("trial"))
    write_csv(out / "stopping.csv", stop_table)
    if fits:
        mm = fr.mu_minus_from_trials(fits, mass, n_boot, seed + 1)
        q["friction.mu_minus"] = entry(
            "friction.mu_minus", mm.mu_minus, mm.ci95, mm.method, mm.n_trials
        )
        q["friction.resistive_force_mN"] = entry(
            "friction.resistive_force_mN",
            mm.resistive_force_mN,
            mm.resistive_force_ci95,
            f"mu- m g with m = {mass:g} mg; " + mm.method,
            mm.n_trials,
        )
    write_stage_json(out / "stopping.json", "stopping", q, excl, notes)
    return q


# --------------------------------------------------------------------------------------
# locomotion


def _carry_extra_columns(table: pd.DataFrame, info: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """``table`` (one row per trial) with trials.csv's extra columns (operator, date,
    surface, ...: :func:`~threep_analysis.io.validate.extra_columns`) appended as text,
    and notes for an extra column not carried because a result column has its name."""
    from threep_analysis.io.validate import extra_columns

    notes = []
    for c in extra_columns([str(x) for x in info.columns]):
        if c in table.columns:
            notes.append(f"trials.csv extra column {c!r} not carried into trials.csv: a "
                         "result column has that name")
            continue
        table[c] = [str(info.at[t, c]) if t in info.index else "" for t in table["trial"]]
    return table, notes


def run_locomotion(
    dataset_dir: PathLike,
    tracks_parquet: PathLike,
    out_dir: PathLike,
    threshold_mm_s: float = 35.0,
    n_boot: int = 2000,
    seed: int = 0,
    min_cycles: float = 5.0,
    max_lost_frac: float = 0.5,
    dip_min_rel_depth: float = 0.05,
) -> dict:
    """Per-trial kinematics and the speed-vs-frequency summaries.

    ``dip_min_rel_depth``: effect-size requirement of the dip test (fraction of the
    neighbour-line speed; 0 = significance only), see :func:`stats.detect_dips_pooled`.

    Writes ``out_dir/kinematics.parquet`` and ``out_dir/trials.csv`` (columns exactly as
    docs/contributing.md), ``out_dir/conditions.csv`` (setup, amplitude, frequency_hz,
    mean, sd, n of speed and vertical sd), ``out_dir/dips.csv`` and
    ``out_dir/locomotion.json`` (breakpoints, max speed, dips, vertical-sd slope)."""
    out = Path(out_dir)
    ds = load_dataset(dataset_dir, validate=False)
    df = _read_tracks(tracks_parquet)
    info = ds.trials.set_index("trial")
    has_claws = all(f"claw_{w}_x_mm" in df.columns for w in ("front", "rear"))
    frames, rows, excl, notes = [], [], [], []
    for tid, g in df.groupby("trial", sort=True):  # per trial
        if tid not in info.index:
            raise DataError(f"{tracks_parquet}: trial {tid!r} is not in trials.csv")
        meta = info.loc[tid]
        f_hz = float(meta["frequency_hz"])
        if not np.isfinite(f_hz) or f_hz <= 0:
            raise DataError(
                f"trials.csv, trial {tid}, column frequency_hz: locomotion needs "
                "a drive frequency > 0"
            )
        g = g.sort_values("frame")
        res = loco.analyze_trial(
            tid,
            g["time_s"].to_numpy(float),
            _cols(g, "body", tracks_parquet),
            f_hz,
            str(meta["setup"]),
            float(meta["amplitude"]),
            _cols(g, "claw_front", tracks_parquet) if has_claws else None,
            _cols(g, "claw_rear", tracks_parquet) if has_claws else None,
            threshold_mm_s,
            min_cycles,
            max_lost_frac,
        )
        frames.append(res.frames)
        rows.append(res.row)
        if not res.row["used"]:
            excl.append(excluded(tid, "locomotion", res.row["reason"]))
    kin = (
        pd.concat(frames, ignore_index=True)
        if frames
        else pd.DataFrame(columns=loco.KINEMATICS_COLUMNS)
    )
    trials = pd.DataFrame(rows, columns=loco.TRIALS_COLUMNS)
    trials, carry_notes = _carry_extra_columns(trials, info)
    notes += carry_notes
    with atomic_path(out / "kinematics.parquet") as tmp:
        kin.to_parquet(tmp, index=False)
    write_csv(out / "trials.csv", trials)
    cond = loco.condition_table(trials, "mean_speed_mm_s")
    vcond = loco.condition_table(trials, "vertical_sd_mm").rename(
        columns={"mean": "vertical_sd_mean_mm", "sd": "vertical_sd_sd_mm", "n": "vertical_n"}
    )
    cond = cond.rename(columns={"mean": "speed_mean_mm_s", "sd": "speed_sd_mm_s"})
    cond = cond.merge(vcond, on=["setup", "amplitude", "frequency_hz"], how="outer")
    write_csv(out / "conditions.csv", cond)
    q: dict[str, dict] = {}
    used = trials[trials["used"].astype(bool)]
    full = used[np.isclose(used["amplitude"].astype(float), 1.0)]
    tunnel = full[full["setup"] == "tunnel"]
    # max speed
    if not full.empty:
        ms = loco.max_condition_speed(trials, 1.0, n_boot, seed)
        # one trial in the fastest condition: resampling it gives a zero-width CI
        single = {"note": "fastest condition has a single trial: no spread over trials, "
                          "CI not estimated"} if ms["n_trials"] < 2 else {}
        q["locomotion.max_speed_mm_s"] = entry(
            "locomotion.max_speed_mm_s",
            ms["value"],
            None if single else ms["ci95"],
            "highest condition-mean speed along the cycle-averaged path (full amplitude); CI: "
            "bootstrap over trials within conditions of the max of condition means",
            ms["n_trials"],
            setup=ms["setup"],
            frequency_hz=ms["frequency_hz"],
            **single,
        )
    # dips: a property of the robot, pooled over the full-amplitude setups
    series = sorted(full["setup"].unique())
    curves = {}
    for setup in series:
        c = cond[(cond["setup"] == setup) & np.isclose(cond["amplitude"].astype(float), 1.0)]
        curves[setup] = c.rename(columns={"speed_mean_mm_s": "mean", "speed_sd_mm_s": "sd"})[
            ["frequency_hz", "mean", "sd", "n"]]
    dip_table = stats.detect_dips_pooled(curves, alpha=0.05, min_rel_depth=dip_min_rel_depth)
    write_csv(out / "dips.csv", dip_table)
    pooled = dip_table[dip_table["curve"] == "pooled"]
    dip_set = set(pooled.loc[pooled["dip"], "frequency_hz"].astype(float).tolist())
    if series:
        q["locomotion.dip_frequencies_hz"] = entry(
            "locomotion.dip_frequencies_hz",
            sorted(dip_set),
            None,
            "relative depth below the line through the two neighbouring frequencies, averaged "
            f"over the full-amplitude setups ({', '.join(series)}); a dip when it is "
            "significantly > 0 (one-sided Welch-Satterthwaite t, Bonferroni over frequencies, "
            "family-wise alpha 0.05), both neighbours are not depressed, and it is at least "
            f"{dip_min_rel_depth:g} (config locomotion.dip_min_rel_depth); per-setup depths "
            "in locomotion/dips.csv",
            len(full),
            rel_depth={f"{r.frequency_hz:g}": float(r.rel_depth) for r in pooled.itertuples()},
        )
    # breakpoints (tunnel, full amplitude), without the narrow-band dip frequencies
    tfit = tunnel[~tunnel["frequency_hz"].isin(dip_set)]
    bb = None
    if tfit["frequency_hz"].nunique() >= 7:
        try:
            bb = stats.bootstrap_breakpoints(
                tfit["frequency_hz"],
                tfit["mean_speed_mm_s"],
                n_boot=min(n_boot, 1000),
                seed=seed,
            )
        except ValueError as exc:
            notes.append(f"breakpoints not estimated: {exc}")
    if bb is not None:
        extra = f"; dip frequencies excluded: {sorted(dip_set)}" if dip_set else ""
        if bb.singletons:
            extra += f"; {bb.singletons} single-trial frequencies get pooled residuals"
        q["locomotion.breakpoints_hz"] = entry(
            "locomotion.breakpoints_hz",
            [bb.fit.f1_hz, bb.fit.f2_hz],
            [bb.f1_ci95, bb.f2_ci95],
            bb.method + extra,
            len(tfit),
            slopes_mm_s_per_hz=list(bb.fit.slopes),
        )
    elif tfit["frequency_hz"].nunique() < 7:
        notes.append("breakpoints need tunnel full-amplitude trials at >= 7 frequencies")
    # vertical sd slope (full amplitude, all setups)
    vv = full[np.isfinite(full["vertical_sd_mm"])]
    if vv["frequency_hz"].nunique() >= 2 and len(vv) >= 3:
        sl = loco.linear_slope_ci(vv["frequency_hz"], vv["vertical_sd_mm"], n_boot, seed)
        q["locomotion.vertical_sd_slope_mm_per_hz"] = entry(
            "locomotion.vertical_sd_slope_mm_per_hz",
            sl["value"],
            sl["ci95"],
            "LS slope of per-trial vertical sd (linear trend removed) vs frequency, full "
            "amplitude; CI: pairs bootstrap over trials",
            sl["n"],
            intercept_mm=sl["intercept"],
        )
    write_stage_json(out / "locomotion.json", "locomotion", q, excl, notes,
                     parameters={"claw_threshold_mm_s": float(threshold_mm_s)})
    return q


# --------------------------------------------------------------------------------------
# claws


def run_claws(
    kinematics_parquet: PathLike,
    trials_csv: PathLike,
    out_dir: PathLike,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict:
    """Claw-state fractions per trial and per frequency, and the constrained fit.

    Uses the claw states of ``locomotion/kinematics.parquet`` (both claws pooled per trial)
    for used trials; free-run trials only when there are any (the paper tracked claws in
    free runs), otherwise all setups. Writes ``out_dir/fractions.csv`` (per trial),
    ``out_dir/fractions_by_frequency.csv`` and ``out_dir/claws.json``."""
    out = Path(out_dir)
    kin = pd.read_parquet(kinematics_parquet)
    trials = read_result_csv(trials_csv)
    excl, notes = [], []
    states = pd.concat(
        [
            kin[["trial", "claw_front_state"]].rename(columns={"claw_front_state": "state"}),
            kin[["trial", "claw_rear_state"]].rename(columns={"claw_rear_state": "state"}),
        ],
        ignore_index=True,
    )
    states["state"] = states["state"].fillna("").astype(str)
    counts = pd.crosstab(states["trial"], states["state"])
    for c in ("stick", "forward", "backward"):
        if c not in counts.columns:
            counts[c] = 0
    known = counts[["stick", "forward", "backward"]].sum(axis=1)
    used = trials[trials["used"].astype(bool)].set_index("trial")
    # no claw state in any used trial: the dataset has no claw tracks (dataset.yaml names
    # no claw points, or they were never tracked): one note, not one exclusion per trial
    no_claws = len(used) > 0 and not any(int(known.get(t, 0)) for t in used.index)
    if no_claws:
        notes.append("no claw tracks: no used locomotion trial has a claw frame with a known "
                     "state; claw fractions and the claw-state fit not estimated")
    rows = []
    for tid in used.index:
        n_known = int(known.get(tid, 0))
        if n_known == 0:
            if not no_claws:
                excl.append(excluded(tid, "claws", "no claw frames with a known state"))
            continue
        rows.append(
            {
                "trial": tid,
                "setup": used.loc[tid, "setup"],
                "amplitude": used.loc[tid, "amplitude"],
                "frequency_hz": used.loc[tid, "frequency_hz"],
                "p_forward": counts.loc[tid, "forward"] / n_known,
                "p_stick": counts.loc[tid, "stick"] / n_known,
                "p_backward": counts.loc[tid, "backward"] / n_known,
                "n_known": n_known,
            }
        )
    fr_t = pd.DataFrame(
        rows,
        columns=[
            "trial",
            "setup",
            "amplitude",
            "frequency_hz",
            "p_forward",
            "p_stick",
            "p_backward",
            "n_known",
        ],
    )
    write_csv(out / "fractions.csv", fr_t)
    sel = fr_t[fr_t["setup"] == "free"] if (fr_t["setup"] == "free").any() else fr_t
    if sel is not fr_t:
        notes.append("claw fit uses free-run trials only")
    elif len(fr_t):
        notes.append("no free-run trials: the claw fit uses the "
                     f"{', '.join(sorted(set(fr_t['setup'])))} trials")
    byf = (
        sel.groupby("frequency_hz", sort=True)
        .agg(
            p_forward=("p_forward", "mean"),
            p_stick=("p_stick", "mean"),
            p_backward=("p_backward", "mean"),
            n_trials=("trial", "count"),
        )
        .reset_index()
    )
    write_csv(out / "fractions_by_frequency.csv", byf)
    q: dict[str, dict] = {}
    if sel["frequency_hz"].nunique() >= MIN_CLAW_FIT_FREQUENCIES:  # the workflow plans on it
        fit = claws_mod.ClawStateFit(n_boot=n_boot, seed=seed).fit(
            sel["frequency_hz"], sel["p_forward"], sel["p_stick"], sel["p_backward"]
        )
        n = fit.n_trials_
        q["claws.p_forward"] = entry(
            "claws.p_forward", fit.p_forward_, fit.ci95_["p_forward"], fit.method_, n
        )
        ci = fit.ci95_
        q["claws.p_stick"] = entry(
            "claws.p_stick",
            {"a": fit.a_, "b_per_hz": fit.b_per_hz_, "c": fit.c_},
            {"a": ci["a"], "b_per_hz": ci["b_per_hz"], "c": ci["c"]},
            "P_stick = a exp(-b f) + c; " + fit.method_ + "; stick episodes of about one "
            "frame are partly smoothed over by the claw-velocity smoother, so at 20 frames "
            "per cycle the stick fraction above ~170 Hz (and c) runs ~0.02 low on "
            "virtual-lab data (docs/validation.md)",
            n,
        )
        q["claws.p_backward"] = entry(
            "claws.p_backward",
            {"a": fit.a_, "b_per_hz": fit.b_per_hz_, "c": fit.c_backward_},
            {"a": ci["a"], "b_per_hz": ci["b_per_hz"], "c": ci["c_backward"]},
            "P_backward = -a exp(-b f) + c = 1 - P_forward - P_stick; " + fit.method_,
            n,
        )
        c = claws_mod.forward_slip_constancy(sel["frequency_hz"], sel["p_forward"], n_boot=n_boot, seed=seed)
        q["claws.p_forward_constancy"] = entry(
            "claws.p_forward_constancy", c["slope_per_hz"], c["slope_ci95"],
            "test of the constant P_forward the claw fit assumes: value = least-squares slope "
            "of per-trial P_forward vs f (CI: pairs bootstrap over trials, "
            f"{n_boot} resamples); f_stat/p_value = lack-of-fit F test of the constant "
            "(one-way ANOVA over frequencies, replicate trials as pure error); "
            f"constant_rejected = slope CI excludes 0 or p < {c['alpha']:g}",
            c["n_trials"], units="1/Hz",
            **{k: v for k, v in c.items() if k not in ("slope_per_hz", "slope_ci95", "n_trials")},
        )
    elif not no_claws:
        notes.append(f"claw fit needs trials at >= {MIN_CLAW_FIT_FREQUENCIES} frequencies")
    write_stage_json(out / "claws.json", "claws", q, excl, notes)
    return q
