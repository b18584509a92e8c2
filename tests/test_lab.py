"""Virtual lab: emergent behaviour, instruments, effect switches and determinism.

Everything is checked from the truth file and from the raw files read back with the io
readers (never from generator internals). Uses the ``quick`` preset (a few seconds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from threep_analysis.io.dataset import load_dataset, load_track
from threep_analysis.io.forces import load_force
from threep_analysis.io.validate import validate_dataset
from threep_analysis.lab.generate import EFFECTS, PRESETS, generate_dataset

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


def _files(ds: Path) -> dict[str, bytes]:
    return {str(p.relative_to(ds)): p.read_bytes() for p in sorted(ds.rglob("*")) if p.is_file()}


def _cond(truth: dict, setup: str, amp: float) -> dict[float, float]:
    return {c["frequency_hz"]: c["mean_speed_mm_s"] for c in truth["conditions"]
            if c["setup"] == setup and c["amplitude"] == amp}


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
    _, truth = base
    for setup, amp in (("tunnel", 1.0), ("free", 1.0), ("tunnel", 0.5)):
        v = _cond(truth, setup, amp)
        assert v[20] < v[100] < v[150] < v[250]
        # sub-linear at high frequency: speed per cycle falls from 100 Hz to 250 Hz
        assert v[250] / 250 < v[100] / 100
        # narrow dip at the 50 Hz body mode: well below the 20-100 Hz interpolation
        interp = v[20] + (v[100] - v[20]) * 30 / 80
        assert v[50] < 0.9 * interp, (setup, amp, v)
    assert 50.0 in truth["quantities"]["locomotion.dip_frequencies_hz"]


def test_tunnel_slower_than_free_and_half_slower_than_full(base):
    _, truth = base
    free, tun, half = (_cond(truth, "free", 1.0), _cond(truth, "tunnel", 1.0),
                       _cond(truth, "tunnel", 0.5))
    assert np.mean([tun[f] for f in (150, 250)]) < np.mean([free[f] for f in (150, 250)])
    for f in tun:
        assert half[f] < 0.8 * tun[f]


def test_claw_fractions_stick_falls_backward_rises(base):
    _, truth = base
    fr = _free_fractions(truth)
    assert fr[20]["stick"] > fr[100]["stick"] > fr[250]["stick"]
    assert fr[250]["backward"] > fr[100]["backward"] >= fr[20]["backward"]
    q = truth["quantities"]
    assert q["claws.p_stick"]["b_per_hz"] > 0 and q["claws.p_stick"]["a"] > 0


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
    assert 35 < q["friction.self_pull_peak_force_mN"] < 60
    assert 0.28 < q["friction.mu_minus"] < 0.40
    assert q["transmission.effective_length_ratio"] == pytest.approx(0.6)


def test_same_seed_is_byte_identical_other_seed_differs(base, root):
    ds0, _ = base
    ds1, _ = _gen(root, "again", seed=0)
    ds2, _ = _gen(root, "other", seed=1)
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
        assert v1["loc_free_a100_f250_r1"] < v0["loc_free_a100_f250_r1"]
        assert not (changed & (stop | {k for k in force if "drag" in k}))
    elif effect == "wall_contact":
        assert changed and all(k.startswith("tracking/loc_tunnel") for k in changed)
        tun = [k for k in v0 if "tunnel" in k]
        assert np.mean([v1[k] for k in tun]) > np.mean([v0[k] for k in tun])
    elif effect == "velocity_drag":
        assert not (changed & bench)
        assert v1["loc_free_a100_f250_r1"] < 0.95 * v0["loc_free_a100_f250_r1"]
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
        assert t1["quantity_sd"]["friction.drag_peak_force_mN"] < t0["quantity_sd"][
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
