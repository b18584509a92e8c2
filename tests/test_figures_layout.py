"""Layout and caption checks of the figures (legend over data, clipped data, squashed
panels, caption symbols), each fed a deliberately wrong figure; and the figure content the
issue asked for (Fig. 8 fit labels, Fig. 9 constancy test and fit colours, Fig. 13 trial
count, friction drive periods, gap figures saved like the paper figures). Synthetic inputs
only: no pipeline run."""

from __future__ import annotations

import json

import figure_helpers as H
import numpy as np
import pandas as pd
import pytest

from threep_analysis.figures import checks as C
from threep_analysis.figures._common import new_figure, save_figure, style
from threep_analysis.figures.claws import STATE_COLOR, fig9
from threep_analysis.figures.layout import (
    clipped_data,
    layout_problems,
    legend_overlaps,
    squashed_panels,
)
from threep_analysis.figures.locomotion import fig8
from threep_analysis.figures.transmission import fig13
from threep_analysis.measure.claws import forward_slip_constancy

# ----------------------------------------------------------------------------- layout


def _line_figure(legend_loc: str = "upper left", ylim: tuple[float, float] | None = None):
    fig = new_figure(3.4, 2.6)
    ax = fig.subplots()
    ax.set_label("a")
    x = np.linspace(0, 10, 200)
    ax.plot(x, 5 + 4 * np.sin(x), label="Data")
    ax.plot(x, 5 + 4 * np.cos(x), label="More data")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.legend(loc=legend_loc)
    return fig


def test_legend_over_data_fails():
    with style():
        fig = _line_figure("center")
        probs = layout_problems(fig)
    assert any(p.startswith("a legend covers data: ") and "Line2D 'Data'" in p for p in probs), probs


def test_legend_clear_of_data_passes():
    with style():
        fig = _line_figure("upper left", ylim=(0, 20))  # headroom above the curves
        assert layout_problems(fig) == []


def test_reference_line_through_legend_is_caught():
    """A vertical line whose two vertices lie outside the legend box but whose segment
    crosses it (the Fig. 8 breakpoints) is caught by the segment test."""
    with style():
        fig = _line_figure("upper left", ylim=(0, 20))
        ax = fig.axes[0]
        ax.axvline(1.0, color="grey", ls=":")
        fig.canvas.draw()
        probs = legend_overlaps(fig)
    assert probs == ["a legend covers data: Line2D"], probs


def test_clipped_data_fails():
    with style():
        fig = _line_figure("upper left", ylim=(0, 6))  # the curves reach 9
        fig.canvas.draw()
        probs = clipped_data(fig)
    assert any(p.startswith("a: ") and "outside the y limits [0, 6]" in p for p in probs), probs


def test_squashed_panel_fails_and_names_the_panel():
    with style():
        fig = new_figure(5.0, 2.4)
        a1, a2 = fig.subplots(1, 2, sharey=True)
        a1.set_label("a1")
        a2.set_label("a2")
        a1.plot([0, 1], [-100, 3000])
        a2.plot([0, 1], [-50, 150])  # shares the 3000 mm/s axis: a sliver
        fig.canvas.draw()
        probs = squashed_panels(fig)
    assert len(probs) == 1 and probs[0].startswith("a2: data span ") and "of the y range" in probs[0], probs


def test_flat_series_from_a_zero_baseline_is_not_squashed():
    with style():
        fig = new_figure(3.4, 2.6)
        ax = fig.subplots()
        ax.plot(np.arange(10.0, 260.0, 10.0), np.full(25, 0.6), "o")
        ax.set_ylim(0, 1.0)
        fig.canvas.draw()
        assert squashed_panels(fig) == []


def test_saved_figure_records_layout_problems(tmp_path):
    with style():
        fig = _line_figure("center")
        fig.axes[0].set_xlabel("Time (s)")
        fig.axes[0].set_ylabel("Force (mN)")
        save_figure(fig, pd.DataFrame({"x": [1.0]}), tmp_path / "bad")
    probs = C.check_figure_files(tmp_path / "bad", ["Time (s)"], ["Data"])
    assert any("legend covers data" in p for p in probs), probs


# ----------------------------------------------------------------------------- captions


def test_undefined_figure_symbol_fails():
    probs = C.check_caption_symbols("Mean speed against frequency.", ["tunnel, a = 1", "Drive frequency (Hz)"], "x.png")
    assert probs == ["x.png: figure symbol(s) a not explained in the caption"]


def test_caption_symbol_missing_from_figure_fails():
    cap = "Speeds for force ratios γ and β. Look for: μ+ (paper) is not a figure symbol."
    probs = C.check_caption_symbols(cap, ["γ = 0", "Mean speed (mm/s)"], "x.png")
    assert probs == ["x.png: caption symbol(s) β not shown in the figure"]


def test_caption_units_constants_and_paper_part_are_exempt():
    cap = "Input stroke 500 µm, ω = 2πf, P_forward, a: amplitude. Paper: α0 = 10°."
    assert C.check_caption_symbols(cap, ["Velocity v/(Aω)", "P_forward const.", "a = 1"]) == []


# ----------------------------------------------------------------------------- figure content


def test_forward_slip_constancy_catches_a_rise_and_fall_with_zero_slope():
    f = np.repeat(np.arange(10.0, 260.0, 10.0), 3)
    rng = np.random.default_rng(3)
    shape = 0.6 + 0.1 * np.sin(np.pi * (f - 10) / 240)  # rises then falls symmetrically: slope ~ 0
    c = forward_slip_constancy(f, shape + 0.003 * rng.standard_normal(f.size), n_boot=500)
    assert c["slope_ci95"][0] < 0 < c["slope_ci95"][1]
    assert c["p_value"] < 1e-6 and c["constant_rejected"] is True
    assert c["df"] == [24, 50]
    flat = forward_slip_constancy(f, 0.6 + 0.003 * rng.standard_normal(f.size), n_boot=500)
    assert flat["p_value"] > 0.05 and flat["constant_rejected"] is False


def test_fig9_states_the_constancy_test_and_draws_fits_in_state_colours(tmp_path):
    test = {"f_stat": 196.2, "p_value": 1.8e-41, "df": [24, 50], "constant_rejected": True}
    res = fig9(H.phase_table(), H.fractions_table(), H.PAPER_FIT, tmp_path / "f9", constancy=test)
    assert res.problems == []
    leg = res.figure.axes[-1].get_legend()
    assert leg.get_title().get_text() == "P_forward constant? F(24, 50)\n= 196, p < 0.0001: rejected"
    texts = [t.get_text() for t in leg.get_texts()]
    assert texts[-1] == "Fits (P_forward const.)"
    fit_lines = [ln for ln in res.figure.axes[-1].get_lines() if ln.get_marker() in ("None", "") and ln.get_xdata().size]
    assert sorted(ln.get_color() for ln in fit_lines) == sorted(STATE_COLOR.values())
    assert res.figure.axes[-1].get_ylabel() == "Time in state (fraction of frames)"
    a1, a3 = res.figure.axes[0], res.figure.axes[2]
    assert a1.get_ylim()[1] < a3.get_ylim()[1]  # own axes: 30 Hz not on the 230 Hz scale


def test_fig8_names_the_fit_of_every_model_curve(tmp_path):
    model = pd.concat([H.model_table(), H.model_table().query("amplitude == 1.0").assign(setup="free")])
    res = fig8(H.condition_table(), model, H.BREAKPOINTS, tmp_path / "f8",
               fit_condition={"setup": "tunnel", "amplitude": 1.0})
    assert res.problems == []
    ent = res.legend_entries
    assert "Model fitted to these runs (full amplitude)" in ent
    assert ent.count("Model predicted from the\ntunnel full-amplitude fit (not refitted)") == 2


def test_fig13_says_one_trial_and_draws_the_models_amplitude(tmp_path):
    amp = H.amplitude_table().assign(sd_mm=np.nan, n=1)
    res = fig13(amp, tmp_path / "f13", model_amplitude_mm=0.886)
    assert res.problems == []
    assert "Measured (one trial per frequency)" in res.legend_entries
    assert "Model A = 0.886 mm (claw stroke)" in res.legend_entries
    t = pd.read_csv(res.csv)
    assert (t["series"] == "model_A").sum() == t["claw"].nunique()
    assert C.check_amplitude_sweep(res.csv) == []


def test_friction_check_uses_the_drive_periods(tmp_path):
    """A per-period maximum on a flank passes when it is its period's maximum, and a marker
    that is not its period's maximum fails."""
    t = np.arange(0, 0.05, 0.001)
    y = np.where(np.isclose(t, 0.009), 100.0, 5.0) + np.where(np.isclose(t, 0.010), 60.0, 0.0)
    rows = [pd.DataFrame({"panel": "b", "series": "trace", "time_s": t, "force_mN": y}),
            pd.DataFrame({"panel": "b", "series": "window", "time_s": [0.0, 0.010, 0.020, 0.030, 0.040]}),
            pd.DataFrame({"panel": "b", "series": "peak", "time_s": [0.009, 0.010], "force_mN": [100.0, 65.0]})]
    good = pd.concat(rows, ignore_index=True)
    assert not any("panel b" in p for p in C.check_friction(good))
    bad = good.copy()
    i = bad.index[(bad["series"] == "peak") & np.isclose(bad["time_s"], 0.010)][0]
    bad.loc[i, ["time_s", "force_mN"]] = [0.011, 5.0]  # not the maximum of its period
    assert any("1 of 2 marked peaks are not the maximum of their drive period" in p for p in C.check_friction(bad))


# ----------------------------------------------------------------------------- gap figures


def _gap_report() -> dict:
    def sub(base, cands, sel, final):
        return {"baseline": {"heldout": {"T": base}}, "candidates": {k: {"heldout": {"T": v}} for k, v in cands.items()},
                "selected": sel, "final": {"heldout": {"T": final}}}
    return {"subsystems": {
        "transmission": sub(55.5, {"transmission_compliance": 0.04, "amplitude_rolloff": 23.0}, ["transmission_compliance"], 0.04),
        "locomotion": sub(1025.0, {"claw_slip": 320.0, "wall_contact": 690.0, "velocity_drag": 1024.0},
                          ["claw_slip", "wall_contact"], 150.0)}}


def test_gap_figures_meet_the_paper_figure_standard(tmp_path):
    from threep_analysis.figures.build import check_gap_figures
    from threep_analysis.gap.figures import write_figures

    f = np.arange(10.0, 260.0, 10.0)
    rmap = pd.concat([pd.DataFrame({"observable": "speed tunnel a=1", "frequency_hz": f, "z": 3 * np.sin(f / 40)}),
                      pd.DataFrame({"observable": "sweep amplitude", "frequency_hz": f, "z": -7.1})])
    held = pd.concat([pd.DataFrame({"setup": s, "amplitude": a, "frequency_hz": f, "n": 2, "mean_speed_mm_s": 1.5 * f,
                                    "sd_speed_mm_s": 5.0, "pred_before_mm_s": 1.4 * f, "pred_after_mm_s": 1.5 * f})
                      for s, a in (("free", 1.0), ("tunnel", 0.5))])
    names = write_figures(tmp_path, _gap_report(), rmap, held)
    assert names == ["residual_map.png", "overlay_heldout.png", "candidate_ranking.png"]
    assert check_gap_figures(tmp_path) == {"residual_map": [], "overlay_heldout": [], "candidate_ranking": []}
    from PIL import Image

    for n in names:
        with Image.open(tmp_path / n) as im:
            assert im.size[0] == 2100  # 7 in at 300 dpi
    rec = C.read_record(tmp_path / "residual_map.png")
    assert not any("a=1" in t or "a = 1" in t for t in rec["texts"])
    rank = pd.read_csv(tmp_path / "candidate_ranking.csv")
    assert rank.loc[rank["kind"] == "baseline", "sqrt_T"].round(3).tolist() == [pytest.approx(7.45, abs=1e-2), 32.016]
    assert json.loads(json.dumps(rec))["problems"] == []


def test_residual_map_colour_scale_does_not_saturate():
    from threep_analysis.gap.figures import residual_map_figure

    f = np.arange(10.0, 60.0, 10.0)
    rmap = pd.DataFrame({"observable": ["sweep amplitude"] * 5 + ["vertical sd"] * 5,
                         "frequency_hz": np.r_[f, f], "z": np.r_[np.full(5, -7.1), [0, 1, 12.3, 1, 0]]})
    with style():
        fig, _ = residual_map_figure(rmap)
    im = fig.axes[0].images[0]
    assert im.norm.vmin <= -12.3 and im.norm.vmax >= 12.3
    colours = {tuple(np.round(im.cmap(im.norm(v)), 4)) for v in (-7.1, -6.0)}
    assert len(colours) == 2  # -7.1 is not drawn as the colour of -6
