# The paper's figures (PNG + PDF + the plotted data as CSV), one job for all of them.


rule figures:
    """Fig. 4, 6, 7, 8, 9, 10, 13 and the friction panel from the stage outputs."""
    input:
        stages=stage_jsons(),
        tables=figure_tables(),
        fig10=RES / "model" / "fig10" / "fig10d_curves.csv",
        overlay=overlay_curves(),
        overlay_params=overlay_params(),  # Fig. 8 names the runs the model was fitted to
        meta=meta_files(),
    output:
        [
            report(
                RES / "figures" / f"{name}.png",
                caption=f"../report/{name}.rst",
                category=FIGURE_CATEGORY[name],
            )
            for name in FIGURES
        ],
        [RES / "figures" / f"{name}.{ext}" for name in FIGURES for ext in ("pdf", "csv")],
    params:
        stage=STAGE,
        dataset=RAW,
        res=RES,
        fig10dir=lambda wc, input: Path(input.fig10).parent,
        overlay=lambda wc, input: ["--overlay-curves", input.overlay] if input.overlay else [],
        only=FIGURES,
    conda:
        ENV
    log:
        RES / "logs" / "figures.log",
    shell:
        "{params.stage:q} figures --dataset {params.dataset:q} --results {params.res:q} "
        "--fig10-dir {params.fig10dir:q} {params.overlay:q} --only {params.only:q} "
        "> {log:q} 2>&1 && (grep -h '^not drawn:' {log:q} >&2 || true) "
        "|| (cat {log:q} >&2; exit 1)"
