"""Generate a complete raw dataset (raw-data contract, docs/data-format.md) and its
separate ground-truth JSON from the virtual lab.

Entry point: :func:`generate_dataset`. Files are written only through the io writers
(``threep_analysis.io``) and ``threep_analysis.atomic``, into a hidden sibling folder that
is renamed onto the dataset folder at the end, together with the truth file: an
interrupted generation (an exception, SIGINT, SIGTERM) leaves neither. Each trial has its own random
stream seeded from ``(seed, trial id)``, so switching an effect changes only the trials
that effect acts on, and the same seed/preset/effects/version gives byte-identical files.
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from threep_analysis import __version__ as _pkg_version
from threep_analysis.atomic import atomic_path, write_json
from threep_analysis.io.dataset import write_dataset_yaml, write_trials_csv
from threep_analysis.io.dlt import write_coefs
from threep_analysis.io.dltdv import write_xypts, write_xyzpts, write_xyzres
from threep_analysis.io.errors import DataError
from threep_analysis.io.forces import write_force
from threep_analysis.lab import instruments as ins
from threep_analysis.lab import truth as tr
from threep_analysis.lab.dynamics import draw_contacts, param_vector, simulate
from threep_analysis.lab.params import (
    DEFAULT_PARAMETERS,
    EFFECTS,
    PRESETS,
    RANDOM_RANGES,
    derived,
    draw_parameters,
    resolve_effects,
)
from threep_analysis.lab.transmission import effective_length_mm, input_mm, output_mm
from threep_analysis.progress import ProgressCallback

__all__ = ["EFFECTS", "PRESETS", "DEFAULT_PARAMETERS", "RANDOM_RANGES", "dataset_parameters",
           "expected_speeds", "generate_dataset"]

LAB_VERSION = "7"
DT_MAX_S = 2e-5
N_DRAWS = 200_000
ENSEMBLE_DRAWS = 8192  # asperity draws per claw of an ensemble run (recycled)
_NO_WALL = (np.array([1e12]), np.zeros(1), np.zeros(1))


def _rng(seed: int, key: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(key.encode())])


def _contacts(rng, p, eff):
    hf, sf, rf = draw_contacts(rng, p, eff["claw_slip"], N_DRAWS)
    hr, sr, rr = draw_contacts(rng, p, eff["claw_slip"], N_DRAWS)
    return hf, sf, rf, hr, sr, rr


def _steps_per_frame(frequency_hz: float, frames_per_cycle: int = 20) -> int:
    return max(10, int(np.ceil(1.0 / (frames_per_cycle * frequency_hz * DT_MAX_S))))


def _heading(rng, s_mm: np.ndarray, p: dict) -> np.ndarray:
    """Heading (rad) along the path: path curvature is an AR(1) (OU-like) process in
    distance with sd ``heading_curvature_sd_per_mm`` and correlation length
    ``heading_correlation_mm``."""
    from scipy.signal import lfilter

    ds = np.diff(s_mm, prepend=s_mm[0])
    a = float(np.clip(np.exp(-np.mean(np.abs(ds)) / p["heading_correlation_mm"]), 0, 0.999999))
    sd = p["heading_curvature_sd_per_mm"]
    noise = rng.normal(0.0, 1.0, len(s_mm))
    kappa = lfilter([np.sqrt(1 - a**2) * sd], [1.0, -a], noise)
    kappa = kappa + rng.normal(0.0, sd) * a ** np.arange(len(s_mm))
    return np.cumsum(kappa * ds) + rng.normal(0.0, 0.05)


def _loco_sim(rng, wrng, setup, amp, f, p, d, eff, warm, cyc, cosine_output, n_draws):
    """One noise-free locomotion run: kernel output at 20 frames per cycle after ``warm``
    warm-up cycles (``cyc`` cycles kept)."""
    k = _steps_per_frame(f)
    dt = 1.0 / (20 * f * k)
    n = (warm + cyc) * 20 * k
    hf, sf, rf = draw_contacts(rng, p, eff["claw_slip"], n_draws)
    hr, sr, rr = draw_contacts(rng, p, eff["claw_slip"], n_draws)
    tunnel = setup == "tunnel"
    lam = p["wall_collision_rate_per_mm"] * eff["wall_contact"]
    if tunnel and lam > 0:
        ws = np.cumsum(wrng.exponential(1.0 / lam, 2000))
        wl = np.clip(p["wall_collision_speed_loss"] * wrng.uniform(0.5, 1.5, 2000), 0, 0.9)
        wlen = wrng.exponential(p["wall_rub_length_mm"], 2000)
        walls = (ws, wl, wlen)
    else:
        walls = _NO_WALL
    pv = param_vector(p, d, eff, frequency_hz=f, amplitude=amp,
                      tunnel=tunnel and eff["wall_contact"] > 0, cosine_output=cosine_output)
    o, _ = simulate(pv, dt, n, k, hf, sf, rf, hr, sr, rr, *walls)
    return o[warm * 20:]


def _ensemble_speed(setup: str, f: float, p, d, eff, plan, seed, cosine_output) -> tuple:
    """Expected (ensemble-mean) speed of a full-amplitude trial, its standard error
    (mm/s) and the number of runs, from extra truth-only noise-free runs with independent
    claw/wall draws.

    Two-stage design (the number of runs never depends on the mean it estimates):
    ``dip_ensemble_pilot_runs`` pilot runs give the spread ``s0``; the ensemble then has
    ``ceil((s0 / (dip_ensemble_rel_se * mean0))**2)`` runs, at least the pilot and at most
    what ``dip_ensemble_max_steps`` kernel steps allow (never fewer than 2). The mean and
    s.e. are over all runs. (Before LAB_VERSION 5 runs were added in pairs until the s.e.
    of the runs so far fell below the target, which stopped at 2 runs whenever two runs
    happened to agree and biased both the mean and its s.e. in the stochastic band.)
    Deterministic for a seed.
    """
    k = _steps_per_frame(f)
    cyc, warm = plan["dip_ensemble_cycles"], plan["dip_ensemble_warmup_cycles"]
    steps_per_run = (warm + cyc) * 20 * k
    n_max = max(2, int(plan["dip_ensemble_max_steps"] // steps_per_run))
    n_pilot = min(max(2, int(plan["dip_ensemble_pilot_runs"])), n_max)

    def run(j: int) -> float:
        key = f"ensemble_{setup}_f{int(f):03d}_e{j}"
        o = _loco_sim(_rng(seed, key), _rng(seed, key + "/walls"), setup, 1.0, f, p, d, eff,
                      warm, cyc, cosine_output, ENSEMBLE_DRAWS)
        return float((o[-1, 0] - o[0, 0]) * f / cyc)

    v = [run(j) for j in range(n_pilot)]
    m0, s0 = float(np.mean(v)), float(np.std(v, ddof=1))
    target = plan["dip_ensemble_rel_se"] * max(abs(m0), 1e-9)
    n = int(np.clip(np.ceil((s0 / target) ** 2), n_pilot, n_max))
    v += [run(j) for j in range(n_pilot, n)]
    a = np.asarray(v)
    return float(a.mean()), float(a.std(ddof=1) / np.sqrt(len(a))), len(a)


def _ensemble_conditions(plan: dict) -> list[str]:
    """The setups of ``plan`` run at full amplitude (one ensemble per frequency each)."""
    return [setup for setup, amp in plan["loc_conditions"] if amp == 1.0]


def _ensembles(p, d, eff, plan, seed, cosine_output,
               done: Callable[[str], None] | None = None) -> dict[str, dict[float, tuple]]:
    """:func:`_ensemble_speed` of every full-amplitude setup and frequency of ``plan``;
    ``done(label)`` after each (progress only)."""
    out: dict[str, dict[float, tuple]] = {}
    for setup in _ensemble_conditions(plan):
        out[setup] = {}
        for f in plan["loc_frequencies_hz"]:
            out[setup][float(f)] = _ensemble_speed(setup, float(f), p, d, eff, plan, seed,
                                                   cosine_output)
            if done is not None:
                done(f"expected-speed ensemble {setup} {float(f):g} Hz")
    return out


def dataset_parameters(seed: int, randomize: bool = False) -> tuple[dict, dict]:
    """The physical constants ``(p, derived(p))`` that :func:`generate_dataset` uses for
    ``seed`` (the defaults unless ``randomize``)."""
    p = draw_parameters(_rng(seed, "parameters") if randomize else None)
    return p, derived(p)


def expected_speeds(seed: int, preset: str = "paper", effects: dict[str, float] | None = None,
                    randomize: bool = False, rel_se: float | None = None,
                    max_steps_factor: float = 1.0) -> dict[str, dict[float, tuple[float, float, int]]]:
    """Expected full-amplitude speed (mm/s), its s.e. and number of runs, per setup and
    frequency of ``preset``, for the dataset that :func:`generate_dataset` would write
    with the same ``seed``, ``effects`` and ``randomize`` (truth-only ensemble runs; the
    truth file's ``ensemble_speed_mm_s`` for the same arguments). ``rel_se`` and
    ``max_steps_factor`` tighten the ensemble's target s.e. and step budget (e.g. to
    compare the same dataset with an effect switched off: the runs share their random
    streams, so the difference is paired)."""
    plan = dict(PRESETS[preset])
    if rel_se is not None:
        plan["dip_ensemble_rel_se"] = float(rel_se)
    plan["dip_ensemble_max_steps"] = int(plan["dip_ensemble_max_steps"] * max_steps_factor)
    p, d = dataset_parameters(seed, randomize)
    return _ensembles(p, d, resolve_effects(effects), plan, seed, False)


def _locomotion(out_dir, rel, trial, setup, amp, f, p, d, eff, plan, seed, coefs,
                as_xyz, cosine_output=False):
    rng = _rng(seed, trial)
    o = _loco_sim(rng, _rng(seed, trial + "/walls"), setup, amp, f, p, d, eff,
                  plan["warmup_cycles"], plan["loc_cycles"], cosine_output, N_DRAWS)
    cyc = plan["loc_cycles"]
    nfr = o.shape[0]
    t = np.arange(nfr) / (20 * f)
    s = o[:, 0]
    x0 = rng.uniform(-10.0, 0.0)
    hrng = _rng(seed, trial + "/heading")
    if setup == "free":
        psi = _heading(hrng, s - s[0], p)
        ds = np.diff(s, prepend=s[0])
        bx = x0 + np.cumsum(ds * np.cos(psi))
        by = rng.uniform(-5, 5) + np.cumsum(ds * np.sin(psi))
    else:
        psi = np.zeros(nfr)
        bx = x0 + (s - s[0])
        wob = np.cumsum(hrng.normal(0, 0.02, nfr))
        by = 0.4 * np.tanh(wob)
    zb = o[:, 2]
    ch, sh = np.cos(psi), np.sin(psi)
    body = np.column_stack([bx, by, 2.5 + zb])
    cf = np.column_stack([bx + (o[:, 3] - s) * ch, by + (o[:, 3] - s) * sh, 0.3 + zb])
    cr = np.column_stack([bx + (o[:, 4] - s) * ch, by + (o[:, 4] - s) * sh, 0.3 + zb])
    orng = _rng(seed, trial + "/camera")
    pts = {}
    for name, xyz in (("pt1", body), ("pt2", cf), ("pt3", cr)):
        pts[name] = ins.observe(orng, coefs, xyz, p["pixel_noise_px"],
                                p["dropout_rate_per_frame"], p["dropout_mean_frames"])
    if as_xyz:
        xyz, res = {}, {}
        for name, uv in pts.items():
            xyz[name], res[name] = ins.to_xyz(coefs, uv)
        file = f"{rel}/{trial}xyzpts.csv"
        write_xyzpts(out_dir / file, xyz)
        write_xyzres(out_dir / f"{rel}/{trial}xyzres.csv", res)
    else:
        file = f"{rel}/{trial}xypts.csv"
        write_xypts(out_dir / file, pts)
    speed = float((s[-1] - s[0]) / (t[-1] - t[0]))
    fr = tr.claw_fractions(o[:, 5:7])
    truth = {"mean_speed_mm_s": speed, "vertical_sd_mm": float(np.std(zb)),
             "claw_fractions": fr, "n_cycles": cyc, "setup": setup, "amplitude": float(amp),
             "frequency_hz": float(f),
             "airborne_fraction": float(np.mean(o[:, 8] <= 0.0)),
             "within_cycle": tr.within_cycle(o[:, 1], f)}
    row = {"trial": trial, "experiment": "locomotion", "setup": setup,
           "frequency_hz": float(f), "amplitude": float(amp), "rate_hz": 20.0 * f,
           "file": file}
    return row, truth


def _stopping(out_dir, trial, v0, p, d, eff, plan, seed, coefs):
    rng = _rng(seed, trial)
    rate = plan["stopping_rate_hz"]
    k = int(round(1.0 / (rate * DT_MAX_S)))
    dt = 1.0 / (rate * k)
    dur = 1.3 * v0 / (d["mu_minus"] * 9806.65) + 0.03
    n = int(dur / dt)
    pv = param_vector(p, d, eff, v0_mm_s=v0)
    o, _ = simulate(pv, dt, n, k, *_contacts(rng, p, eff), *_NO_WALL)
    t = np.arange(o.shape[0]) / rate
    x0 = rng.uniform(20, 40)
    body = np.column_stack([x0 + o[:, 0], np.full(len(t), rng.uniform(-3, 3)), 2.5 + o[:, 2]])
    orng = _rng(seed, trial + "/camera")
    uv = ins.observe(orng, coefs, body, p["pixel_noise_px"], p["dropout_rate_per_frame"],
                     p["dropout_mean_frames"])
    file = f"stopping/{trial}xypts.csv"
    write_xypts(out_dir / file, {"pt1": uv})
    a = tr.stopping_deceleration(t, o[:, 0], o[:, 1])
    row = {"trial": trial, "experiment": "stopping", "setup": "free", "frequency_hz": None,
           "amplitude": 0.0, "rate_hz": rate, "file": file}
    return row, {"initial_speed_mm_s": v0, "deceleration_mm_s2": a}


SELF_PULL_SAMPLES_PER_CYCLE = 64
"""Force-sensor samples per drive cycle of the self-pull test."""


def drag_sim(rng: np.random.Generator, p: dict, d: dict, eff: dict, plan: dict) -> np.ndarray:
    """Noise-free drag test (stage at ``stage_speed_mm_s`` pulling the robot through the
    drag wire): kernel output sampled at ``drag_rate_hz``."""
    rate = plan["drag_rate_hz"]
    k = int(round(1.0 / (rate * DT_MAX_S)))
    dt = 1.0 / (rate * k)
    pv = param_vector(p, d, eff, wire_stiffness_mN_per_mm=p["drag_wire_stiffness_mN_per_mm"],
                      anchor_speed_mm_s=-p["stage_speed_mm_s"])
    o, _ = simulate(pv, dt, int(plan["drag_duration_s"] / dt), k, *_contacts(rng, p, eff),
                    *_NO_WALL)
    return o


def self_pull_sim(rng: np.random.Generator, p: dict, d: dict, eff: dict, plan: dict) -> np.ndarray:
    """Noise-free self-pull test (full drive at ``self_pull_frequency_hz`` against the fixed
    sensor): kernel output, :data:`SELF_PULL_SAMPLES_PER_CYCLE` samples per cycle."""
    f, spc = plan["self_pull_frequency_hz"], SELF_PULL_SAMPLES_PER_CYCLE
    k = max(1, int(np.ceil(1.0 / (spc * f * DT_MAX_S))))
    dt = 1.0 / (spc * f * k)
    n = int(plan["self_pull_duration_s"] * f) * spc * k
    pv = param_vector(p, d, eff, frequency_hz=f, amplitude=1.0,
                      wire_stiffness_mN_per_mm=p["wire_stiffness_mN_per_mm"])
    o, _ = simulate(pv, dt, n, k, *_contacts(rng, p, eff), *_NO_WALL)
    return o


def _drag(out_dir, trial, p, d, eff, plan, seed):
    rate = plan["drag_rate_hz"]
    o = drag_sim(_rng(seed, trial), p, d, eff, plan)
    t = np.arange(o.shape[0]) / rate
    srng = _rng(seed, trial + "/sensor")
    force = ins.force_trace(srng, o[:, 7], p["force_noise_sd_mN"], p["force_drift_mN"])
    file = f"force/{trial}.csv"
    write_force(out_dir / file, t, force, stage_mm=p["stage_speed_mm_s"] * t)
    row = {"trial": trial, "experiment": "claw_drag", "setup": "stage", "frequency_hz": None,
           "amplitude": 0.0, "rate_hz": rate, "file": file}
    return row, tr.drag_peaks(o[:, 7])


def _self_pull(out_dir, trial, p, d, eff, plan, seed):
    f = plan["self_pull_frequency_hz"]
    rate = SELF_PULL_SAMPLES_PER_CYCLE * f
    o = self_pull_sim(_rng(seed, trial), p, d, eff, plan)
    t = np.arange(o.shape[0]) / rate
    srng = _rng(seed, trial + "/sensor")
    force = ins.force_trace(srng, o[:, 7], p["force_noise_sd_mN"], p["force_drift_mN"])
    file = f"force/{trial}.csv"
    write_force(out_dir / file, t, force)
    row = {"trial": trial, "experiment": "claw_self_pull", "setup": "stage",
           "frequency_hz": f, "amplitude": 1.0, "rate_hz": rate, "file": file}
    return row, tr.cycle_peaks(o[:, 7], SELF_PULL_SAMPLES_PER_CYCLE, int(0.3 * f))


def _bench(out_dir, trial, kind, f, amp, n_cycles, p, eff, seed):
    """Transmission bench (input/output) or sweep (front/rear outputs), one camera."""
    rng = _rng(seed, trial)
    rate = 20.0 * f if kind == "sweep" else 100.0 * f
    n = int(round(n_cycles * rate / f))
    t = np.arange(n) / rate
    li = input_mm(t, f, amp, p, eff["amplitude_rolloff"])
    lo = output_mm(li, effective_length_mm(p, eff["transmission_compliance"]), p["alpha0_deg"])
    mmpp = p["bench_mm_per_px"]
    noise = p["pixel_noise_px"]
    u0, v0 = rng.uniform(500, 700), rng.uniform(300, 400)
    if kind == "bench":
        a = np.column_stack([u0 + li / mmpp, np.full(n, v0 - 200.0)])
        b = np.column_stack([np.full(n, u0 + 150.0), v0 + lo / mmpp])
        names = ("pt1", "pt2")
    else:
        a = np.column_stack([np.full(n, u0), v0 + 250.0 + lo / mmpp])
        b = np.column_stack([np.full(n, u0 + 10.0), v0 - 250.0 - lo / mmpp])
        names = ("pt1", "pt2")
    pts = {}
    for name, uv in zip(names, (a, b), strict=True):
        uv = uv + rng.normal(0.0, noise, uv.shape)
        m = ins.dropouts(rng, n, p["dropout_rate_per_frame"], p["dropout_mean_frames"])
        uv[m] = np.nan
        pts[name] = uv[:, None, :]
    file = f"transmission/{trial}xypts.csv"
    write_xypts(out_dir / file, pts)
    row = {"trial": trial, "experiment": f"transmission_{kind}", "setup": "bench",
           "frequency_hz": float(f), "amplitude": float(amp), "rate_hz": rate, "file": file}
    amp_out = float((lo.max() - lo.min()) / 2.0)
    return row, {"output_amplitude_mm": amp_out, "input_amplitude_mm": float(li.max())}


def _dataset_meta(name: str, p: dict) -> dict:
    """dataset.yaml content (docs/data-format.md)."""
    return {
        "format_version": 1,
        "name": name,
        "units": {"length": "mm", "time": "s", "force": "mN", "mass": "mg"},
        "robot": {
            "mass_mg": round(p["mass_mg"], 6),
            "body_length_mm": round(p["body_length_mm"], 6),
            "link_length_mm": round(p["link_length_mm"], 6),
            "alpha0_deg": round(p["alpha0_deg"], 6),
            "input_amplitude_um": round(p["input_swing_um"], 6),  # full swing from rest
        },
        "instruments": {
            "cameras": {"count": 2, "calibration": "calibration/rigDLTcoefs.csv",
                        "image_origin": "bottom_left",
                        "image_height_px": [ins.IMAGE_H_PX, ins.IMAGE_H_PX]},
            "bench_camera": {"mm_per_px": round(p["bench_mm_per_px"], 9)},
            "force_sensor": {"rating_mN": 500.0},
            "stage": {"speed_mm_s": round(p["stage_speed_mm_s"], 6)},
        },
        "points": {
            "locomotion": {"body": "pt1", "claw_front": "pt2", "claw_rear": "pt3"},
            "stopping": {"body": "pt1"},
            "transmission_bench": {"input": "pt1", "output": "pt2"},
            "transmission_sweep": {"output_front": "pt1", "output_rear": "pt2"},
        },
        "coordinates": {"x": "fore-aft, forward positive", "y": "lateral",
                        "z": "vertical, up positive"},
    }


_PARTIAL = "partial"
_REPLACED = "replaced"


def _staging(out_dir: Path) -> tuple[Path, Path]:
    """``(final, work)``: the dataset folder (symlinks resolved) and the hidden sibling the
    dataset is written into, ``.<name>.partial-<pid>``. Leftovers of killed generations of
    the same folder (their process gone) are removed first."""
    final = Path(os.path.realpath(out_dir))
    final.parent.mkdir(parents=True, exist_ok=True)
    for kind in (_PARTIAL, _REPLACED):
        for old in final.parent.glob(f".{glob.escape(final.name)}.{kind}-*"):
            pid = old.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)) and old.is_dir() and not old.is_symlink():
                shutil.rmtree(old, ignore_errors=True)
    work = final.parent / f".{final.name}.{_PARTIAL}-{os.getpid()}"
    if work.exists():
        shutil.rmtree(work)
    return final, work


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _commit(work: Path, final: Path) -> None:
    """Rename the finished ``work`` folder onto ``final``; an existing ``final`` (--force)
    is moved aside first and then deleted, as a whole."""
    old = None
    if final.exists():
        old = final.parent / f".{final.name}.{_REPLACED}-{os.getpid()}"
        os.rename(final, old)
    os.rename(work, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Block SIGINT, SIGTERM and SIGHUP (delivered when the block ends) where the platform
    can."""
    sigs = {signal.SIGINT, signal.SIGTERM} | ({signal.SIGHUP} if hasattr(signal, "SIGHUP")
                                              else set())
    can = hasattr(signal, "pthread_sigmask")
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs) if can else None
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _inside(child: Path, parent: Path) -> bool:
    try:
        child.relative_to(parent)
        return True
    except ValueError:
        return False


def generate_dataset(out_dir: Path, truth_path: Path, seed: int, preset: str = "paper",
                     effects: dict[str, float] | None = None,
                     randomize: bool = False, cosine_output: bool = False,
                     progress: ProgressCallback | None = None) -> dict:
    """Write a raw dataset to ``out_dir`` and its truth JSON to ``truth_path``.

    ``effects`` maps effect name -> strength (0 off, 1 default; missing names keep the
    defaults in :data:`EFFECTS`). ``randomize`` draws every constant from
    :data:`RANDOM_RANGES`. The truth file must lie outside ``out_dir``. Returns the truth
    dict (also written). Same arguments and version give byte-identical files. The dataset
    is written into a hidden sibling ``.<name>.partial-<pid>`` and renamed onto
    ``out_dir`` with the truth file at the end (an existing ``out_dir`` is replaced as a
    whole); if the generation stops early (an exception, Ctrl-C, SIGTERM) neither appears
    and the sibling is removed (one a killed process left is removed by the next run).
    ``cosine_output`` (verification only) drives the claws of the locomotion trials with
    a pure cosine of the eq.-3 peak-to-peak stroke instead of eq. 3 itself, i.e. the
    two-anchor model's l = A cos wt (docs/virtual-lab.md, "all effects off").
    ``progress(done, total, label)``, if given, is called after each trial and after each
    condition of the expected-speed ensemble (:mod:`threep_analysis.progress`); it changes
    nothing written.
    """
    out_dir = Path(out_dir)
    truth_path = Path(truth_path)
    if _inside(truth_path.resolve(), out_dir.resolve()):
        raise DataError(f"--truth {truth_path}: the truth file must not be inside the "
                        f"dataset folder {out_dir} (the analysis must never see it)")
    if preset not in PRESETS:
        raise DataError(f"--preset {preset!r}: unknown preset; known: {', '.join(sorted(PRESETS))}")
    plan = PRESETS[preset]
    try:
        eff = resolve_effects(effects)
    except ValueError as exc:
        raise DataError(f"--effect: {exc}") from None
    p, d = dataset_parameters(seed, randomize)
    n_steps = (len(plan["loc_conditions"]) * len(plan["loc_frequencies_hz"]) * plan["loc_trials"]
               + len(_ensemble_conditions(plan)) * len(plan["loc_frequencies_hz"])
               + plan["drag_trials"] + plan["self_pull_trials"]
               + len(plan["stopping_speeds_mm_s"]) + len(plan["bench_amplitudes"])
               + len(plan["sweep_frequencies_hz"]))
    step = 0

    def done(label: str) -> None:
        nonlocal step
        step += 1
        if progress is not None:
            progress(step, n_steps, label)

    if progress is not None:
        progress(0, n_steps, "")
    name = out_dir.name or "virtual-lab"
    final, work = _staging(out_dir)
    out_dir = work  # everything is written here, then renamed onto `final` at the end
    try:
        out_dir.mkdir(parents=True)
        coefs = ins.rig_coefs(_rng(seed, "rig"))
        write_coefs(out_dir / "calibration" / "rigDLTcoefs.csv", coefs)
        write_dataset_yaml(out_dir / "dataset.yaml", _dataset_meta(name, p))

        rows: list[dict] = []
        trials_truth: dict[str, dict] = {}
        conditions: list[dict] = []
        i_loc = 0
        for setup, amp in plan["loc_conditions"]:
            for f in plan["loc_frequencies_hz"]:
                sp = []
                for r in range(1, plan["loc_trials"] + 1):
                    trial = f"loc_{setup}_a{int(round(amp * 100)):03d}_f{int(f):03d}_r{r}"
                    i_loc += 1
                    row, t_tr = _locomotion(out_dir, "tracking", trial, setup, amp, float(f), p, d,
                                            eff, plan, seed, coefs,
                                            as_xyz=(i_loc % plan["xyzpts_every"] == 0),
                                            cosine_output=cosine_output)
                    rows.append(row)
                    trials_truth[trial] = t_tr
                    sp.append(t_tr)
                    done(trial)
                conditions.append({
                    "setup": setup, "amplitude": amp, "frequency_hz": float(f),
                    "mean_speed_mm_s": float(np.mean([x["mean_speed_mm_s"] for x in sp])),
                    "vertical_sd_mm": float(np.mean([x["vertical_sd_mm"] for x in sp])),
                })
        # expected speeds at full amplitude (truth-only ensemble runs, for the dip truth)
        ensemble = _ensembles(p, d, eff, plan, seed, cosine_output, done)
        drag_pk, pull_pk, decel = [], [], []
        # force tests: (count key of the plan, writer, trial id, truth count key, peaks)
        for n_key, make, name, count_key, peaks in (
                ("drag_trials", _drag, "drag_r{r}", "n_peaks", drag_pk),
                ("self_pull_trials", _self_pull, "selfpull_f080_r{r}", "n_cycles", pull_pk)):
            for r in range(1, plan[n_key] + 1):
                row, pk = make(out_dir, name.format(r=r), p, d, eff, plan, seed)
                rows.append(row)
                peaks.append(pk)
                trials_truth[row["trial"]] = {
                    "peak_force_mN": float(np.mean(pk)) if len(pk) else None, count_key: len(pk)}
                done(row["trial"])
        for r, v0 in enumerate(plan["stopping_speeds_mm_s"], start=1):
            row, st = _stopping(out_dir, f"stop_v{int(v0):03d}_r{r}", v0, p, d, eff, plan, seed,
                                coefs)
            rows.append(row)
            decel.append(st["deceleration_mm_s2"])
            trials_truth[row["trial"]] = st
            done(row["trial"])
        for r, a in enumerate(plan["bench_amplitudes"], start=1):
            row, bt = _bench(out_dir, f"bench_a{int(round(a * 100)):03d}_r{r}", "bench",
                             plan["bench_frequency_hz"], a, plan["bench_cycles"], p, eff, seed)
            rows.append(row)
            trials_truth[row["trial"]] = bt
            done(row["trial"])
        sweep_f, sweep_a = [], []
        for f in plan["sweep_frequencies_hz"]:
            row, bt = _bench(out_dir, f"sweep_f{int(f):03d}", "sweep", float(f), 1.0,
                             plan["sweep_cycles"], p, eff, seed)
            rows.append(row)
            trials_truth[row["trial"]] = bt
            done(row["trial"])
            sweep_f.append(float(f))
            sweep_a.append(bt["output_amplitude_mm"])

        table = pd.DataFrame(rows, columns=["trial", "experiment", "setup", "frequency_hz",
                                            "amplitude", "rate_hz", "file"])
        write_trials_csv(out_dir / "trials.csv", table)

        truth = {
            "version": f"{LAB_VERSION}+{_pkg_version}",
            "seed": int(seed),
            "preset": preset,
            "randomize": bool(randomize),
            "cosine_output": bool(cosine_output),
            "effects": eff,
            "parameters": {**p, **d,
                           "effective_length_mm": effective_length_mm(
                               p, eff["transmission_compliance"])},
            "quantities": _quantities(conditions, trials_truth, drag_pk, pull_pk, decel,
                                      sweep_f, sweep_a, p, d, eff, ensemble),
            "trials": trials_truth,
            "conditions": conditions,
        }
        truth["quantity_sd"] = {
            "friction.drag_peak_force_mN": _sd(drag_pk),
            "friction.self_pull_peak_force_mN": _sd(pull_pk),
            # standard error of the pooled ensemble depth (independent setups and frequencies)
            "locomotion.dip_rel_depth": _depth_se(ensemble),
        }
        truth["ensemble_speed_mm_s"] = {
            setup: {f"{f:g}": {"mean": m, "se": se, "n_runs": n} for f, (m, se, n) in sorted(e.items())}
            for setup, e in sorted(ensemble.items())}
        # the dataset folder and the truth file appear together, or neither does: SIGINT,
        # SIGTERM and SIGHUP wait until both renames are done
        with _signals_deferred(), atomic_path(truth_path) as tmp_truth:
            write_json(tmp_truth, truth)
            _commit(work, final)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    return truth


def _depth_se(ensemble: dict) -> dict[str, float]:
    """Standard error of the pooled relative depth at each interior frequency (delta
    method on the ensemble means; setups and frequencies independent)."""
    per = []
    for e in ensemble.values():
        fr = sorted(e)
        out = {}
        for i in range(1, len(fr) - 1):
            (m0, s0, _), (m1, s1, _), (m2, s2, _) = e[fr[i - 1]], e[fr[i]], e[fr[i + 1]]
            w = (fr[i] - fr[i - 1]) / (fr[i + 1] - fr[i - 1])
            nb = (1 - w) * m0 + w * m2
            # depth = 1 - m1 / nb
            var = (s1 / nb) ** 2 + (m1 / nb**2) ** 2 * (((1 - w) * s0) ** 2 + (w * s2) ** 2)
            out[fr[i]] = var
        per.append(out)
    if not per:
        return {}
    common = sorted(set.intersection(*(set(x) for x in per)))
    return {f"{f:g}": float(np.sqrt(np.sum([x[f] for x in per])) / len(per)) for f in common}


def _sd(chunks: list[np.ndarray]) -> float:
    a = np.concatenate(chunks) if chunks else np.array([])
    return float(np.std(a, ddof=1)) if a.size > 1 else float("nan")


def _quantities(conditions, trials_truth, drag_pk, pull_pk, decel, sweep_f, sweep_a, p, d,
                eff, ensemble) -> dict:
    q: dict = {}
    sa = np.asarray(sweep_a)
    sf = np.asarray(sweep_f)
    mean_a = float(sa.mean())
    q["transmission.effective_length_ratio"] = (
        effective_length_mm(p, eff["transmission_compliance"]) / p["link_length_mm"])
    q["transmission.amplitude_flatness"] = tr.linear_slope(sf, sa) * 100.0 / mean_a
    q["transmission.amplitude_max_rel_deviation"] = float(np.max(np.abs(sa - mean_a)) / mean_a)
    q["transmission.output_amplitude_mm"] = mean_a
    dp = np.concatenate(drag_pk) if drag_pk else np.array([np.nan])
    pp = np.concatenate(pull_pk) if pull_pk else np.array([np.nan])
    q["friction.drag_peak_force_mN"] = float(np.mean(dp))
    q["friction.self_pull_peak_force_mN"] = float(np.mean(pp))
    q["friction.mu_plus"] = float(np.mean(pp)) / d["weight_mN"]
    mu_minus = tr.mu_from_decel(float(np.mean(decel)))
    q["friction.mu_minus"] = mu_minus
    q["friction.resistive_force_mN"] = mu_minus * d["weight_mN"]
    q["friction.force_asymmetry_ratio"] = q["friction.mu_plus"] / mu_minus
    cond = pd.DataFrame(conditions)
    tun = cond[(cond.setup == "tunnel") & (cond.amplitude == 1.0)].sort_values("frequency_hz")
    full = cond[cond.amplitude == 1.0]
    curves = {}
    for setup, e in sorted(ensemble.items()):
        fr = sorted(e)
        curves[setup] = (np.array(fr), np.array([e[x][0] for x in fr]))
    dip_list, pooled = tr.pooled_dips(curves)
    dip_set = set(dip_list)
    q["locomotion.dip_frequencies_hz"] = dip_list
    q["locomotion.dip_rel_depth"] = {f"{f:g}": v for f, v in pooled.items()}
    if len(tun) >= 6:
        keep = ~tun.frequency_hz.isin(dip_set)
        q["locomotion.breakpoints_hz"] = tr.two_breakpoints(
            tun.frequency_hz[keep].to_numpy(), tun.mean_speed_mm_s[keep].to_numpy())
    else:
        q["locomotion.breakpoints_hz"] = [float("nan"), float("nan")]
    q["locomotion.max_speed_mm_s"] = float(full.mean_speed_mm_s.max())
    loc_full = [(k, v) for k, v in trials_truth.items()
                if k.startswith("loc_") and v["amplitude"] == 1.0]
    f_of = {k: v["frequency_hz"] for k, v in loc_full}
    q["locomotion.vertical_sd_slope_mm_per_hz"] = tr.linear_slope(
        [f_of[k] for k, _ in loc_full], [v["vertical_sd_mm"] for _, v in loc_full])
    free = [(f_of[k], v["claw_fractions"]) for k, v in loc_full if v["setup"] == "free"]
    ff = np.array([x[0] for x in free])
    q["claws.p_forward"] = float(np.mean([x[1]["forward"] for x in free]))
    q.update({f"claws.{k}": v for k, v in tr.fit_claw_curves(
        ff, np.array([x[1]["stick"] for x in free]),
        np.array([x[1]["backward"] for x in free]), q["claws.p_forward"]).items()})
    return q
