"""Observables of one dataset for the sim-to-real gap diagnosis, read from measured outputs.

Everything here comes from ``results/<dataset>/`` (the measurement stages' tables) plus
the robot geometry in the raw ``dataset.yaml`` (design link length, alpha0, input
amplitude) and the bench drive frequency in the raw ``trials.csv``. Never from the
virtual lab. Each optional observable is ``None`` when the dataset lacks it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis.io.errors import DataError
from threep_analysis.measure.stroke import claw_amplitudes
from threep_analysis.measure.summary import PAPER_CLAW_THRESHOLD_MM_S, claw_threshold_mm_s
from threep_analysis.tables import read_result_csv

PathLike = str | os.PathLike

N_PHASE_BINS: int = 20
"""Bins of the phase-resolved body-velocity waveform over one stroke (half drive cycle)."""

LOCO_COLUMNS = ("trial", "setup", "amplitude", "frequency_hz", "speed_mm_s", "vertical_sd_mm")


@dataclass(frozen=True)
class Geometry:
    """Design geometry of the transmission (from dataset.yaml ``robot``)."""

    link_length_mm: float
    alpha0_deg: float
    input_amplitude_mm: float
    bench_frequency_hz: float = float("nan")


class NotDiagnosable(DataError):
    """The measured tables are valid but too thin for a diagnosis (no used locomotion
    trial, too few for a train/held-out split): :func:`~threep_analysis.gap.diagnose.
    diagnose` writes a ``not_diagnosed`` report with this reason instead of failing."""


@dataclass(frozen=True)
class Observations:
    """All observables of one dataset (or of a split of it).

    - ``loco``: one row per used locomotion trial: ``trial, setup, amplitude,
      frequency_hz, speed_mm_s, vertical_sd_mm, claw_amplitude_mm`` (the last: measured
      claw stroke amplitude relative to the body, half peak-to-peak, from the claw tracks;
      NaN without claw tracks), ``claw_p_slip`` (measured per-stroke backward-slip
      probability p_backward / (p_stick + p_backward) from claws/fractions.csv: the
      propulsion-stroke outcomes, forward slip being the reset; NaN without claw states) and
      ``vertical_excess_mm`` (:func:`vertical_excess_mm`).
    - ``claws``: per trial ``trial, setup, amplitude, frequency_hz, p_forward, p_stick,
      p_backward`` (or None).
    - ``bench``: per sample ``trial, cycle, input_mm, output_mm`` (or None).
    - ``sweep``: per trial ``trial, frequency_hz, amplitude, amplitude_mm`` (mean over the
      output roles; or None).
    - ``stopping``: per stopping trial ``trial, v0_mm_s, decel_mm_s2, se_decel_mm_s2``
      (from friction/stopping.csv; or None).
    - ``waveform``: per trial ``trial`` + ``w00..w19``: body velocity folded on the stroke
      phase (period 1/(2f)), divided by the trial mean speed, aligned so the fundamental
      of the stroke has the phase of |sin| (the drive phase itself is unknown) (or None).
    """

    name: str
    geometry: Geometry
    loco: pd.DataFrame
    claws: pd.DataFrame | None = None
    bench: pd.DataFrame | None = None
    sweep: pd.DataFrame | None = None
    waveform: pd.DataFrame | None = None
    stopping: pd.DataFrame | None = None
    notes: list[str] = field(default_factory=list)
    claw_threshold_mm_s: float = PAPER_CLAW_THRESHOLD_MM_S
    """Threshold (mm/s) the measured claw states were classified with (locomotion.json)."""

    def subset(self, loco_trials: set[str] | None = None, bench_cycles: set[tuple[str, int]] | None = None,
               sweep_trials: set[str] | None = None) -> Observations:
        """Copy restricted to the given locomotion trials (also filters claws, waveform),
        bench (trial, cycle) pairs and sweep trials; ``None`` keeps everything."""
        ch: dict = {}
        if loco_trials is not None:
            ch["loco"] = self.loco[self.loco["trial"].isin(loco_trials)].reset_index(drop=True)
            for k in ("claws", "waveform"):
                df = getattr(self, k)
                if df is not None:
                    ch[k] = df[df["trial"].isin(loco_trials)].reset_index(drop=True)
        if bench_cycles is not None and self.bench is not None:
            key = list(zip(self.bench["trial"], self.bench["cycle"], strict=True))
            ch["bench"] = self.bench[[k in bench_cycles for k in key]].reset_index(drop=True)
        if sweep_trials is not None and self.sweep is not None:
            ch["sweep"] = self.sweep[self.sweep["trial"].isin(sweep_trials)].reset_index(drop=True)
        return replace(self, **ch)


def _read_csv(path: Path, required: tuple[str, ...]) -> pd.DataFrame:
    try:
        df = read_result_csv(path)
    except Exception as exc:  # noqa: BLE001 - unreadable file is bad input
        raise DataError(f"{path}: cannot read table ({exc})") from None
    miss = [c for c in required if c not in df.columns]
    if miss:
        raise DataError(f"{path}: missing column(s) {', '.join(miss)}")
    return df


def read_geometry(raw_dir: PathLike) -> Geometry:
    """Design geometry from ``raw_dir/dataset.yaml`` and the bench drive frequency from
    ``raw_dir/trials.csv`` (NaN when there is no bench trial). Lengths in mm."""
    import math

    from threep_analysis.io.paths import dataset_file
    from threep_analysis.io.validate import load_yaml

    raw = Path(raw_dir)
    p, why = dataset_file(raw, "dataset.yaml")
    if why or p is None:
        raise DataError(f"{raw}/dataset.yaml: {why}")
    meta, issues = load_yaml(p)  # the project's bounded safe loader
    if meta is None and issues:
        raise DataError(f"{p}, {issues[0].location or 'file'}: {issues[0].message}")
    try:
        rob = meta["robot"]
        geo = Geometry(float(rob["link_length_mm"]), float(rob["alpha0_deg"]),
                       float(rob["input_amplitude_um"]) * 1e-3)
        if not all(math.isfinite(v) for v in (geo.link_length_mm, geo.alpha0_deg,
                                              geo.input_amplitude_mm)):
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{p}, key robot.link_length_mm / alpha0_deg / input_amplitude_um: "
                        "missing or not a finite number") from None
    tp, why = dataset_file(raw, "trials.csv")
    if why or tp is None:
        raise DataError(f"{raw}/trials.csv: {why}")
    if tp.is_file():
        from threep_analysis.io.validate import read_trials_raw

        t, _issues = read_trials_raw(tp)  # bounded, cells as text (validated before)
        if t is not None and {"experiment", "frequency_hz"} <= set(t.columns):
            fb = pd.to_numeric(t.loc[t["experiment"] == "transmission_bench", "frequency_hz"],
                               errors="coerce")
            if fb.notna().any():
                geo = replace(geo, bench_frequency_hz=float(fb.median()))
    return geo


def fold_waveform(time_s: np.ndarray, vel_mm_s: np.ndarray, frequency_hz: float,
                  n_bins: int = N_PHASE_BINS) -> np.ndarray:
    """Body velocity folded on the stroke phase, normalized by its mean, aligned to |sin|.

    The stroke period is 1/(2 f) (two mirror-image strokes per drive cycle). The phase
    origin is set by the complex amplitude of the stroke fundamental: after alignment
    its phase equals that of |sin(theta)| (minimum speed at phase 0). NaN samples are
    ignored. Returns ``n_bins`` values (NaN where a bin is empty or the mean is ~0).
    """
    t = np.asarray(time_s, float)
    v = np.asarray(vel_mm_s, float)
    ok = np.isfinite(t) & np.isfinite(v)
    out = np.full(n_bins, np.nan)
    if ok.sum() < 4 * n_bins:
        return out
    t, v = t[ok], v[ok]
    m = float(np.mean(v))
    if abs(m) < 1e-9:
        return out
    ph = 2.0 * np.pi * 2.0 * frequency_hz * t  # stroke phase (rad)
    c = np.mean((v - m) * np.exp(-1j * ph))
    # fundamental of v is ~ cos(ph + arg c); |sin| - 2/pi has fundamental ~ -cos(x), so
    # the aligned stroke phase is x = ph + arg(c) - pi
    x = np.mod((ph + np.angle(c) - np.pi) / (2.0 * np.pi), 1.0)
    b = np.minimum((x * n_bins).astype(int), n_bins - 1)
    s = np.bincount(b, weights=v, minlength=n_bins)
    n = np.bincount(b, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(n > 0, s / np.maximum(n, 1), np.nan) / m
    return out


def _claw_amplitudes(tracks_path: Path, trials: pd.DataFrame) -> pd.Series | None:
    """Measured claw stroke amplitude (mm) per trial: half peak-to-peak of the periodic part
    of the claw-body distance in the horizontal plane, mean of the two claws."""
    if not tracks_path.is_file():
        return None
    cols = ["trial", "time_s"] + [f"{r}_{x}_mm" for r in ("body", "claw_front", "claw_rear") for x in "xy"]
    try:
        df = pd.read_parquet(tracks_path, columns=cols)
    except Exception:  # noqa: BLE001 - no claw tracks: amplitude not measured
        return None
    fmap = {str(k): float(v) for k, v in trials.set_index("trial")["frequency_hz"].items()}
    amps = claw_amplitudes(df, fmap)
    return amps[amps.index.isin(list(fmap))]


def smooth_claw_amplitude(loco: pd.DataFrame, degree: int = 2) -> np.ndarray:
    """Per-trial claw amplitude replaced by a smooth function of frequency per drive
    amplitude (least-squares polynomial of ``degree`` in f over all setups and trials: the
    setup does not change the drive). Removes the per-trial measurement scatter (~0.5 %)
    that would otherwise enter the sim's prediction. NaN where nothing was measured."""
    out = np.full(len(loco), np.nan)
    raw = loco["claw_amplitude_raw_mm"].to_numpy(float)
    f = loco["frequency_hz"].to_numpy(float)
    for a in np.unique(loco["amplitude"].to_numpy(float)):
        m = np.isclose(loco["amplitude"].to_numpy(float), a)
        ok = m & np.isfinite(raw)
        if ok.sum() == 0:
            continue
        deg = int(min(degree, np.unique(f[ok]).size - 1))
        c = np.polynomial.polynomial.polyfit(f[ok], raw[ok], max(deg, 0))
        out[m] = np.polynomial.polynomial.polyval(f[m], c)
    return out


def vertical_excess_mm(loco: pd.DataFrame) -> np.ndarray:
    """Per trial: the vertical oscillation sd (mm) above a robust linear trend in frequency,
    clipped at 0 (the excitation of a vertical body mode; the sim has none).

    The trend is fitted per (setup, drive amplitude) to the condition-mean vertical sd by
    iteratively reweighted least squares (Tukey biweight on the MAD scale, 5 passes), so a
    narrow resonance peak does not pull it up. NaN where the vertical sd is not measured."""
    out = np.full(len(loco), np.nan)
    vs = loco["vertical_sd_mm"].to_numpy(float)
    for _, g in loco.groupby(["setup", "amplitude"], sort=True):
        ok = g.index[np.isfinite(vs[g.index])]
        if ok.size == 0:
            continue
        cm = g.loc[ok].groupby("frequency_hz")["vertical_sd_mm"].mean()
        f, y = cm.index.to_numpy(float), cm.to_numpy(float)
        w = np.ones_like(y)
        coef = np.array([float(np.median(y)), 0.0])
        if f.size >= 3:
            for _ in range(5):
                coef = np.polynomial.polynomial.polyfit(f, y, 1, w=np.sqrt(w))
                r = y - np.polynomial.polynomial.polyval(f, coef)
                s = 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-9
                u = r / (4.685 * s)
                w = np.where(np.abs(u) < 1, (1 - u**2) ** 2, 0.0) + 1e-6
        trend = np.polynomial.polynomial.polyval(g.loc[ok, "frequency_hz"].to_numpy(float), coef)
        out[ok] = np.maximum(vs[ok] - np.maximum(trend, 0.0), 0.0)
    return out


def _waveforms(kin_path: Path, trials: pd.DataFrame) -> pd.DataFrame | None:
    if not kin_path.is_file():
        return None
    kin = pd.read_parquet(kin_path, columns=["trial", "time_s", "body_vel_kf_mm_s"])
    fmap = trials.set_index("trial")["frequency_hz"].to_dict()
    rows = []
    for tid, g in kin.groupby("trial", sort=True):  # per trial (vectorized inside)
        if tid not in fmap:
            continue
        w = fold_waveform(g["time_s"].to_numpy(float), g["body_vel_kf_mm_s"].to_numpy(float),
                          float(fmap[tid]))
        rows.append([tid, *w])
    cols = ["trial"] + [f"w{i:02d}" for i in range(N_PHASE_BINS)]
    return pd.DataFrame(rows, columns=cols)


def load_observations(results_dir: PathLike, raw_dir: PathLike, name: str | None = None,
                      waveform: bool = True) -> Observations:
    """Read the measured observables of one dataset.

    ``results_dir`` is ``results/<dataset>`` (needs ``locomotion/trials.csv``; optional
    ``claws/fractions.csv``, ``transmission/bench.csv``, ``transmission/sweep.csv``,
    ``locomotion/kinematics.parquet``); ``raw_dir`` the raw dataset folder (geometry).
    Only trials with ``used`` true enter. Bench samples get a ``cycle`` index from the
    bench drive frequency (or 10 equal time blocks per trial when it is unknown).
    """
    res = Path(results_dir)
    geo = read_geometry(raw_dir)
    notes: list[str] = []
    tp = res / "locomotion" / "trials.csv"
    if not tp.is_file():
        raise DataError(f"{tp}: not found (run the locomotion stage first)")
    t = _read_csv(tp, ("trial", "setup", "amplitude", "frequency_hz", "mean_speed_mm_s",
                       "vertical_sd_mm", "used"))
    used = t["used"].astype(str).str.lower().isin(("true", "1"))
    n_ex = int((~used).sum())
    if n_ex:
        notes.append(f"{n_ex} locomotion trial(s) not used by the measurement stage (reasons in "
                     "locomotion/trials.csv)")
    t = t[used & np.isfinite(t["mean_speed_mm_s"].astype(float))].copy()
    if t.empty:
        raise NotDiagnosable("locomotion/trials.csv: no usable locomotion trial (the "
                             f"locomotion stage used none of its {len(used)} trial(s); reasons in that file)")
    loco = pd.DataFrame({
        "trial": t["trial"].astype(str), "setup": t["setup"].astype(str),
        "amplitude": t["amplitude"].astype(float), "frequency_hz": t["frequency_hz"].astype(float),
        "speed_mm_s": t["mean_speed_mm_s"].astype(float),
        "vertical_sd_mm": t["vertical_sd_mm"].astype(float)}).sort_values("trial").reset_index(drop=True)
    claws = None
    cp = res / "claws" / "fractions.csv"
    if cp.is_file():
        c = _read_csv(cp, ("trial", "frequency_hz", "p_forward", "p_stick", "p_backward"))
        c["trial"] = c["trial"].astype(str)
        claws = c.merge(loco[["trial", "setup", "amplitude"]], on="trial", how="inner",
                        suffixes=("_x", ""))
        claws = claws[["trial", "setup", "amplitude", "frequency_hz", "p_forward", "p_stick",
                       "p_backward"]].sort_values("trial").reset_index(drop=True)
    bench = None
    bp = res / "transmission" / "bench.csv"
    if bp.is_file():
        b = _read_csv(bp, ("trial", "time_s", "input_mm", "output_mm"))
        b = b.astype({c: float for c in ("time_s", "input_mm", "output_mm")})  # header-only
        b = b[np.isfinite(b["input_mm"]) & np.isfinite(b["output_mm"])].copy()
        b["trial"] = b["trial"].astype(str)
        if np.isfinite(geo.bench_frequency_hz) and geo.bench_frequency_hz > 0:
            t0 = b.groupby("trial")["time_s"].transform("min")
            b["cycle"] = np.floor((b["time_s"] - t0) * geo.bench_frequency_hz).astype(int)
        else:
            r = b.groupby("trial")["time_s"].rank(pct=True)
            b["cycle"] = np.minimum((r * 10).astype(int), 9)
        bench = b[["trial", "cycle", "time_s", "input_mm", "output_mm"]].reset_index(drop=True)
        if bench.empty:
            bench = None
    sweep = None
    sp = res / "transmission" / "sweep.csv"
    if sp.is_file():
        s = _read_csv(sp, ("trial", "frequency_hz", "amplitude", "amplitude_mm"))
        if not s.empty:
            sweep = s.groupby("trial", sort=True).agg(
                frequency_hz=("frequency_hz", "first"), amplitude=("amplitude", "first"),
                amplitude_mm=("amplitude_mm", "mean")).reset_index()
            sweep["trial"] = sweep["trial"].astype(str)
    amp = _claw_amplitudes(res / "tracks" / "locomotion.parquet", loco)
    loco["claw_amplitude_raw_mm"] = loco["trial"].map(amp) if amp is not None else np.nan
    loco["claw_amplitude_mm"] = smooth_claw_amplitude(loco)
    if amp is None or not np.isfinite(loco["claw_amplitude_mm"]).any():
        notes.append("no claw tracks: the sim takes the claw amplitude from the transmission model")
    if claws is not None and not claws.empty:
        c = claws.set_index("trial")
        den = (c["p_stick"] + c["p_backward"]).astype(float)
        ps = (c["p_backward"].astype(float) / den.where(den > 0)).clip(0.0, 1.0)
        loco["claw_p_slip"] = loco["trial"].map(ps).astype(float)
    else:
        loco["claw_p_slip"] = np.nan
    loco["vertical_excess_mm"] = vertical_excess_mm(loco)
    wf = _waveforms(res / "locomotion" / "kinematics.parquet", loco) if waveform else None
    stop = None
    stp = res / "friction" / "stopping.csv"
    if stp.is_file():
        st = _read_csv(stp, ("trial", "v0_mm_s", "decel_mm_s2", "se_decel_mm_s2"))
        st = st[np.isfinite(st["decel_mm_s2"]) & np.isfinite(st["v0_mm_s"])]
        stop = st[["trial", "v0_mm_s", "decel_mm_s2", "se_decel_mm_s2"]].reset_index(drop=True)
    return Observations(name or res.name, geo, loco, claws, bench, sweep, wf, stop, notes,
                        claw_threshold_mm_s=claw_threshold_mm_s(res))
