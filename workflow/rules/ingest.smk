# Stage 1 - ingest: validate the dataset, read DLTdv files, reconstruct 3-D, write tidy tracks.


rule tracks:
    """Tidy 3-D tracks of one experiment type (validation runs first, inside the job)."""
    input:
        meta=meta_files(),
        data=lambda wc: trial_files(wc.experiment),
    output:
        RES / "tracks" / "{experiment}.parquet",
    params:
        stage=STAGE,
        dataset=RAW,
    wildcard_constraints:
        experiment="locomotion|stopping|transmission_bench|transmission_sweep",
    conda:
        ENV
    log:
        RES / "logs" / "tracks_{experiment}.log",
    shell:
        "{params.stage} ingest --dataset {params.dataset:q} --experiment {wildcards.experiment} "
        "--out {output:q} 2> {log:q} || (cat {log:q} >&2; exit 1)"
