# Models: Fig. 10 model panels (data-independent) and the Fig. 8a overlays fitted to the data.


rule fig10_data:
    """Deterministic and stochastic two-anchor model traces and sweeps for Fig. 10."""
    output:
        b=RES / "model" / "fig10" / "fig10b_traces.csv",
        c=RES / "model" / "fig10" / "fig10c_traces.csv",
        d=RES / "model" / "fig10" / "fig10d_curves.csv",
        shapes=RES / "model" / "fig10" / "fig10d_shapes.json",
    params:
        stage=STAGE,
        outdir=lambda wc, output: Path(output.d).parent,
    conda:
        ENV
    log:
        RES / "logs" / "fig10_data.log",
    shell:
        "{params.stage:q} fig10-data --out {params.outdir:q} 2> {log:q} "
        "|| (cat {log:q} >&2; exit 1)"


rule model_overlay:
    """Fit the stochastic model to full-amplitude tunnel runs; predict the other conditions."""
    input:
        conditions=RES / "locomotion" / "conditions.csv",
        trials=RES / "locomotion" / "trials.csv",
        tracks=RES / "tracks" / "locomotion.parquet",
        claws=RES / "claws" / "claws.json",
        transmission=RES / "transmission" / "transmission.json",
        meta=meta_files(),
    output:
        fit=RES / "model" / "overlay" / "fit.csv",
        prediction=RES / "model" / "overlay" / "prediction.csv",
        curves=RES / "model" / "overlay" / "curves.csv",
        params=RES / "model" / "overlay" / "params.json",
    params:
        stage=STAGE,
        dataset=RAW,
        seed=config["bootstrap"]["seed"],
        outdir=lambda wc, output: Path(output.params).parent,
    conda:
        ENV
    log:
        RES / "logs" / "model_overlay.log",
    shell:
        "{params.stage:q} model-overlay --dataset {params.dataset:q} --conditions "
        "{input.conditions:q} --quantities {input.claws:q} {input.transmission:q} "
        "--tracks {input.tracks:q} --trials {input.trials:q} --out {params.outdir:q} "
        "--seed {params.seed:q} 2> {log:q} "
        "&& (grep -h '^model overlay not fitted:' {log:q} >&2 || true) "
        "|| (cat {log:q} >&2; exit 1)"
