"""Every figure builds from the `quick` virtual-lab dataset through the real stages, and
passes the file checks; data checks run on what the pipeline produced."""

from __future__ import annotations

from pathlib import Path

import pytest

from threep_analysis.figures import checks as C
from threep_analysis.figures.build import (
    CAPTIONS_DIR,
    FIGURES,
    REQUIRED_TEXT,
    build_figures,
    check_figures,
    load_quantities,
)


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    from threep_analysis.cli import main as cli_main
    from threep_analysis.measure import stages as S
    from threep_analysis.model.fig10 import write_fig10
    from threep_analysis.pipeline import ingest

    root = tmp_path_factory.mktemp("quick")
    ds, res = root / "raw", root / "results"
    assert cli_main(["lab", "generate", "--preset", "quick", "--out", str(ds), "--truth", str(root / "truth.json")]) == 0
    for e in ("locomotion", "stopping", "transmission_bench", "transmission_sweep"):
        ingest(ds, e, res / "tracks" / f"{e}.parquet")
    S.run_transmission(ds, res / "tracks/transmission_bench.parquet", res / "tracks/transmission_sweep.parquet",
                       res / "transmission", n_boot=100)
    S.run_stopping(ds, res / "tracks/stopping.parquet", res / "friction", n_boot=100)
    S.run_friction(ds, res / "friction/stopping.csv", res / "friction", n_boot=100)
    S.run_locomotion(ds, res / "tracks/locomotion.parquet", res / "locomotion", n_boot=100)
    S.run_claws(res / "locomotion/kinematics.parquet", res / "locomotion/trials.csv", res / "claws", n_boot=100)
    write_fig10(res / "model", seeds=1)
    built, skipped = build_figures(ds, res, fig10_dir=res / "model")
    return {"ds": ds, "res": res, "built": built, "skipped": skipped, "q": load_quantities(res)}


def test_every_figure_is_built(quick):
    assert quick["skipped"] == {}
    assert set(quick["built"]) == set(FIGURES)


@pytest.mark.parametrize("name", FIGURES)
def test_quick_figure_files_pass(quick, name):
    labels, legend = REQUIRED_TEXT[name]
    assert C.check_figure_files(Path(quick["res"]) / "figures" / name, labels, legend) == []


STOP_START_GAP = ("issue 23: the virtual lab's 30 Hz free runs are not stop-start at the pipeline's "
                  "resolution (Kalman speed below 20 % of the mean in 0 of the 8 shown cycles)")


@pytest.mark.parametrize("name", ["fig4", "fig6", pytest.param("fig7", marks=pytest.mark.xfail(
    strict=True, reason=STOP_START_GAP)), "fig10", "fig13"])
def test_quick_data_checks_pass(quick, name):
    probs = check_figures(Path(quick["res"]) / "figures", quick["q"], [name])
    assert probs[name] == []


def test_quick_fig7_checks_other_than_stop_start_pass(quick):
    csv = Path(quick["res"]) / "figures" / "fig7.csv"
    assert C.check_kinematics_examples(csv) == []
    assert C.check_caption_files(csv.with_suffix(".png"), CAPTIONS_DIR / "fig7.rst") == []
    probs = C.check_stop_start(csv)
    assert len(probs) == 1 and "no stop-start" in probs[0], probs  # the known gap, see above


def test_quick_speed_curve_rises_with_dip(quick):
    # the quick grid (5 frequencies) cannot show the plateau; it does show the rise and the 50 Hz dip.
    # Its neighbours are 30 and 80 Hz and each condition has 2 trials: the quick preset's
    # expected depth below that line is 0.14-0.17 (truth, seeds 0 and 1), so the check asks
    # for 0.10 here, not the 0.15 it asks of the paper grid's 40/60 Hz neighbours
    csv = Path(quick["res"]) / "figures" / "fig8.csv"
    assert C.check_speed_curve(csv, expect_plateau=None, expect_dip_hz=50.0, setup="free",
                               min_dip_rel=0.10) == []


@pytest.mark.xfail(reason="quick lab data: forward-slip fraction rises 0.39 -> 0.78 with frequency, the "
                          "constant-P_forward fit is 0.08-0.14 RMS off the data (reported to the lead)", strict=False)
def test_quick_claw_fit_describes_the_data(quick):
    assert C.check_claw_fractions(Path(quick["res"]) / "figures" / "fig9.csv", {"quantities": quick["q"]}) == []


def test_quick_self_pull_peaks_are_their_periods_maxima(quick):
    """Each marked self-pull peak is the maximum of its drive period (the estimator's
    definition, periods drawn in the figure), one per period."""
    assert C.check_friction(Path(quick["res"]) / "figures" / "friction.csv", {"quantities": quick["q"]}) == []
