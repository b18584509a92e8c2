"""Tests of the sim-to-real gap diagnosis (gap/): split rule, waveform folding, effect
fits recovering known parameters from sim-generated observables, the absolute test's
calibration, and the end-to-end diagnosis/benchmark on small virtual-lab datasets."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from threep_analysis.gap import sim
from threep_analysis.gap import stats as gst
from threep_analysis.gap.effects import LocomotionModel, TransmissionModel
from threep_analysis.gap.observables import Geometry, Observations, fold_waveform
from threep_analysis.gap.split import make_split
from threep_analysis.model.kinematics import output_displacement_mm

GEO = Geometry(5.0, 10.0, 0.25, 20.0)


def _loco_obs(speed_fn, freqs=range(10, 251, 20), trials=3, noise=1.0, seed=0) -> Observations:
    rng = np.random.default_rng(seed)
    rows = []
    for setup, amp in (("tunnel", 1.0), ("tunnel", 0.5), ("free", 1.0)):
        for f in freqs:
            for r in range(trials):
                rows.append({"trial": f"loc_{setup}_{amp}_{f:03d}_r{r}", "setup": setup,
                             "amplitude": amp, "frequency_hz": float(f), "vertical_sd_mm": 0.05})
    lo = pd.DataFrame(rows)
    v = speed_fn(lo)
    lo["speed_mm_s"] = v + rng.normal(0, noise, len(lo))
    return Observations("synthetic", GEO, lo)


def test_split_is_deterministic_and_holds_out_every_condition():
    obs = _loco_obs(lambda d: 4 * 0.45 * d["frequency_hz"].to_numpy())
    s1, s2 = make_split(obs), make_split(obs)
    assert set(s1.train.loco["trial"]) == set(s2.train.loco["trial"])
    assert set(s1.train.loco["trial"]).isdisjoint(s1.heldout.loco["trial"])
    # every condition (setup x amplitude) has held-out frequencies not used for training,
    # and the reduced-amplitude runs also train (amplitude dependence must be learnable)
    for setup, amp in obs.loco[["setup", "amplitude"]].drop_duplicates().itertuples(index=False):
        tr = s1.train.loco[(s1.train.loco["setup"] == setup) & (s1.train.loco["amplitude"] == amp)]
        ho = s1.heldout.loco[(s1.heldout.loco["setup"] == setup) & (s1.heldout.loco["amplitude"] == amp)]
        assert len(tr) and len(ho), (setup, amp)
        assert set(ho["frequency_hz"]) - set(tr["frequency_hz"]), (setup, amp)
    # every full-amplitude frequency keeps training data in some setup
    tr = s1.train.loco
    assert set(tr["frequency_hz"]) == set(obs.loco.loc[obs.loco["amplitude"] == 1.0, "frequency_hz"])


def test_fold_waveform_aligns_unknown_phase():
    f = 50.0
    t = np.arange(40000) / (400 * f)
    a = fold_waveform(t, np.abs(np.sin(2 * np.pi * f * t)) + 0.1, f)
    b = fold_waveform(t, np.abs(np.sin(2 * np.pi * f * t + 1.1)) + 0.1, f)
    assert np.allclose(a, b, atol=0.05)
    assert np.argmin(a) in (0, len(a) - 1)  # minimum of |sin| at stroke phase 0


def test_transmission_compliance_recovers_length_ratio():
    rng = np.random.default_rng(3)
    li = np.tile(0.25 * (1 - np.cos(np.linspace(0, 2 * np.pi * 5, 500))) / 2, 1)
    lo = output_displacement_mm(li, 0.62 * 5.0, 10.0) + 0.01 + rng.normal(0, 0.002, li.size)
    bench = pd.DataFrame({"trial": "b1", "cycle": np.repeat(np.arange(5), 100), "time_s": np.arange(500) / 2000,
                          "input_mm": li + rng.normal(0, 0.001, li.size), "output_mm": lo})
    sw_f = np.arange(10, 251, 20.0)
    sweep = pd.DataFrame({"trial": [f"s{int(f)}" for f in sw_f], "frequency_hz": sw_f, "amplitude": 1.0,
                          "amplitude_mm": 0.5 * output_displacement_mm(0.25, 0.62 * 5.0, 10.0)
                          + rng.normal(0, 3e-4, sw_f.size)})
    obs = Observations("t", GEO, pd.DataFrame(columns=["trial", "setup", "amplitude", "frequency_hz",
                                                        "speed_mm_s", "vertical_sd_mm"]), bench=bench, sweep=sweep)
    base = TransmissionModel(()).set_noise(obs).fit(obs)
    comp = TransmissionModel(("transmission_compliance",)).set_noise(obs).fit(obs)
    assert comp.params_["transmission_compliance"]["effective_length_ratio"] == pytest.approx(0.62, abs=0.02)
    assert comp.statistic(obs)["T"] < 0.1 * base.statistic(obs)["T"]


def _sim_speed(effects, theta, ts=None):
    m = LocomotionModel(effects, ts or sim.TransmissionState(0.6))
    m.theta_ = np.asarray(theta, float)
    return lambda d: m.predict_conditions(d, GEO)


def test_wall_contact_fit_and_selection_beats_sim():
    ts = sim.TransmissionState(0.6)
    obs = _loco_obs(_sim_speed(("wall_contact",), [4.3, -0.4, 0.05, 0.02], ts), noise=1.0)
    sp = make_split(obs)
    base = LocomotionModel((), ts).fit(sp.train)
    wall = LocomotionModel(("wall_contact",), ts).fit(sp.train)
    w = wall.params_["wall_contact"]
    loss_300 = w["tunnel_loss_const"] + 3.0 * w["tunnel_loss_per_100mm_s"]
    assert loss_300 == pytest.approx(0.05 + 3.0 * 0.02, abs=0.01)
    assert wall.score(sp.heldout) < base.score(sp.heldout)


def test_absolute_test_accepts_true_model_and_rejects_wrong_one():
    ts = sim.TransmissionState(0.6)
    obs = _loco_obs(_sim_speed(("wall_contact",), [4.3, -0.4, 0.1, 0.03], ts), noise=1.0, seed=2)
    sp = make_split(obs)
    right = LocomotionModel(("wall_contact",), ts).fit(sp.train)
    wrong = LocomotionModel((), ts).fit(sp.train)
    assert gst.loco_test(right, sp, n_boot=9, seed=1)["p_value"] > 0.1
    assert gst.loco_test(wrong, sp, n_boot=9, seed=1)["p_value"] <= 0.1


def test_significant_bands_edges():
    f = np.array([10, 20, 30, 40, 50, 60.0])
    assert gst.significant_bands(f, np.array([0, 3, 3, 0, 0, -5])) == [[20.0, 30.0], [60.0, 60.0]]


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    from threep_analysis.gap.benchmark import _measure
    from threep_analysis.lab.generate import generate_dataset

    root = tmp_path_factory.mktemp("gapq")
    raw, res = root / "raw" / "q", root / "results" / "q"
    generate_dataset(raw, root / "hidden.json", seed=21, preset="quick")
    _measure(raw, res)
    return raw, res


@pytest.fixture
def fast_stochastic(monkeypatch):
    """Fewer simulated slip cycles and truncated replicate refits (time, not semantics: the
    default-suite datasets carry no claw slip, so the candidate is gated out anyway)."""
    monkeypatch.setattr(sim, "N_CYCLES_STOCHASTIC", 100)
    monkeypatch.setattr(gst, "REFIT_NFEV_STOCHASTIC", 2)


def test_stroke_uniforms_fix_the_slip_count_and_differ_between_streams():
    nw, nm = 60, 600
    u = sim.stroke_uniforms(nw, nm)
    assert u.shape == (nw + nm,) and np.all((u >= 0) & (u < 1))
    assert np.array_equal(u, sim.stroke_uniforms(nw, nm))  # common random numbers
    for p in (0.02, 0.3, 0.77, 0.98):
        # stratified: the measured window holds n p slipping strokes to within one
        assert abs(np.count_nonzero(u[nw:] < p) - p * nm) <= 1.0
    iid = np.random.default_rng(0).random((200, nm))
    assert np.std(np.count_nonzero(iid < 0.5, axis=1)) > 5  # what stratification removes
    assert not np.allclose(u, sim.stroke_uniforms(nw, nm, stream=1))


def test_diagnose_end_to_end_writes_report(quick_results, tmp_path, fast_stochastic):
    from threep_analysis.gap.diagnose import diagnose

    raw, res = quick_results
    rep = diagnose(res, raw, tmp_path / "gap", n_boot_test=5)
    data = json.loads((tmp_path / "gap" / "report.json").read_text())
    v = data["verdict"]
    assert v["status"] in ("no_gap", "explained", "partially_explained", "unexplained")
    assert set(data["subsystems"]) == {"transmission", "locomotion"}
    for s in data["subsystems"].values():
        assert "gap" in s and "candidates" in s
        for c in s["candidates"].values():
            assert 0 < c["test"]["p_value"] <= 1
    # the default virtual lab has flexure compliance: the bench must locate it
    tr = data["subsystems"]["transmission"]
    assert tr["baseline"]["test"]["p_value"] <= 0.2
    ratio = tr["candidates"]["transmission_compliance"]["params"]["transmission_compliance"]
    assert 0.45 < ratio["effective_length_ratio"] < 0.75
    assert (tmp_path / "gap" / "residual_map.png").is_file()
    # effects are listed exactly when something was found, and are the subsystems' own
    assert (v["effects"] == []) is (v["status"] in ("no_gap", "unexplained"))
    assert sorted(v["effects"]) == sorted(e for s in data["subsystems"].values() for e in s["effects"])
    # the residual: significance is the final model's absolute test, per subsystem
    res = v["residual"]["per_subsystem"]
    assert set(res) == {"transmission", "locomotion"}
    for k, r in res.items():
        p_final = data["subsystems"][k]["final"]["test"]["p_value"]
        assert r["significant"] is (p_final <= data["alpha"])
    assert v["residual"]["significant"] is any(r["significant"] for r in res.values())
    lr = res["locomotion"]
    nc = data["gap"]["noise_corrected"]
    assert lr["noise_corrected_rmse_mm_s"] == pytest.approx(nc["after"])
    lo, hi = lr["noise_corrected_rmse_mm_s_ci95"]
    assert lo <= hi
    assert {c["setup"] for c in lr["where"]["speed_vs_frequency"]} == set(
        c["setup"] for c in data["where"]["speed_vs_frequency"]["conditions"])
    shift = v["parameter_shift"]
    pg = data["subsystems"]["locomotion"]["parameter_gap"]
    for k, q in shift["parameters"].items():
        assert q["ratio_recalibrated_to_paper"] == pytest.approx(
            pg["recalibrated_params"][k] / pg["paper_default_params"][k])
    assert shift["independent_checks"]["braking_vs_stopping"]["n_trials"] >= 2
    assert shift["only_explanation"] is (shift["significant"]
                                         and data["subsystems"]["locomotion"]["status"] == "no_gap")
    assert v["status"].split("_")[-1] in v["summary"].lower().replace(" ", "_")
    assert rep["gap"]["before"] >= 0
    # the held-out table holds the scored predictions: it reproduces the reported RMSE
    h = pd.read_csv(tmp_path / "gap" / "heldout_speeds.csv")
    for col, key in (("pred_before_mm_s", "before"), ("pred_after_mm_s", "after")):
        rmse = float(np.sqrt(np.mean((h["mean_speed_mm_s"] - h[col]) ** 2)))
        assert rmse == pytest.approx(data["gap"][key], rel=1e-6)


def test_overlay_draws_the_scored_held_out_predictions():
    """The before/after figure must show the predictions that are scored (the table), not
    a curve of the model evaluated without the conditions' measured inputs."""
    from threep_analysis.figures._common import style
    from threep_analysis.gap.figures import overlay_figure

    f = np.array([10.0, 70.0, 130.0, 190.0, 250.0])
    h = pd.concat([pd.DataFrame({"setup": s, "amplitude": a, "frequency_hz": f[::-1], "n": 3,
                                 "mean_speed_mm_s": 2.0 * f[::-1], "sd_speed_mm_s": 1.0,
                                 "pred_before_mm_s": 1.5 * f[::-1] + k, "pred_after_mm_s": 1.9 * f[::-1] + k})
                   for k, (s, a) in enumerate((("free", 1.0), ("tunnel", 0.5), ("tunnel", 1.0)))])
    with style():
        fig = overlay_figure(h)
    axes = fig.axes
    assert [ax.get_title("left") or ax.get_title() for ax in axes] == [
        "(a) free runs, full amplitude", "(b) tunnel runs, half amplitude", "(c) tunnel runs, full amplitude"]
    for k, ax in enumerate(axes):
        before, after = (ln for ln in ax.get_lines() if ln.get_label() in ("sim (recalibrated)", "sim + effects"))
        np.testing.assert_allclose(before.get_xdata(), f)
        np.testing.assert_allclose(before.get_ydata(), 1.5 * f + k)
        np.testing.assert_allclose(after.get_ydata(), 1.9 * f + k)


def test_vertical_excess_peaks_at_the_mode_only():
    from threep_analysis.gap.observables import vertical_excess_mm

    def vsd(d):
        f = d["frequency_hz"].to_numpy()
        return 0.02 + 1e-4 * f + 0.08 * np.exp(-0.5 * ((f - 50.0) / 8.0) ** 2)

    obs = _loco_obs(lambda d: 4 * 0.45 * d["frequency_hz"].to_numpy(), freqs=range(10, 251, 10))
    lo = obs.loco.assign(vertical_sd_mm=vsd(obs.loco) + np.random.default_rng(1).normal(0, 2e-3, len(obs.loco)))
    e = vertical_excess_mm(lo)
    at = lo["frequency_hz"].to_numpy() == 50.0
    far = np.abs(lo["frequency_hz"].to_numpy() - 50.0) > 40
    assert np.all(e[at] > 0.06)
    assert np.median(e[far]) < 0.005


def test_body_resonance_costs_more_at_reduced_amplitude():
    ts = sim.TransmissionState(0.6)
    cond = pd.DataFrame({"setup": ["tunnel", "tunnel"], "amplitude": [1.0, 0.5],
                         "frequency_hz": [50.0, 50.0], "claw_amplitude_mm": [0.9, 0.45],
                         "vertical_excess_mm": [0.05, 0.05]})
    plain = LocomotionModel((), ts)
    res = LocomotionModel(("body_resonance",), ts)
    v0 = plain.predict_conditions(cond, GEO, np.array([4.3, -0.4]))
    v1 = res.predict_conditions(cond, GEO, np.array([4.3, -0.4, 1.0]))
    loss = 1 - v1 / v0
    assert loss == pytest.approx([0.05 / 0.9, 0.05 / 0.45], rel=1e-6)


def test_claw_slip_with_measured_probability_recovers_beta():
    ts = sim.TransmissionState(0.6)
    p_of_f = lambda d: 0.9 * (1 - np.exp(-d["frequency_hz"].to_numpy() / 80.0))  # noqa: E731
    truth = LocomotionModel(("claw_slip",), ts)

    def speed(d):
        return truth.predict_conditions(d.assign(claw_p_slip=p_of_f(d)), GEO,
                                        np.array([4.6, -0.6, 0.3, 1.0, 0.0]))

    obs = _loco_obs(speed, trials=2, noise=0.5, seed=4)
    obs = Observations("s", GEO, obs.loco.assign(claw_p_slip=p_of_f(obs.loco)))
    sp = make_split(obs)
    m = LocomotionModel(("claw_slip",), ts).fit(sp.train)
    c = m.params_["claw_slip"]
    # the slip probability is an input: its scale is identified (1 = the measured one);
    # beta trades off against gamma and F+max (common random numbers: piecewise-constant
    # objective), so only loosely
    assert c["beta"] == pytest.approx(0.3, abs=0.12)
    assert c["slip_probability_scale"] == pytest.approx(1.0, abs=0.15)
    base = LocomotionModel((), ts).fit(sp.train)
    assert m.statistic(sp.heldout)["rmse_mm_s"] < base.statistic(sp.heldout)["rmse_mm_s"]


def test_slip_probability_scatter_coefficient():
    rng = np.random.default_rng(3)
    rows = []
    for f, p in zip(range(30, 251, 20), np.linspace(0.2, 0.95, 12), strict=True):
        for _ in range(3):
            rows.append({"setup": "free", "amplitude": 1.0, "frequency_hz": float(f),
                         "claw_p_slip": p + 0.1 * np.sqrt(p * (1 - p)) * rng.standard_normal()})
    c = sim.slip_probability_sd_coef(pd.DataFrame(rows))
    assert c == pytest.approx(0.1, rel=0.35)
    assert sim.slip_probability_sd_coef(pd.DataFrame(rows).drop(columns="claw_p_slip")) == 0.0


def test_input_errors_of_the_slip_probability_enter_the_statistic():
    """Near p = 1 the stochastic prediction depends on 1 - p: the sampling error of the
    measured p is part of the prediction's uncertainty (errors in variables); models
    without claw slip have none."""
    ts = sim.TransmissionState(0.6)
    p_of_f = lambda d: 0.95 * (1 - np.exp(-d["frequency_hz"].to_numpy() / 60.0))  # noqa: E731
    truth = LocomotionModel(("claw_slip",), ts)
    th = np.array([4.6, -0.6, 0.1, 1.0, 0.0])
    obs = _loco_obs(lambda d: truth.predict_conditions(d.assign(claw_p_slip=p_of_f(d)), GEO, th),
                    trials=3, noise=2.0, seed=5)
    rng = np.random.default_rng(6)
    p = np.clip(p_of_f(obs.loco) + 0.02 * rng.standard_normal(len(obs.loco)), 0, 1)
    obs = Observations("s", GEO, obs.loco.assign(claw_p_slip=p))
    sp = make_split(obs)
    m = LocomotionModel(("claw_slip",), ts).fit(sp.train)
    assert m.p_sd_coef_ > 0
    cond = sim.condition_means(sp.heldout.loco)
    sd = m.input_sd(cond, GEO)
    hi = cond["claw_p_slip"].to_numpy() > 0.8
    assert np.all(sd >= 0) and np.all(sd[hi] > 0)
    assert np.allclose(m.input_sd(cond.assign(n=4 * cond["n"]), GEO), sd / 2, rtol=1e-6)
    with_inputs = m.statistic(sp.heldout)["T"]
    from scipy.linalg import solve_triangular
    y = cond["mean"].to_numpy() - m.predict_conditions(cond, GEO)
    w = solve_triangular(m._whitener(cond), y, lower=True)  # without the input term
    assert with_inputs < float(w @ w)
    base = LocomotionModel((), ts).fit(sp.train)
    assert np.all(base.input_sd(cond, GEO) == 0)


def test_benchmark_three_datasets(tmp_path, fast_stochastic):
    """The default-suite benchmark: three tiny virtual-lab datasets with designed hidden
    causes (none, transmission compliance, wall contact), diagnosed blind and scored."""
    from threep_analysis.gap.benchmark import TINY_PRESET, run_benchmark

    causes = [{}, {"transmission_compliance": 1.0}, {"wall_contact": 1.2}]
    agg = run_benchmark(3, 1, tmp_path, preset=TINY_PRESET, n_boot_test=4, causes=causes,
                        figure=False)
    assert agg["n"] == 3 and (tmp_path / "benchmark.json").is_file()
    by = {tuple(r["true_effects"]): r for r in agg["datasets"]}
    assert by[()]["status"] == "no_gap" and by[()]["predicted_effects"] == []
    assert "transmission_compliance" in by[("transmission_compliance",)]["selected"]["transmission"]
    assert "wall_contact" in by[("wall_contact",)]["selected"]["locomotion"]
    assert agg["false_attribution_rate_no_effect"] == 0.0
    # band truth from the lab: compliance scales the whole sweep; the wall acts on
    # tunnel runs only, so free runs have no true band
    comp = [b for b in by[("transmission_compliance",)]["bands"] if b["kind"] == "effect"]
    assert [b["observable"] for b in comp] == ["sweep_amplitude"]
    assert comp[0]["true_hz"] == [10.0, 60.0, 110.0, 160.0, 210.0, 250.0]
    wall = {b["setup"]: b for b in by[("wall_contact",)]["bands"] if b["kind"] == "effect"}
    assert set(wall) == {"free", "tunnel"} and wall["free"]["true_hz"] == []
    assert wall["tunnel"]["true_hz"]
    assert by[()]["no_effect_speed_bands"] is not None
    assert [b["kind"] for b in by[()]["bands"]] == ["residual", "residual"]  # free, tunnel
    assert agg["band_localization"]["effect"]["n_with_true_band"] >= 2
    assert agg["band_localization"]["effect"]["per_effect"]["wall_contact"]["n_with_true_band"] == 1


def test_band_scores_edges_overlap_misses_and_spurious_bands():
    """Edge errors compare the outermost true and named frequencies; a true band with
    nothing named is missed; a named band where the effect does not act is spurious."""
    from threep_analysis.gap.benchmark import _band_summary, band_scores

    grid = [10.0, 30.0, 50.0, 70.0, 90.0, 110.0]
    rep = {"where": {"speed_vs_frequency": {"conditions": [
        {"setup": "tunnel", "amplitude": 1.0, "bands_hz": [[30.0, 50.0], [90.0, 90.0]]},
        {"setup": "tunnel", "amplitude": 0.5, "bands_hz": [[10.0, 110.0]]},
        {"setup": "free", "amplitude": 1.0, "bands_hz": []}]},
        "transmission": {"sweep_amplitude": {"bands_hz": [[70.0, 110.0]]}}}}
    rows = band_scores(rep, [
        {"kind": "effect", "effect": "wall_contact", "observable": "speed_vs_frequency", "setup": "tunnel",
         "grid_hz": grid, "true_hz": [50.0, 70.0, 90.0, 110.0]},
        {"effect": "claw_slip", "observable": "speed_vs_frequency", "setup": "free",
         "grid_hz": grid, "true_hz": [70.0, 90.0]},
        {"effect": "amplitude_rolloff", "observable": "sweep_amplitude", "setup": None,
         "grid_hz": grid, "true_hz": []}])
    tun, free, roll = rows
    assert tun["diagnosed_hz"] == [30.0, 50.0, 90.0]  # the half-amplitude band is not used
    assert tun["edge_errors_hz"] == [20.0, 20.0] and not tun["missed"]
    assert tun["jaccard"] == pytest.approx(2 / 5)
    assert free["missed"] and free["edge_errors_hz"] is None and free["jaccard"] == 0.0
    assert roll["diagnosed_hz"] == [70.0, 90.0, 110.0] and not roll["missed"]
    s = _band_summary(rows)
    assert (s["n_with_true_band"], s["n_without_true_band"], s["n_missed"], s["n_spurious"]) == (2, 1, 1, 1)
    assert s["edge_abs_error_hz_median"] == 20.0 and s["jaccard_median"] == pytest.approx(0.2)


def test_residual_bands_are_where_the_sim_misses_the_expected_speed():
    """The where step's truth: frequencies where the sim's prediction (report.where) is
    >= 6 % off the lab's expected speed; half-amplitude rows and frequencies without an
    expected speed are left out."""
    from threep_analysis.gap.benchmark import residual_bands

    res = [{"setup": "free", "amplitude": 1.0, "frequency_hz": f, "pred": 100.0}
           for f in (10.0, 30.0, 50.0, 70.0)]
    res.append({"setup": "free", "amplitude": 0.5, "frequency_hz": 30.0, "pred": 10.0})
    truth = {"ensemble_speed_mm_s": {"free": {"10": {"mean": 105.0}, "30": {"mean": 93.0},
                                              "50": {"mean": 110.0}}}}
    rows = residual_bands({"where": {"speed_vs_frequency": {"residuals": res}}}, truth)
    assert len(rows) == 1 and rows[0]["kind"] == "residual" and rows[0]["setup"] == "free"
    assert rows[0]["grid_hz"] == [10.0, 30.0, 50.0] and rows[0]["true_hz"] == [30.0, 50.0]


def test_aggregate_separates_selection_from_verdict():
    """An unexplained verdict with the right selected effects counts against the verdict
    accuracy but for the selection accuracy; a wrong selection counts against both; the
    confusion matrix of correct verdicts is diagonal."""
    from threep_analysis.gap.benchmark import aggregate

    def r(true, status, pred, sel_loco, sel_tr=()):
        ok = status == ("explained" if true else "no_gap") and sorted(pred) == sorted(true)
        return {"true_effects": sorted(true), "status": status, "predicted_effects": sorted(pred),
                "selected": {"locomotion": list(sel_loco), "transmission": list(sel_tr)},
                "correct": ok, "resonance_f0_error_hz": None, "closed_fraction": 0.5}

    res = [r([], "no_gap", [], []),
           r(["claw_slip"], "unexplained", [], ["claw_slip"]),
           r(["claw_slip", "transmission_compliance"], "explained",
             ["claw_slip", "transmission_compliance"], ["claw_slip"], ["transmission_compliance"]),
           r(["claw_slip"], "explained", ["claw_slip", "velocity_drag"], ["claw_slip", "velocity_drag"]),
           r(["amplitude_rolloff", "wall_contact"], "explained", ["wall_contact"], ["wall_contact"])]
    agg = aggregate(res)
    assert agg["accuracy"] == pytest.approx(2 / 5)
    assert agg["selection_accuracy"] == pytest.approx(3 / 5)
    assert agg["n_unexplained_with_right_selection"] == 1
    conf = agg["confusion"]
    # the correctly diagnosed pair adds only to the diagonal; the extra drag is a confusion
    assert conf["transmission_compliance"]["claw_slip"] == 0
    assert conf["claw_slip"]["claw_slip"] == 2 and conf["claw_slip"]["velocity_drag"] == 1
    assert conf["claw_slip"]["unexplained"] == 1 and conf["none"]["none"] == 1
    assert conf["transmission_compliance"]["transmission_compliance"] == 1
    # the missed roll-off of a (roll-off, wall) cause shows as "none" in its own row
    assert conf["amplitude_rolloff"]["none"] == 1 and conf["amplitude_rolloff"]["wall_contact"] == 0
    assert conf["wall_contact"]["wall_contact"] == 1
    legacy = [{k: v for k, v in x.items() if k != "selected"} for x in res]
    assert aggregate(legacy)["selection_accuracy"] is None


def test_score_verdict_means_the_right_thing_for_each_kind_of_cause():
    """Library-only causes need exactly their effects (explained or partially explained);
    a library + out-of-library cause needs partially_explained with exactly the library
    effects and a significant residual; an out-of-library cause alone needs unexplained
    with nothing named and a significant residual; no effect needs no_gap."""
    from threep_analysis.gap.benchmark import score_verdict

    def v(status, effects, sig=True):
        return {"status": status, "effects": effects, "residual": {"significant": sig}}

    lib, out = {"claw_slip": 1.0}, {"claw_slip": 1.0, "speed_drift": 1.0}
    assert score_verdict(v("no_gap", [], False), {})
    assert not score_verdict(v("explained", ["claw_slip"]), {})
    assert score_verdict(v("explained", ["claw_slip"]), lib)
    assert score_verdict(v("partially_explained", ["claw_slip"]), lib)
    assert not score_verdict(v("partially_explained", ["claw_slip", "wall_contact"]), lib)
    assert not score_verdict(v("unexplained", []), lib)
    assert score_verdict(v("partially_explained", ["claw_slip"]), out)
    assert not score_verdict(v("explained", ["claw_slip"], False), out)  # the residual missed
    assert not score_verdict(v("partially_explained", ["claw_slip"], False), out)
    assert score_verdict(v("unexplained", []), {"speed_drift": 1.0})
    assert not score_verdict(v("partially_explained", ["claw_slip"]), {"speed_drift": 1.0})


def test_braking_bound_is_checked_against_the_stopping_tests():
    from threep_analysis.gap.diagnose import _braking_check

    obs = _loco_obs(lambda d: d["frequency_hz"].to_numpy())
    assert _braking_check(obs, {"recalibrated": {"a_plus_mm_s2": 3000.0, "gamma": 2.0}}) is None
    st = pd.DataFrame({"trial": ["s1", "s2", "s3"], "v0_mm_s": [90.0, 160.0, 230.0],
                       "decel_mm_s2": [3200.0, 3300.0, 3400.0], "se_decel_mm_s2": [10.0, 10.0, 10.0]})
    obs = Observations("s", GEO, obs.loco, stopping=st)
    br = _braking_check(obs, {"recalibrated": {"a_plus_mm_s2": 3000.0, "gamma": 2.0},
                              "final": {"a_plus_mm_s2": 6600.0, "gamma": 0.5}})
    assert br["measured_mm_s2"] == pytest.approx(3300.0)
    assert br["measured_se_mm_s2"] == pytest.approx(100.0 / np.sqrt(3))  # trial scatter > fit se
    assert br["recalibrated_mm_s2"] == pytest.approx(6000.0)
    assert br["ratio_recalibrated_to_measured"] == pytest.approx(6000.0 / 3300.0)
    assert br["ratio_final_to_measured"] == pytest.approx(1.0)


def test_wall_evidence_supports_contradicts_or_is_inconclusive():
    from threep_analysis.gap.diagnose import _evidence

    ts = sim.TransmissionState(0.6)
    base = _sim_speed((), [4.3, -0.4], ts)

    def with_wall(loss, noise):
        def fn(d):
            return base(d) * np.where(d["setup"] == "tunnel", 1.0 - loss, 1.0)
        return _loco_obs(fn, noise=noise, seed=3)

    assert _evidence(with_wall(0.08, 1.0), "wall_contact", None, {})["supports"] is True
    assert _evidence(with_wall(0.0, 0.01), "wall_contact", None, {})["supports"] is False
    # a 3 % loss under 40 mm/s trial scatter: not significant, and not evidence against it
    ev = _evidence(with_wall(0.03, 40.0), "wall_contact", None, {})
    assert ev["ci95"][0] < 0.995 < ev["ci95"][1]
    assert ev["supports"] is None
    free = with_wall(0.0, 1.0)
    free = Observations("free only", GEO, free.loco[free.loco["setup"] == "free"])
    ev = _evidence(free, "wall_contact", None, {})
    assert ev["supports"] is None and "no tunnel runs" in ev["detail"]


def test_notes_on_a_small_design_and_on_effects_that_raise_the_held_out_error():
    from threep_analysis.gap.diagnose import design_notes, gap_notes

    assert "1 frequency only" in design_notes(1, 1)[0]
    assert "only 2 held-out locomotion conditions" in design_notes(7, 2)[0]
    assert design_notes(25, 75) == []
    note = gap_notes(["claw_slip"], 19.6, 32.8)
    assert len(note) == 1 and "19.6 -> 32.8" in note[0] and "claw_slip" in note[0]
    assert gap_notes(["claw_slip"], 37.0, 16.4) == [] and gap_notes([], 10.0, 20.0) == []


def _vertical_peak_obs(height_mm: float) -> Observations:
    ts = sim.TransmissionState(0.6)
    obs = _loco_obs(_sim_speed((), [4.3, -0.4], ts), freqs=range(10, 251, 20), noise=1.0)
    f = obs.loco["frequency_hz"].to_numpy()
    rng = np.random.default_rng(2)
    vsd = 0.02 + 1e-4 * f + height_mm * (f == 50.0) + rng.normal(0, 1e-3, f.size)
    return Observations("synthetic", GEO, obs.loco.assign(vertical_sd_mm=vsd))


@pytest.mark.parametrize(("height_mm", "reported"), [(0.06, True), (0.0, False)])
def test_strong_vertical_mode_is_reported_even_without_a_speed_cost(height_mm, reported):
    """A vertical body mode is a gap of the vertical observable (the sim has none); with a
    z far above STRONG_EVIDENCE_Z it is reported although the speeds carry no loss."""
    from threep_analysis.gap.diagnose import STRONG_EVIDENCE_Z, _evidence, _select

    obs = _vertical_peak_obs(height_mm)
    split = make_split(obs)
    ts = sim.TransmissionState(0.6)
    ev = _evidence(obs, "body_resonance", None, {})
    assert (ev["value"] >= STRONG_EVIDENCE_Z) is reported
    out = _select("locomotion", ("body_resonance", "wall_contact"), split,
                  lambda effs, warm=None: LocomotionModel(effs, ts).fit(split.train),
                  lambda m: gst.loco_test(m, split, 9, 0),
                  lambda n, b, p: _evidence(obs, n, b, p))
    assert ("body_resonance" in out["selected"]) is reported
    assert out["status"] == ("explained" if reported else "no_gap")
    if reported:
        step = next(s for s in out["selection_steps"] if s.get("added") == "body_resonance")
        assert "own observable" in step["reason"]


@pytest.mark.parametrize(("replicate_sd", "added"), [(0.0, True), (1e6, False)])
def test_unsupported_effect_needs_a_gain_beyond_the_replicate_spread(replicate_sd, added):
    """An effect whose own observable is inconclusive is added on the held-out speeds only
    if T falls by more than UNSUPPORTED_GAIN_SD replicate sd of the current model."""
    from threep_analysis.gap.diagnose import _select

    ts = sim.TransmissionState(0.6)
    obs = _loco_obs(_sim_speed(("wall_contact",), [4.3, -0.4, 0.05, 0.02], ts), noise=1.0)
    split = make_split(obs)
    out = _select("locomotion", ("wall_contact",), split,
                  lambda effs, warm=None: LocomotionModel(effs, ts).fit(split.train),
                  lambda m: {"p_value": 0.05 if not m.effects else 0.5, "replicate_sd": replicate_sd},
                  lambda n, b, p: {"observable": "stub", "supports": None, "gate": True})
    assert ("wall_contact" in out["selected"]) is added
    if not added:
        assert "no independent support" in out["selection_steps"][0]["reason"]



def test_rolloff_fits_a_lightly_damped_actuator_whose_amplitude_rises():
    """zeta = 0.5, f_c = 300 Hz: the sweep amplitude *rises* ~13 % by 250 Hz; the candidate
    (damping fitted) recovers both and the evidence counts the rise as support."""
    from threep_analysis.gap.diagnose import _evidence

    rng = np.random.default_rng(4)
    sw_f = np.arange(10, 251, 10.0)
    r = sw_f / 300.0
    gain = 1.0 / np.sqrt((1 - r**2) ** 2 + (2 * 0.5 * r) ** 2)
    a0 = 0.5 * output_displacement_mm(0.25, 0.6 * 5.0, 10.0)
    sweep = pd.DataFrame({"trial": [f"s{int(f)}" for f in sw_f], "frequency_hz": sw_f, "amplitude": 1.0,
                          "amplitude_mm": a0 * gain + rng.normal(0, 3e-4, sw_f.size)})
    obs = Observations("t", GEO, pd.DataFrame(columns=["trial", "setup", "amplitude", "frequency_hz",
                                                        "speed_mm_s", "vertical_sd_mm"]), sweep=sweep)
    m = TransmissionModel(("transmission_compliance", "amplitude_rolloff")).set_noise(obs).fit(obs)
    p = m.params_["amplitude_rolloff"]
    assert p["corner_hz"] == pytest.approx(300.0, rel=0.1)
    assert p["damping_ratio"] == pytest.approx(0.5, abs=0.1)
    ev = _evidence(obs, "amplitude_rolloff", None, {})
    assert ev["value"] > 0.03 and ev["supports"] is True
    flat = obs.sweep.assign(amplitude_mm=a0 + rng.normal(0, 3e-4, sw_f.size))
    assert _evidence(Observations("t", GEO, obs.loco, sweep=flat), "amplitude_rolloff", None, {})["supports"] is False


def test_rolloff_evidence_sees_a_peak_that_has_fallen_back_by_the_top_frequency():
    """f_c 292 Hz, zeta 0.58 (seed 3141592 b000): gain 1.06 at 170 Hz, 0.97 at 250 Hz; the
    upper third's mean is within 1 % of the lower third's, the peak is not."""
    from threep_analysis.gap.diagnose import _evidence

    sw_f = np.arange(10, 251, 20.0)
    r = sw_f / 292.0
    amp = 0.9 / np.sqrt((1 - r**2) ** 2 + (2 * 0.58 * r) ** 2)
    obs = Observations("t", GEO, pd.DataFrame(columns=["trial", "setup", "amplitude", "frequency_hz",
                                                        "speed_mm_s", "vertical_sd_mm"]),
                       sweep=pd.DataFrame({"trial": [f"s{int(f)}" for f in sw_f], "frequency_hz": sw_f,
                                           "amplitude": 1.0, "amplitude_mm": amp}))
    ev = _evidence(obs, "amplitude_rolloff", None, {})
    assert ev["value"] > 0.03 and ev["supports"] is True


class _StubModel:
    """A fitted model with a fixed held-out statistic (for the selection rule alone)."""

    def __init__(self, t: float, chi2: float):
        self.params_ = {}
        self._s = {"T": t, "chi2": chi2}

    def statistic(self, obs):
        return dict(self._s)

    def score(self, obs):
        return float(np.sqrt(self._s["T"]))


def _run_select(table: dict, p: dict, supports: dict | None = None):
    from types import SimpleNamespace

    from threep_analysis.gap.diagnose import _select

    models = {k: _StubModel(*v) for k, v in table.items()}
    return _select("transmission", ("a", "b"), SimpleNamespace(heldout=None, train=None),
                   lambda effs, warm=None: models[tuple(sorted(effs))],
                   lambda m: {"p_value": p[next(k for k, v in models.items() if v is m)],
                              "replicate_sd": 0.1},
                   lambda name, base, params: {"supports": (supports or {}).get(name, True),
                                               "gate": False,
                                               "observable": f"{name}'s observable"})


@pytest.mark.parametrize(("supports_a", "status"), [(True, "partially_explained"),
                                                    (None, "unexplained")])
def test_an_evidenced_effect_that_improves_held_out_is_named_when_a_residual_remains(
        supports_a, status):
    """'a' lowers the held-out T a lot but the final model still fails the absolute test:
    with 'a' supported by its own evidence the verdict is partially_explained and names
    it; without that support nothing is established, the verdict is unexplained and the
    effect is kept only as selected."""
    table = {(): (200.0, 200.0), ("a",): (60.0, 60.0), ("b",): (198.0, 198.0),
             ("a", "b"): (59.0, 59.0)}
    p = {(): 0.05, ("a",): 0.05, ("b",): 0.05, ("a", "b"): 0.05}
    sel = _run_select(table, p, {"a": supports_a, "b": None})
    assert sel["selected"] == ["a"] and sel["status"] == status
    att = sel["attribution"]["a"]
    assert att["improves_heldout"] and att["heldout_chi2_gain"] == pytest.approx(140.0)
    assert att["established"] is (supports_a is True)
    assert sel["effects"] == (["a"] if supports_a else [])


def test_status_rules():
    from threep_analysis.gap.diagnose import ALPHA, combine_statuses, subsystem_status

    fail, ok = ALPHA, 0.5
    assert subsystem_status(ok, ok, [], []) == "no_gap"
    assert subsystem_status(fail, fail, [], []) == "unexplained"
    assert subsystem_status(fail, ok, ["a"], []) == "explained"
    assert subsystem_status(fail, fail, ["a", "b"], ["b"]) == "partially_explained"
    assert subsystem_status(fail, fail, ["a"], []) == "unexplained"
    assert combine_statuses(["no_gap", "no_gap"], []) == "no_gap"
    assert combine_statuses(["explained", "no_gap"], ["a"]) == "explained"
    assert combine_statuses(["explained", "unexplained"], ["a"]) == "partially_explained"
    assert combine_statuses(["partially_explained", "no_gap"], ["a"]) == "partially_explained"
    assert combine_statuses(["no_gap", "unexplained"], []) == "unexplained"


def test_selection_gain_rule_uses_the_chi_square_scale():
    """The transmission statistic is a mean per observable (O(1)); its absolute gain rule
    must use the chi-square sum. A second effect taking T from 2.43 to 0.017 (chi-square
    470 -> 3) is accepted (the old rule, gain > 4 on the mean, rejected it: seed 2718281
    b015, rolloff + compliance ended unexplained)."""
    table = {(): (40.0, 8000.0), ("a",): (2.43, 470.0), ("b",): (3.42, 650.0),
             ("a", "b"): (0.0167, 3.2)}
    p = {(): 0.05, ("a",): 0.05, ("b",): 0.05, ("a", "b"): 0.6}
    sel = _run_select(table, p)
    assert sel["selected"] == ["a", "b"] and sel["status"] == "explained"
    # on a chi-square-sum statistic (locomotion) a gain of 3 is still too small
    table = {(): (60.0, 60.0), ("a",): (57.0, 57.0), ("b",): (58.0, 58.0),
             ("a", "b"): (56.0, 56.0)}
    p = {(): 0.05, ("a",): 0.05, ("b",): 0.05, ("a", "b"): 0.05}
    sel = _run_select(table, p)
    assert sel["selected"] == [] and sel["status"] == "unexplained"
    assert sel["selection_steps"][0]["reason"] == "held-out improvement too small"
