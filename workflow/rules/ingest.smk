# Stage 1 - ingest: validate the dataset, read DLTdv files, reconstruct 3-D, write tidy tracks;
# the force traces likewise (one checked table).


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
        "{params.stage:q} ingest --dataset {params.dataset:q} --experiment "
        "{wildcards.experiment:q} --out {output:q} 2> {log:q} || (cat {log:q} >&2; exit 1)"


rule forces:
    """Checked force traces of the friction tests, one tidy table (validation first, so a
    bad force file stops the run before the stages that wait for the stopping fits)."""
    input:
        meta=meta_files(),
        data=trial_files("claw_drag") + trial_files("claw_self_pull"),
    output:
        RES / "tracks" / "forces.parquet",
    params:
        stage=STAGE,
        dataset=RAW,
    priority: 10
    conda:
        ENV
    log:
        RES / "logs" / "forces.log",
    shell:
        "{params.stage:q} ingest-forces --dataset {params.dataset:q} --out {output:q} "
        "2> {log:q} || (cat {log:q} >&2; exit 1)"
