# Sim-to-real gap diagnosis: where the deterministic sim misses, which effect explains it.


rule gap_diagnose:
    """Calibrate the sim on a training split, localize the residuals, rank candidate effects
    on held-out data with an absolute test; writes gap/report.json and figures."""
    input:
        gap_inputs(),
        meta=meta_files(),
    output:
        json=RES / "gap" / "report.json",
        figs=[
            report(RES / "gap" / f"{name}.png", caption=f"../report/gap_{name}.rst",
                   category="Gap")
            for name in ("residual_map", "overlay_heldout", "candidate_ranking")
        ],
    params:
        py=PY,
        dataset=RAW,
        results=Path(config["results_dir"]),
        outdir=lambda wc, output: Path(output.json).parent,
    conda:
        ENV
    log:
        RES / "logs" / "gap_diagnose.log",
    shell:
        "{params.py} -m threep_analysis.cli gap diagnose {params.dataset:q} "
        "--results {params.results:q} --out {params.outdir:q} > {log:q} 2>&1 "
        "|| (cat {log:q} >&2; exit 1)"
