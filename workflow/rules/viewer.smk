# Rerun recordings of the chosen locomotion trials (config viewer.trials).


rule viewer:
    """One .rrd per chosen trial (default: one per frequency and setup) plus index.json."""
    input:
        tracks=RES / "tracks" / "locomotion.parquet",
        kin=RES / "locomotion" / "kinematics.parquet",
        trials=RES / "locomotion" / "trials.csv",
        transmission=transmission_json(),
        overlay=overlay_params(),
    output:
        RES / "viewer" / "index.json",
    params:
        stage=STAGE,
        res=RES,
        dataset=DATASET,
        trials=VIEWER_TRIALS,
        threshold=config["claw_threshold_mm_s"],
        outdir=lambda wc, output: Path(output[0]).parent,
    conda:
        ENV
    log:
        RES / "logs" / "viewer.log",
    shell:
        "{params.stage:q} viewer --results {params.res:q} --out {params.outdir:q} "
        "--dataset {params.dataset:q} --trials {params.trials:q} "
        "--threshold {params.threshold:q} "
        "2> {log:q} || (cat {log:q} >&2; exit 1)"
