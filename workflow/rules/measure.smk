# Stages 2-6 - measurements: transmission, friction, locomotion, claws, summary.
# Each rule is one job per experiment family (not per trial) and one call into
# threep_analysis.measure.stages via `python -m threep_analysis.pipeline`.

rule transmission:
    """Effective link length from the bench test; amplitude flatness from the sweep."""
    input:
        bench=tracks_of("transmission_bench"),
        sweep=tracks_of("transmission_sweep"),
        meta=meta_files(),
    output:
        bench=RES / "transmission" / "bench.csv",
        sweep=RES / "transmission" / "sweep.csv",
        json=RES / "transmission" / "transmission.json",
    params:
        stage=STAGE,
        dataset=RAW,
        boot=BOOT,
        outdir=lambda wc, output: Path(output.json).parent,
        # an experiment the dataset lacks has no tracks: leave its option out
        bench=lambda wc, input: ["--bench", input.bench] if input.bench else [],
        sweep=lambda wc, input: ["--sweep", input.sweep] if input.sweep else [],
    conda:
        ENV
    log:
        RES / "logs" / "transmission.log",
    shell:
        "{params.stage:q} transmission --dataset {params.dataset:q} {params.bench:q} "
        "{params.sweep:q} --out {params.outdir:q} {params.boot:q} 2> {log:q} "
        "|| (cat {log:q} >&2; exit 1)"


rule stopping:
    """Stopping tests: constant-deceleration fits, mu- and the resistive force."""
    input:
        tracks=RES / "tracks" / "stopping.parquet",
        meta=meta_files(),
    output:
        fits=RES / "friction" / "stopping.csv",
        json=RES / "friction" / "stopping.json",
    params:
        stage=STAGE,
        dataset=RAW,
        boot=BOOT,
        outdir=lambda wc, output: Path(output.json).parent,
    conda:
        ENV
    log:
        RES / "logs" / "stopping.log",
    shell:
        "{params.stage:q} stopping --dataset {params.dataset:q} --tracks {input.tracks:q} "
        "--out {params.outdir:q} {params.boot:q} 2> {log:q} || (cat {log:q} >&2; exit 1)"


rule friction:
    """Drag and self-pull peak forces, mu+ and the force ratio mu+/mu-."""
    input:
        stopping=stopping_fits(),
        forces=RES / "tracks" / "forces.parquet",
        meta=meta_files(),
    output:
        peaks=RES / "friction" / "peaks.csv",
        json=RES / "friction" / "friction.json",
    params:
        stage=STAGE,
        dataset=RAW,
        boot=BOOT,
        outdir=lambda wc, output: Path(output.json).parent,
        # without stopping tests there are no fits: leave the option out
        stopping=lambda wc, input: ["--stopping", input.stopping] if input.stopping else [],
    conda:
        ENV
    log:
        RES / "logs" / "friction.log",
    shell:
        "{params.stage:q} friction --dataset {params.dataset:q} {params.stopping:q} "
        "--forces {input.forces:q} --out {params.outdir:q} {params.boot:q} 2> {log:q} "
        "|| (cat {log:q} >&2; exit 1)"


rule locomotion:
    """Kalman/RTS body velocity, per-trial speed, speed vs frequency, breakpoints, dips."""
    input:
        tracks=RES / "tracks" / "locomotion.parquet",
        meta=meta_files(),
    output:
        kin=RES / "locomotion" / "kinematics.parquet",
        trials=RES / "locomotion" / "trials.csv",
        conditions=RES / "locomotion" / "conditions.csv",
        dips=RES / "locomotion" / "dips.csv",
        json=RES / "locomotion" / "locomotion.json",
    params:
        stage=STAGE,
        dataset=RAW,
        boot=BOOT,
        threshold=config["claw_threshold_mm_s"],
        dip_depth=config["locomotion"]["dip_min_rel_depth"],
        outdir=lambda wc, output: Path(output.json).parent,
    conda:
        ENV
    log:
        RES / "logs" / "locomotion.log",
    shell:
        "{params.stage:q} locomotion --dataset {params.dataset:q} --tracks {input.tracks:q} "
        "--out {params.outdir:q} --threshold {params.threshold:q} "
        "--dip-min-rel-depth {params.dip_depth:q} {params.boot:q} 2> {log:q} "
        "|| (cat {log:q} >&2; exit 1)"


rule claws:
    """Claw-state fractions per trial and frequency; constrained fit of the three curves."""
    input:
        kin=RES / "locomotion" / "kinematics.parquet",
        trials=RES / "locomotion" / "trials.csv",
    output:
        fractions=RES / "claws" / "fractions.csv",
        by_freq=RES / "claws" / "fractions_by_frequency.csv",
        json=RES / "claws" / "claws.json",
    params:
        stage=STAGE,
        boot=BOOT,
        outdir=lambda wc, output: Path(output.json).parent,
    conda:
        ENV
    log:
        RES / "logs" / "claws.log",
    shell:
        "{params.stage:q} claws --kinematics {input.kin:q} --trials {input.trials:q} "
        "--out {params.outdir:q} {params.boot:q} 2> {log:q} || (cat {log:q} >&2; exit 1)"


rule summary:
    """The headline numbers of every stage, with CIs and excluded trials, in one JSON."""
    input:
        stage_jsons(),
    output:
        RES / "summary.json",
    params:
        stage=STAGE,
    conda:
        ENV
    log:
        RES / "logs" / "summary.log",
    shell:
        "{params.stage:q} summary {input:q} --out {output:q} 2> {log:q} "
        "|| (cat {log:q} >&2; exit 1)"
