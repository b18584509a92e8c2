"""Figure tests: every figure builds from paper-shaped synthetic tables and passes the
file and data checks; deliberately wrong figures make the checks fail."""

from __future__ import annotations

import copy
from pathlib import Path

import figure_helpers as H
import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest

from threep_analysis.figures import checks as C
from threep_analysis.figures._common import new_figure, save_figure, style, text_problems
from threep_analysis.figures.claws import fig9
from threep_analysis.figures.friction import friction_figure
from threep_analysis.figures.locomotion import fig7, fig8
from threep_analysis.figures.models import fig10
from threep_analysis.figures.transmission import fig4, fig6, fig13
from threep_analysis.io.errors import DataError

SUMMARY = {
    "quantities": {
        "claws.p_forward": {"value": H.PAPER_FIT["p_forward"]},
        "claws.p_stick": {"value": H.PAPER_FIT["p_stick"]},
        "claws.p_backward": {"value": H.PAPER_FIT["p_backward"]},
        "locomotion.breakpoints_hz": {"value": H.BREAKPOINTS["tunnel"]},
        "friction.mu_minus": {"value": 0.33},
        "transmission.output_amplitude_mm": {"value": 0.89},
    }
}

# figure name -> (builder(out_stem), required axis labels, required legend entries)
BUILDERS = {
    "fig4": (lambda s: fig4(s), ["Input displacement", "Output displacement", "α0"], ["α0 = 10°", "α0 = 50°"]),
    "fig6": (lambda s: fig6(H.bench_table(), s, 0.6), ["Time (s)", "Output"], ["Measured output", "Rigid-link", "Effective-length fit"]),
    "fig7": (lambda s: fig7(*H.kinematics_table(), s), ["Position (mm)", "Velocity (mm/s)", "Time"], ["Raw derivative", "Kalman"]),
    "fig8": (lambda s: fig8(H.condition_table(), H.model_table(), H.BREAKPOINTS, s), ["Drive frequency (Hz)", "Mean speed (mm/s)"],
             ["Full amplitude", "Half amplitude", "Model, full amplitude", "Breakpoints"]),
    "fig9": (lambda s: fig9(H.phase_table(), H.fractions_table(), H.PAPER_FIT, s), ["Claw velocity (mm/s)", "Drive frequency (Hz)", "Fraction"],
             ["35 mm/s threshold", "Stick", "Forward slip", "Backward slip", "Fits"]),
    "fig10": (lambda s: fig10(H.model_timeseries(), H.model_sweeps(), s), ["v/(Aω)", "t/T", "Mean speed (mm/s)"], ["No-slip reference", "Body", "γ = 0", "β = 0.1"]),
    "fig13": (lambda s: fig13(H.amplitude_table(), s), ["Output amplitude (mm)", "Drive frequency (Hz)"], ["Measured", "Sweep mean"]),
    "friction": (lambda s: friction_figure(**H.friction_tables(), out_stem=s, mu_minus=0.33, self_pull_frequency_hz=80), ["Force (mN)", "Position (mm)"],
                 ["Detected peaks", "Mean peak", "Fit"]),
}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("figs")
    return {name: b(out / name) for name, (b, _, _) in BUILDERS.items()}


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_figure_files_pass_checks(built, name):
    res = built[name]
    _, labels, legend = BUILDERS[name]
    assert res.problems == []
    assert C.check_figure_files(res.png.with_suffix(""), labels, legend) == []
    assert res.size_in[0] <= 7.0 + 1e-9
    rec = C.read_record(res.png)
    assert rec is not None and rec["axes"] and all(a["name"] for a in rec["axes"])


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_csv_is_the_plotted_table(built, name):
    res = built[name]
    df = pd.read_csv(res.csv)
    assert len(df) == len(res.data) and list(df.columns) == list(res.data.columns)
    assert "panel" in df.columns


def test_data_checks_pass_on_paper_shaped_figures(built):
    csv = {k: v.csv for k, v in built.items()}
    assert C.check_transmission_curves(csv["fig4"]) == []
    assert C.check_bench(csv["fig6"], effective_length_ratio=0.6) == []
    assert C.check_kinematics_examples(csv["fig7"]) == []
    assert C.check_stop_start(csv["fig7"]) == []
    assert C.check_fig8(csv["fig8"], SUMMARY) == []
    assert C.check_speed_curve(csv["fig8"], setup="free") == []
    assert C.check_claw_fractions(csv["fig9"], SUMMARY) == []
    assert C.check_claw_velocity(csv["fig9"]) == []
    assert C.check_model_sweeps(csv["fig10"]) == []
    assert C.check_amplitude_sweep(csv["fig13"], SUMMARY) == []
    assert C.check_friction(csv["friction"], SUMMARY) == []


def test_outputs_are_byte_identical_across_renderings(tmp_path):
    for name in ("fig4", "fig9"):
        b = BUILDERS[name][0]
        r1, r2 = b(tmp_path / f"{name}_1"), b(tmp_path / f"{name}_2")
        for p1, p2 in ((r1.png, r2.png), (r1.pdf, r2.pdf), (r1.csv, r2.csv)):
            assert p1.read_bytes() == p2.read_bytes(), p1.name
        assert b"CreationDate" not in r1.pdf.read_bytes()
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"


def test_style_does_not_leak_into_global_rcparams(tmp_path):
    before = mpl.rcParams["font.size"], mpl.rcParams["axes.spines.top"]
    fig4(tmp_path / "f")
    assert (mpl.rcParams["font.size"], mpl.rcParams["axes.spines.top"]) == before


def test_fig4_paper_values(built):
    df = pd.read_csv(built["fig4"].csv)
    b = df[df["panel"] == "b"]
    # alpha0 = 10 deg, Li = 250 um, L = 5 mm: eq. 3 gives ~0.91 mm (paper's A = 0.89 mm).
    lo10 = float(np.interp(10.0, b["alpha0_deg"], b["output_mm"]))
    assert 0.85 < lo10 < 0.95


# ----------------------------------------------------------------- negative tests


def _plain_figure(tmp_path, name, *, legend=True, xlabel="Drive frequency (Hz)", blank=False, texts=()):
    with style():
        fig = new_figure(3.4, 2.6)
        ax = fig.subplots()
        if not blank:
            f = np.linspace(10, 250, 25)
            ax.plot(f, H.speed_shape(f), label="Full amplitude")
            ax.plot(f, 0.5 * H.speed_shape(f), label="Half amplitude")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("Mean speed (mm/s)")
            if legend:
                ax.legend()
        else:
            ax.set_axis_off()
        for x, y, s in texts:
            fig.text(x, y, s, fontsize=9)
        return save_figure(fig, pd.DataFrame({"panel": ["a"], "x": [1.0]}), tmp_path / name)


def test_missing_legend_fails(tmp_path):
    res = _plain_figure(tmp_path, "noleg", legend=False)
    probs = C.check_figure_files(tmp_path / "noleg", ["Mean speed"], ["Full amplitude"])
    assert any("legend" in p for p in probs)
    assert res.legend_entries == []


def test_mislabelled_axis_fails(tmp_path):
    _plain_figure(tmp_path, "nounit", xlabel="Frequency")
    probs = C.check_figure_files(tmp_path / "nounit", ["Drive frequency"], ["Full amplitude"])
    assert any("no axis label contains 'Drive frequency'" in p for p in probs)
    assert any("has no unit" in p for p in probs)


def test_blank_image_fails(tmp_path):
    _plain_figure(tmp_path, "blank", blank=True)
    probs = C.check_figure_files(tmp_path / "blank")
    assert any("nearly blank" in p for p in probs)
    assert any("distinct colour" in p for p in probs)


def test_overlapping_text_fails(tmp_path):
    res = _plain_figure(tmp_path, "overlap", texts=[(0.3, 0.5, "Overlapping A"), (0.32, 0.51, "Overlapping B")])
    assert any("text overlap" in p for p in res.problems)
    assert any("text overlap" in p for p in C.check_figure_files(tmp_path / "overlap", [], ["Full amplitude"]))


def test_touching_tick_labels_of_adjacent_panels_are_caught():
    # Two panels with no space between them: '1.00' of the left touches '0.00' of the right.
    with style():
        fig = new_figure(3.4, 2.0, layout="none")
        axes = fig.subplots(1, 2, gridspec_kw={"wspace": 0.0})
        for ax in axes:
            ax.plot([0, 1], [0, 1])
            ax.set_xlim(0, 1)
            ax.set_xticks([0, 0.5, 1.0], ["0.00", "0.50", "1.00"])
        axes[1].tick_params(labelleft=False)
        assert any("xtick '1.00'" in p and "xtick '0.00'" in p for p in text_problems(fig))


def test_legend_box_over_tick_labels_is_caught():
    with style():
        fig = new_figure(3.4, 2.6, layout="none")
        ax = fig.subplots()
        ax.plot([0, 1], [0, 1], label="A legend entry placed over the tick labels")
        ax.legend(loc="lower left", bbox_to_anchor=(-0.2, -0.05))
        assert any("legend box overlaps" in p for p in text_problems(fig))


def test_small_font_is_caught():
    with style():
        fig = new_figure(3.4, 2.6)
        ax = fig.subplots()
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel("Time (s)", fontsize=5)
        assert any("font 5.0 pt" in p for p in text_problems(fig))


def test_flat_curve_without_plateau_fails(tmp_path):
    r = fig8(H.condition_table(plateau=False), H.model_table(), H.BREAKPOINTS, tmp_path / "f8")
    probs = C.check_speed_curve(r.csv)
    assert any("no plateau" in p for p in probs)
    flat = H.condition_table()
    flat["mean_speed_mm_s"] = 100.0
    probs = C.check_speed_curve(flat)
    assert any("does not rise" in p for p in probs) and any("no dip" in p for p in probs)


def test_missing_dip_fails(tmp_path):
    r = fig8(H.condition_table(dip=False), H.model_table(), H.BREAKPOINTS, tmp_path / "f8")
    assert any("no dip at 50 Hz" in p for p in C.check_speed_curve(r.csv))
    assert any("no dip" in p for p in C.check_fig8(r.csv, SUMMARY))


def test_fig8_breakpoints_and_model_against_summary(tmp_path):
    r = fig8(H.condition_table(), None, [90.0, 180.0], tmp_path / "f8")
    probs = C.check_fig8(r.csv, SUMMARY)
    assert any("breakpoints drawn" in p for p in probs)
    assert any("no model overlay" in p for p in probs)


def test_claw_curve_contradicting_summary_fails(tmp_path):
    wrong = copy.deepcopy(H.PAPER_FIT)
    wrong["p_stick"]["b_per_hz"] = 0.005
    wrong["p_backward"]["b_per_hz"] = 0.005
    r = fig9(H.phase_table(), H.fractions_table(), wrong, tmp_path / "f9")
    probs = C.check_claw_fractions(r.csv, SUMMARY)
    assert any("contradicts the summary" in p for p in probs)
    # data generated from the wrong fit are far from the summary's curves too
    probs = C.check_claw_fractions(H.fractions_table(fit=wrong), SUMMARY)
    assert any("RMS from the summary fit" in p for p in probs)


def test_claw_fractions_not_summing_to_one_fail():
    fr = H.fractions_table()
    fr["p_forward"] += 0.2
    assert any("do not sum to 1" in p for p in C.check_claw_fractions(fr, SUMMARY))


def test_wrong_threshold_fails(tmp_path):
    r = fig9(H.phase_table(), H.fractions_table(), H.PAPER_FIT, tmp_path / "f9", threshold_mm_s=50.0)
    assert any("threshold" in p for p in C.check_claw_velocity(r.csv))


def test_swapped_bench_models_fail(tmp_path):
    b = H.bench_table()
    b[["output_rigid_mm", "output_fit_mm"]] = b[["output_fit_mm", "output_rigid_mm"]].to_numpy()
    r = fig6(b, tmp_path / "f6", 0.6)
    probs = C.check_bench(r.csv, effective_length_ratio=0.6)
    assert any("not closer to the fit" in p for p in probs) and any("swing" in p for p in probs)
    assert any("L_eff/L" in p for p in C.check_bench(H_fig6_csv(tmp_path), effective_length_ratio=0.8))


def H_fig6_csv(tmp_path: Path) -> Path:
    return fig6(H.bench_table(), tmp_path / "f6ok", 0.6).csv


def test_wrong_eq3_curves_fail(tmp_path):
    r = fig4(tmp_path / "f4", length_mm=4.0)
    assert any("deviates from eq. 3" in p for p in C.check_transmission_curves(r.csv, length_mm=5.0))


def test_friction_peaks_off_the_trace_and_wrong_mu_fail(tmp_path):
    t = H.friction_tables()
    t["drag_peaks"] = t["drag_peaks"].assign(time_s=t["drag_peaks"]["time_s"] - 0.5)
    r = friction_figure(**t, out_stem=tmp_path / "fr")
    probs = C.check_friction(r.csv, {"friction.mu_minus": 0.5, "friction.drag_peak_force_mN": 40.0})
    assert any("not local maxima" in p for p in probs)
    assert any("mu_minus" in p for p in probs)
    assert any("drag_peak_force_mN" in p for p in probs)


def test_resonant_amplitude_sweep_fails(tmp_path):
    a = H.amplitude_table()
    a.loc[a["frequency_hz"] == 150, "amplitude_mm"] *= 1.6
    r = fig13(a, tmp_path / "f13")
    assert any("varies by" in p for p in C.check_amplitude_sweep(r.csv))


def test_deterministic_sweep_rising_with_gamma_fails(tmp_path):
    sw = H.model_sweeps()
    det = sw["model"] == "deterministic"
    sw.loc[det, "mean_speed_mm_s"] = sw.loc[det, "mean_speed_mm_s"] * (1 + sw.loc[det, "gamma"])
    r = fig10(H.model_timeseries(), sw, tmp_path / "f10")
    assert any("increases with gamma" in p for p in C.check_model_sweeps(r.csv))


def test_raw_velocity_labelled_as_kalman_fails(tmp_path):
    kin, trials = H.kinematics_table()
    kin["body_vel_kf_mm_s"] = kin["body_vel_raw_mm_s"] + np.random.default_rng(0).normal(0, 20, len(kin))
    r = fig7(kin, trials, tmp_path / "f7")
    assert any("not smoother" in p for p in C.check_kinematics_examples(r.csv))


def test_stop_start_check_fails_a_gliding_30_hz_trial(tmp_path):
    kin, trials = H.kinematics_table()
    glide = kin["trial"] == "loc_free_f030_r1"
    t = kin.loc[glide, "time_s"].to_numpy(float)
    kin.loc[glide, "body_vel_kf_mm_s"] = 100.0 + 30.0 * np.sin(2 * np.pi * 30.0 * t)  # never below 70
    probs = C.check_stop_start(fig7(kin, trials, tmp_path / "f7").csv)
    assert len(probs) == 1 and "no stop-start" in probs[0] and "30 Hz" in probs[0], probs
    # a dataset without a trial near 30 Hz cannot show it: nothing to report
    kin2, trials2 = H.kinematics_table(freqs=(110.0, 200.0))
    assert C.check_stop_start(fig7(kin2, trials2, tmp_path / "f7b").csv) == []


def test_missing_columns_raise_data_error(tmp_path):
    with pytest.raises(DataError, match="mean_speed_mm_s"):
        fig8(H.condition_table().drop(columns="mean_speed_mm_s"), None, None, tmp_path / "x")
    kin, trials = H.kinematics_table()
    with pytest.raises(DataError, match="not present"):
        fig7(kin, {"nope": 30.0}, tmp_path / "x")
    assert not (tmp_path / "x.png").exists()
