"""Virtual lab: emergent behaviour, instruments, effect switches and determinism.

Everything is checked from the truth file and from the raw files read back with the io
readers (never from generator internals). Uses the ``quick`` preset (a few seconds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from threep_analysis.io.dataset import load_dataset, load_track
from threep_analysis.io.forces import load_force
from threep_analysis.io.validate import validate_dataset
from threep_analysis.lab.generate import EFFECTS, PRESETS, expected_speeds, generate_dataset
from threep_analysis.lab.truth import cycle_peaks

SUMMARY_KEYS = {
    "transmission.effective_length_ratio": float,
    "transmission.amplitude_flatness": float,
    "transmission.amplitude_max_rel_deviation": float,
    "transmission.output_amplitude_mm": float,
    "friction.drag_peak_force_mN": float,
    "friction.self_pull_peak_force_mN": float,
    "friction.mu_plus": float,
    "friction.mu_minus": float,
    "friction.resistive_force_mN": float,
    "friction.force_asymmetry_ratio": float,
    "locomotion.breakpoints_hz": list,
    "locomotion.max_speed_mm_s": float,
    "locomotion.dip_frequencies_hz": list,
    "locomotion.vertical_sd_slope_mm_per_hz": float,
    "claws.p_forward": float,
    "claws.p_stick": dict,
    "claws.p_backward": dict,
}


def _gen(root: Path, name: str, seed: int = 0, **kw) -> tuple[Path, dict]:
    out = root / "raw" / name
    truth_path = root / "truth" / f"{name}.json"
    generate_dataset(out, truth_path, seed=seed, preset="quick", **kw)
    return out, json.loads(truth_path.read_text())


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("lab")
    return _gen(root, "base")


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("lab_effects")


@pytest.fixture(scope="module")
def other_seed(root):
    """The quick preset with seed 1 (same default constants, independent draws)."""
    return _gen(root, "other", seed=1)


def _files(ds: Path) -> dict[str, bytes]:
    return {str(p.relative_to(ds)): p.read_bytes() for p in sorted(ds.rglob("*")) if p.is_file()}


def _cond(truth: dict, setup: str, amp: float) -> dict[float, float]:
    return {c["frequency_hz"]: c["mean_speed_mm_s"] for c in truth["conditions"]
            if c["setup"] == setup and c["amplitude"] == amp}


def _expected(truth: dict, setup: str) -> dict[float, float]:
    """Expected full-amplitude speed per frequency (the truth's noise-free ensemble)."""
    return {float(f): v["mean"] for f, v in truth["ensemble_speed_mm_s"][setup].items()}


def _free_fractions(truth: dict) -> dict[float, dict]:
    out: dict[float, list] = {}
    for v in truth["trials"].values():
        if v.get("setup") == "free":
            out.setdefault(v["frequency_hz"], []).append(v["claw_fractions"])
    return {f: {k: float(np.mean([x[k] for x in xs])) for k in xs[0]} for f, xs in out.items()}


def test_dataset_is_valid_and_complete(base):
    ds, truth = base
    assert validate_dataset(ds) == []
    d = load_dataset(ds)
    exps = set(d.trials.experiment)
    assert exps == {"locomotion", "claw_drag", "claw_self_pull", "stopping",
                    "transmission_bench", "transmission_sweep"}
    files = [str(f) for f in d.trials.file]
    assert any(f.endswith("xyzpts.csv") for f in files)  # both kinds are handed over
    assert any(f.endswith("xypts.csv") for f in files)
    plan = PRESETS["quick"]
    n_loc = len(plan["loc_conditions"]) * len(plan["loc_frequencies_hz"]) * plan["loc_trials"]
    assert (d.trials.experiment == "locomotion").sum() == n_loc


def test_truth_has_every_summary_key_with_the_right_shape(base):
    _, truth = base
    q = truth["quantities"]
    for key, typ in SUMMARY_KEYS.items():
        assert key in q, key
        assert isinstance(q[key], typ), (key, q[key])
    assert len(q["locomotion.breakpoints_hz"]) == 2
    assert set(q["claws.p_stick"]) == {"a", "b_per_hz", "c"}
    assert set(truth["effects"]) == set(EFFECTS)
    for tid, v in truth["trials"].items():
        if tid.startswith("loc_"):
            assert {"mean_speed_mm_s", "vertical_sd_mm", "claw_fractions"} <= set(v)


def test_speed_frequency_shape_and_50hz_dip(base):
    """Linear rise, mid-frequency plateau, second rise, narrow 50 Hz dip (emergent)."""
    _, truth = base
    for setup, amp in (("tunnel", 1.0), ("free", 1.0)):
        v = _cond(truth, setup, amp)
        assert v[10] < v[30] < v[80]
        slope_low = (v[80] - v[10]) / 70
        slope_mid = (v[170] - v[80]) / 90
        slope_high = (v[250] - v[170]) / 80
        assert slope_mid < 0.35 * slope_low, (setup, v)  # plateau
        assert slope_high > slope_mid + 0.3 and v[250] > 1.05 * v[170], (setup, v)  # rises again
        # narrow dip at the 50 Hz body mode: the expected speed (truth ensemble, which
        # averages out the two trials' scatter) below the 30-80 Hz interpolation (the
        # paper preset checks it against the 40/60 Hz neighbours, tests/test_lab_slow.py)
        e = _expected(truth, setup)
        interp = e[30] + (e[80] - e[30]) * 20 / 50
        assert e[50] < 0.9 * interp, (setup, amp, e)
    half = _cond(truth, "tunnel", 0.5)
    assert half[30] < half[80] < half[250]
    assert 50.0 in truth["quantities"]["locomotion.dip_frequencies_hz"]
    assert 250 < truth["quantities"]["locomotion.max_speed_mm_s"] < 650


def test_dip_truth_is_the_pooled_ensemble_depth(base):
    """Dip truth = expected-speed relative depth pooled over the full-amplitude setups,
    >= 0.08; every interior frequency has a depth and a standard error well below 0.08."""
    _, truth = base
    q = truth["quantities"]
    freqs = PRESETS["quick"]["loc_frequencies_hz"]
    depth = q["locomotion.dip_rel_depth"]
    assert set(depth) == {f"{f:g}" for f in freqs[1:-1]}
    assert q["locomotion.dip_frequencies_hz"] == sorted(float(f) for f, v in depth.items()
                                                        if v >= 0.08)
    se = truth["quantity_sd"]["locomotion.dip_rel_depth"]
    assert set(se) == set(depth) and max(se.values()) < 0.04
    # recompute one depth from the recorded ensemble means
    ens = truth["ensemble_speed_mm_s"]
    assert set(ens) == {s for s, a in PRESETS["quick"]["loc_conditions"] if a == 1.0}
    per = []
    for e in ens.values():
        m30, m50, m80 = (e[k]["mean"] for k in ("30", "50", "80"))
        line = m30 + (m80 - m30) * 20 / 50
        per.append((line - m50) / line)
    assert depth["50"] == pytest.approx(float(np.mean(per)), rel=1e-9)
    # the ensemble estimates the same trials: condition means lie near it
    for setup, e in ens.items():
        for f, v in _cond(truth, setup, 1.0).items():
            assert v == pytest.approx(e[f"{f:g}"]["mean"], rel=0.2), (setup, f)


def test_ensemble_standard_errors_are_honest(base, other_seed):
    """Two seeds (same constants, independent runs) estimate the same expected speeds:
    their difference is within its combined standard error. The ensemble size is set by
    a pilot, never by stopping when the runs so far happen to agree (that rule, before
    LAB_VERSION 5, stopped at 2 runs and under-stated the s.e. in the stochastic band)."""
    plan = PRESETS["quick"]
    (_, t0), (_, t1) = base, other_seed
    z = []
    for setup, e0 in t0["ensemble_speed_mm_s"].items():
        for f, a in e0.items():
            b = t1["ensemble_speed_mm_s"][setup][f]
            assert a["n_runs"] >= 2 and b["n_runs"] >= 2
            # the pilot is always run unless the step budget allows fewer runs
            if a["n_runs"] < plan["dip_ensemble_pilot_runs"]:
                assert a["n_runs"] == b["n_runs"], (setup, f)
            z.append((a["mean"] - b["mean"]) / np.hypot(a["se"], b["se"]))
    z = np.asarray(z)
    assert np.max(np.abs(z)) < 4.5, np.round(z, 1)
    assert np.sqrt(np.mean(z**2)) < 2.0, np.round(z, 1)


def test_expected_speeds_reproduce_the_truth_ensemble(base):
    """``expected_speeds`` (the benchmark's way to ask for the same dataset with an effect
    switched off) gives exactly the truth file's ensemble for the same arguments."""
    _, truth = base
    e = expected_speeds(0, "quick", truth["effects"], randomize=False)
    assert set(e) == set(truth["ensemble_speed_mm_s"])
    for setup, by_f in e.items():
        for f, (m, se, n) in by_f.items():
            t = truth["ensemble_speed_mm_s"][setup][f"{f:g}"]
            assert (m, se, n) == pytest.approx((t["mean"], t["se"], t["n_runs"]), rel=1e-8)


def test_short_self_pull_traces_keep_truth_peaks():
    """The truth skips the first cycles of a self-pull, but never all of them (a 0.3 s
    trace at 80 Hz has 24 cycles, as many as the default skip)."""
    spc = 10
    f = np.tile(np.r_[np.zeros(spc - 1), 1.0], 24) * np.arange(1, 24 * spc + 1)
    assert cycle_peaks(f, spc, 24).size == 12
    assert cycle_peaks(f, spc, 3).size == 21
    assert cycle_peaks(f, spc, 3)[0] == pytest.approx(4 * spc)


def test_vertical_oscillation_grows_above_the_body_mode(base):
    _, truth = base
    sd: dict[float, list] = {}
    for v in truth["trials"].values():
        if v.get("amplitude") == 1.0:
            sd.setdefault(v["frequency_hz"], []).append(v["vertical_sd_mm"])
    m = {f: float(np.mean(x)) for f, x in sd.items()}
    assert m[50] > 2 * m[120]  # resonance peak
    assert m[250] > 1.2 * m[120] and m[250] > m[170]  # grows with f above the mode
    assert m[10] < m[30] < m[50]


def test_tunnel_slower_than_free_and_half_slower_than_full(base):
    _, truth = base
    free, tun, half = (_cond(truth, "free", 1.0), _cond(truth, "tunnel", 1.0),
                       _cond(truth, "tunnel", 0.5))
    assert np.mean([tun[f] for f in (120, 170, 250)]) < np.mean([free[f] for f in (120, 170, 250)])
    for f in tun:
        if f <= 80:
            assert half[f] < 0.8 * tun[f]
    assert np.mean(list(half.values())) < 0.9 * np.mean(list(tun.values()))


def test_claw_fractions_stick_falls_backward_rises(base):
    _, truth = base
    fr = _free_fractions(truth)
    assert fr[10]["stick"] > fr[30]["stick"] > max(fr[80]["stick"], fr[250]["stick"])
    assert fr[250]["backward"] > fr[80]["backward"] > fr[10]["backward"]
    assert 0.3 < fr[10]["stick"] < 0.7  # claw speeds A w reach the 35 mm/s threshold at 10 Hz
    q = truth["quantities"]
    assert q["claws.p_stick"]["b_per_hz"] > 0 and q["claws.p_stick"]["a"] > 0
    assert 0.45 < q["claws.p_forward"] < 0.75


ALL_OFF = {"claw_slip": 0.0, "transmission_compliance": 0.0, "amplitude_rolloff": 0.0,
           "body_resonance": 0.0, "wall_contact": 0.0, "velocity_drag": 0.0}


def _claw_amplitude_mm(truth: dict) -> float:
    """Locomotion claw amplitude: foot lever gain x half stroke of eq. 3 (L_eff) over
    the full input swing [0, input_swing_um]."""
    from threep_analysis.model.kinematics import output_displacement_mm

    p = truth["parameters"]
    lo = output_displacement_mm(p["input_swing_um"] * 1e-3, p["effective_length_mm"],
                                p["alpha0_deg"])
    return float(p["foot_lever_gain"] * lo / 2.0)


def test_all_effects_off_is_the_deterministic_two_anchor_model(root):
    """With every switchable effect off the lab is an anisotropic-Coulomb two-anchor robot:
    the paper's deterministic model (two fitted parameters) reproduces its speeds."""
    from scipy.optimize import least_squares

    from threep_analysis.model.params import TwoAnchorParams
    from threep_analysis.model.two_anchor import mean_speed

    _, t = _gen(root, "all_off", effects=ALL_OFF)
    A = _claw_amplitude_mm(t)
    for setup in ("free", "tunnel"):
        v = _cond(t, setup, 1.0)
        f = np.array(sorted(v))
        y = np.array([v[x] for x in f])

        def resid(th, f=f, y=y):
            prm = TwoAnchorParams(amplitude_mm=A, a_plus_mm_s2=float(np.exp(th[0])),
                                  gamma=float(th[1]))
            return mean_speed(prm, f) - y

        best = min((least_squares(resid, (np.log(a0), g0), bounds=([7, 0], [16, 3]))
                    for a0 in (3e4, 1e5, 3e5) for g0 in (0.01, 0.1)), key=lambda r: r.cost)
        rmse = float(np.sqrt(np.mean(best.fun**2)))
        assert rmse < 0.04 * float(np.mean(y)), (setup, rmse, y)
    # no stochastic slip, no bounce, no walls: claw states are deterministic and z is flat
    fr = _free_fractions(t)
    assert max(x["backward"] for x in fr.values()) < 0.02
    assert max(v["vertical_sd_mm"] for k, v in t["trials"].items() if k.startswith("loc_")) < 1e-6
    assert _cond(t, "tunnel", 1.0) == pytest.approx(_cond(t, "free", 1.0), rel=1e-9)


def _two_anchor_speeds(truth: dict) -> list[tuple[dict, float]]:
    """(condition, model speed) for every locomotion condition: the deterministic
    two-anchor model with the bounds the lab's constants imply (claw_slip off: each claw
    pair holds H0 (1 + k ln(1 + r_det / r_ref)) at its static load, slides forward with
    mu_claw_forward N; the skid carries the rest of the weight with mu_skid), the claw
    amplitude = foot lever gain x half the eq.-3 stroke, and the lab's warm-up/window."""
    from threep_analysis.model.kinematics import output_displacement_mm
    from threep_analysis.model.params import TwoAnchorParams
    from threep_analysis.model.two_anchor import mean_speed

    p = truth["parameters"]
    m = p["mass_mg"] * 1e-6
    nc0 = p["claw_load_share"] * p["weight_mN"]
    f_plus = p["asperity_strength_mN"] * (1 + p["rate_strengthening"] * np.log1p(
        p["deterministic_rate_mN_s"] / p["rate_ref_mN_s"]))
    f_minus = p["mu_claw_forward"] * nc0
    f_skid = p["mu_skid"] * (p["weight_mN"] - 2 * nc0)
    a_plus = (f_plus - f_minus - f_skid) / m  # eq. 13
    gamma = (2 * f_minus + f_skid) / (f_plus - f_minus - f_skid)  # eqs. 14-15
    plan = PRESETS[truth["preset"]]
    out = []
    for c in truth["conditions"]:
        lo = output_displacement_mm(c["amplitude"] * p["input_swing_um"] * 1e-3,
                                    p["effective_length_mm"], p["alpha0_deg"])
        prm = TwoAnchorParams(amplitude_mm=float(p["foot_lever_gain"] * lo / 2),
                              a_plus_mm_s2=float(a_plus), gamma=float(gamma))
        out.append((c, float(mean_speed(prm, c["frequency_hz"], n_warmup=plan["warmup_cycles"],
                                        n_cycles=plan["loc_cycles"]))))
    return out


@pytest.mark.parametrize("seed, randomize", [(0, False), (3, True)])
def test_all_effects_off_reduces_exactly_to_the_two_anchor_model(root, seed, randomize):
    """All switches off = rigid pins, constant thrust bound, Coulomb F- and skid, no
    vertical motion: with the model's drive (a pure cosine stroke, ``cosine_output``) the
    truth speeds are the deterministic two-anchor model's to 0.5 %; with the lab's own
    eq.-3 stroke (asymmetric, ~12-15 % second harmonic) to the harmonic effect, measured
    at <= 1.6 % (docs/virtual-lab.md)."""
    for cosine, tol in ((True, 0.005), (False, 0.025)):
        _, t = _gen(root, f"off_exact_{seed}_{randomize}_{cosine}", seed=seed, effects=ALL_OFF,
                    randomize=randomize, cosine_output=cosine)
        assert t["cosine_output"] is cosine
        rel = [c["mean_speed_mm_s"] / ms - 1 for c, ms in _two_anchor_speeds(t)]
        assert max(abs(r) for r in rel) < tol, (cosine, rel)


def test_claw_slip_alone_gives_slip_growing_with_frequency_and_a_speed_ceiling(root):
    _, t0 = _gen(root, "all_off_ref", effects=ALL_OFF)
    _, t1 = _gen(root, "slip_only", effects={**ALL_OFF, "claw_slip": 1.0})
    fr = _free_fractions(t1)
    assert fr[250]["backward"] > fr[80]["backward"] > fr[10]["backward"]
    v0, v1 = _cond(t0, "free", 1.0), _cond(t1, "free", 1.0)
    assert v1[250] < 0.5 * v0[250]  # thrust lost at high frequency
    assert v1[250] / 250 < 0.6 * v1[30] / 30  # speed per cycle collapses (plateau)


def test_body_resonance_alone_gives_a_vertical_peak_at_the_mode(root):
    _, t = _gen(root, "res_only", effects={**ALL_OFF, "body_resonance": 1.0})
    sd: dict[float, list] = {}
    for k, v in t["trials"].items():
        if k.startswith("loc_") and v["amplitude"] == 1.0:
            sd.setdefault(v["frequency_hz"], []).append(v["vertical_sd_mm"])
    m = {f: float(np.mean(x)) for f, x in sd.items()}
    assert m[50] > 2 * max(m[30], m[80])
    v = _cond(t, "free", 1.0)
    assert v[50] < v[30] + (v[80] - v[30]) * 20 / 50  # speed below the interpolation


def test_bench_input_swing_and_claw_amplitude_convention(base):
    ds, truth = base
    p = truth["parameters"]
    d = load_dataset(ds)
    assert d.meta["robot"]["input_amplitude_um"] == pytest.approx(p["input_swing_um"])
    assert _claw_amplitude_mm(truth) == pytest.approx(0.89, rel=0.03)
    q = truth["quantities"]
    from threep_analysis.model.kinematics import output_displacement_mm

    lo = output_displacement_mm(p["input_swing_um"] * 1e-3, 0.6 * p["link_length_mm"],
                                p["alpha0_deg"])
    assert q["transmission.output_amplitude_mm"] == pytest.approx(lo / 2, rel=1e-6)


def test_raw_tracks_reproduce_truth_speed(base):
    ds, truth = base
    d = load_dataset(ds)
    loc = d.trials[d.trials.experiment == "locomotion"]
    for tid in loc.trial[::5]:
        tr = load_track(d, tid)
        x, y = tr.body_x_mm.to_numpy(), tr.body_y_mm.to_numpy()
        ok = np.isfinite(x) & np.isfinite(y)
        t = tr.time_s.to_numpy()[ok]
        # straight-line fit of path length vs time (path: cumulative distance of a
        # smoothed track, robust to pixel noise)
        k = max(1, len(t) // 50)
        xs, ys, ts = x[ok][::k], y[ok][::k], t[::k]
        s = np.concatenate([[0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))])
        speed = np.polyfit(ts, s, 1)[0]
        true = truth["trials"][tid]["mean_speed_mm_s"]
        assert speed == pytest.approx(true, rel=0.12, abs=3.0), tid
        assert np.nanmedian(tr.body_res_px) < 1.5


def test_force_files_match_truth_and_stay_in_rating(base):
    ds, truth = base
    d = load_dataset(ds)
    for tid in d.trials.trial[d.trials.experiment == "claw_self_pull"]:
        f = load_force(d, tid).force_mN.to_numpy()
        assert np.abs(f).max() <= 500.0
        spc = int(round(d.trial(tid).rate_hz / d.trial(tid).frequency_hz))
        pk = f[: len(f) // spc * spc].reshape(-1, spc).max(axis=1)[24:]
        assert np.mean(pk) == pytest.approx(truth["trials"][tid]["peak_force_mN"], rel=0.05)
    q = truth["quantities"]
    assert 15 < q["friction.drag_peak_force_mN"] < 28
    # one 1 s self-pull trial: pins hold or lose grip for many cycles, so a single short
    # trial's mean scatters widely (default constants, quick seeds 0/1: 75.9 / 43.5 mN);
    # the paper-preset mean of 3 x 3 s is checked against 47 mN in tests/test_lab_slow.py
    assert 30 < q["friction.self_pull_peak_force_mN"] < 90
    assert 0.28 < q["friction.mu_minus"] < 0.40
    assert q["transmission.effective_length_ratio"] == pytest.approx(0.6)


def test_same_seed_is_byte_identical_other_seed_differs(base, root, other_seed):
    ds0, _ = base
    ds1, _ = _gen(root, "again", seed=0)
    ds2, _ = other_seed
    a, b, c = _files(ds0), _files(ds1), _files(ds2)
    assert set(a) == set(b)
    # dataset.yaml carries the folder name; everything else must be identical
    assert all(a[k] == b[k] for k in a if k != "dataset.yaml")
    assert sum(a[k] != c[k] for k in a if k in c) > len(a) // 2


def test_truth_must_stay_outside_the_dataset(tmp_path):
    with pytest.raises(ValueError, match="must not be inside"):
        generate_dataset(tmp_path / "ds", tmp_path / "ds" / "truth.json", seed=0,
                         preset="quick")


def test_unknown_effect_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown effect"):
        generate_dataset(tmp_path / "ds", tmp_path / "t.json", seed=0, preset="quick",
                         effects={"no_such_effect": 1.0})


def _changed(a: dict[str, bytes], b: dict[str, bytes]) -> set[str]:
    return {k.split("/")[0] for k in a if k != "dataset.yaml" and a[k] != b.get(k)}


def _changed_trials(a: dict[str, bytes], b: dict[str, bytes]) -> set[str]:
    return {k for k in a if k != "dataset.yaml" and a[k] != b.get(k)}


@pytest.mark.parametrize("effect, strength", [
    ("transmission_compliance", 0.0), ("amplitude_rolloff", 1.0), ("wall_contact", 0.0),
    ("velocity_drag", 1.0), ("body_resonance", 0.0), ("claw_slip", 0.0),
])
def test_effect_changes_what_it_should_and_nothing_else(base, root, effect, strength):
    ds0, t0 = base
    ds1, t1 = _gen(root, f"eff_{effect}", effects={effect: strength})
    assert t1["effects"][effect] == strength
    a, b = _files(ds0), _files(ds1)
    changed = _changed_trials(a, b)
    q0, q1 = t0["quantities"], t1["quantities"]
    v0 = {k: v["mean_speed_mm_s"] for k, v in t0["trials"].items() if k.startswith("loc_")}
    v1 = {k: v["mean_speed_mm_s"] for k, v in t1["trials"].items() if k.startswith("loc_")}
    bench = {k for k in a if k.startswith("transmission/")}
    force = {k for k in a if k.startswith("force/")}
    stop = {k for k in a if k.startswith("stopping/")}
    calib = {"calibration/rigDLTcoefs.csv"}
    assert not (changed & calib)
    if effect == "transmission_compliance":
        assert q1["transmission.effective_length_ratio"] == pytest.approx(1.0)
        assert q1["transmission.output_amplitude_mm"] > 1.1 * q0["transmission.output_amplitude_mm"]
        assert np.mean(list(v1.values())) > np.mean(list(v0.values()))
        assert not (changed & (stop | {k for k in force if "drag" in k}))
    elif effect == "amplitude_rolloff":
        assert q1["transmission.amplitude_flatness"] < -0.05
        assert q0["transmission.amplitude_flatness"] == pytest.approx(0.0, abs=1e-6)
        assert q1["transmission.effective_length_ratio"] == q0["transmission.effective_length_ratio"]
        # expected speeds (paired: the ensemble runs share their random streams)
        assert _expected(t1, "free")[250] < 0.95 * _expected(t0, "free")[250]
        assert not (changed & (stop | {k for k in force if "drag" in k}))
    elif effect == "wall_contact":
        assert changed and all(k.startswith("tracking/loc_tunnel") for k in changed)
        tun = [k for k in v0 if "tunnel" in k]
        assert np.mean([v1[k] for k in tun]) > np.mean([v0[k] for k in tun])
    elif effect == "velocity_drag":
        assert not (changed & bench)
        assert _expected(t1, "free")[250] < 0.95 * _expected(t0, "free")[250]
        assert np.mean([v1[k] for k in v0 if "_f250_" in k]) < np.mean([v0[k] for k in v0 if "_f250_" in k])
        assert q1["friction.mu_minus"] > q0["friction.mu_minus"]
        assert q1["friction.drag_peak_force_mN"] == pytest.approx(
            q0["friction.drag_peak_force_mN"], rel=0.05)
    elif effect == "body_resonance":
        assert not (changed & bench)
        assert 50.0 not in q1["locomotion.dip_frequencies_hz"]
        sd0 = np.mean([v["vertical_sd_mm"] for k, v in t0["trials"].items() if "_f050_" in k])
        sd1 = np.mean([v["vertical_sd_mm"] for k, v in t1["trials"].items() if "_f050_" in k])
        assert sd1 < 0.2 * sd0
    elif effect == "claw_slip":
        assert not (changed & bench)
        # clean Coulomb claws: the drag trace plateaus at the bound instead of stick-slip
        sd1 = t1["quantity_sd"]["friction.drag_peak_force_mN"]
        assert sd1 is None or not np.isfinite(sd1) or sd1 < t0["quantity_sd"][
            "friction.drag_peak_force_mN"]
        fr0, fr1 = _free_fractions(t0), _free_fractions(t1)
        assert fr1[250]["backward"] != fr0[250]["backward"]


def test_every_constant_has_a_plausible_random_range():
    from threep_analysis.lab.params import DEFAULT_PARAMETERS, RANDOM_RANGES

    assert set(RANDOM_RANGES) == set(DEFAULT_PARAMETERS)
    for name, (lo, hi, kind) in RANDOM_RANGES.items():
        assert lo <= DEFAULT_PARAMETERS[name] <= hi, name
        assert kind in ("lin", "log") and (kind == "lin" or lo > 0), name


def test_randomize_draws_other_constants(root):
    _, t = _gen(root, "rand", randomize=True)
    _, t0 = _gen(root, "rand_default")
    assert t["randomize"] is True
    diff = [k for k in t0["parameters"] if t["parameters"][k] != t0["parameters"][k]]
    assert len(diff) > 20
    assert all(np.isfinite(c["mean_speed_mm_s"]) and c["mean_speed_mm_s"] > 0
               for c in t["conditions"])


# --- interrupted generation: nothing partial (temporary sibling renamed at the end) --------


def _listing(*folders: Path) -> list[str]:
    return sorted(str(p.relative_to(f)) for f in folders if f.exists() for p in f.rglob("*"))


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT", "SIGHUP"])
def test_generate_interrupted_by_a_signal_leaves_nothing_and_a_rerun_works(tmp_path, sig):
    """SIGTERM or SIGHUP (handled like Ctrl-C) or SIGINT after the first files: exit 143 /
    130 / 129 with one line, no dataset folder, no hidden sibling, no truth file; the same command without
    --force then generates the whole dataset (was: dataset.yaml and the calibration left
    without trials.csv, and the rerun refused without --force)."""
    import signal
    import subprocess
    import sys
    import time

    raw, truth_dir = tmp_path / "raw", tmp_path / "truth"
    cmd = [sys.executable, "-m", "threep_analysis.cli", "lab", "generate", "--out",
           str(raw / "d"), "--truth", str(truth_dir / "d.json"), "--preset", "quick"]
    # SIGINT at its default in the child: a runner started in the background by a
    # non-interactive shell ignores SIGINT, and an ignored SIGINT is inherited
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list(raw.glob(".d.partial-*/tracking/*.csv")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    assert list(raw.glob(f".d.partial-{proc.pid}/dataset.yaml"))  # mid-generation
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == {"SIGTERM": 143, "SIGINT": 130, "SIGHUP": 129}[sig], err
    assert err.splitlines()[-1] == ("threep lab generate: interrupted" if sig == "SIGINT"
                                    else f"threep lab generate: interrupted ({sig})")
    assert "Traceback" not in err and out == ""
    assert _listing(raw, truth_dir) == []
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(raw / "d" / "trials.csv")
    assert len(df) > 0 and all((raw / "d" / f).is_file() for f in df["file"])
    assert sorted(p.name for p in raw.iterdir()) == ["d"]
    assert json.loads((truth_dir / "d.json").read_text())["preset"] == "quick"


def test_generate_failing_midway_keeps_the_old_dataset_and_leaves_no_sibling(tmp_path,
                                                                             monkeypatch):
    """An exception in the middle of a --force regeneration: the previous dataset and truth
    stay as they were (the new one was written beside them), no hidden folder remains."""
    import threep_analysis.lab.generate as gen

    out, truth = tmp_path / "raw" / "d", tmp_path / "d.json"
    out.mkdir(parents=True)
    (out / "trials.csv").write_text("old\n")
    truth.write_text("{}")

    def boom(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(gen, "_bench", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        gen.generate_dataset(out, truth, seed=0, preset="quick")
    assert _listing(tmp_path) == ["d.json", "raw", "raw/d", "raw/d/trials.csv"]
    assert (out / "trials.csv").read_text() == "old\n" and truth.read_text() == "{}"


def test_generate_removes_what_a_killed_generation_left(tmp_path):
    """A sibling a SIGKILLed generation left (its process gone) is removed by the next
    generation of that folder; one of a live process, or of another folder, is kept."""
    import os
    import subprocess
    import sys

    import threep_analysis.lab.generate as gen

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    raw = tmp_path / "raw"
    for name in (f".d.partial-{dead}", f".d.replaced-{dead}", f".d.partial-{os.getppid()}",
                 f".e.partial-{dead}"):
        (raw / name).mkdir(parents=True)
    final, work = gen._staging(raw / "d")
    assert final == raw.resolve() / "d" and work.name == f".d.partial-{os.getpid()}"
    assert sorted(p.name for p in raw.iterdir()) == sorted(
        [f".d.partial-{os.getppid()}", f".e.partial-{dead}"])
