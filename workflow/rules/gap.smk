# Sim-to-real gap diagnosis: where the deterministic sim misses, which effect explains it.


rule gap_diagnose:
    """Calibrate the sim on a training split, localize the residuals, rank candidate effects
    on held-out data with an absolute test; writes gap/report.json and figures."""
    input:
        gap_inputs(),
        meta=meta_files(),
    output:
        json=RES / "gap" / "report.json",
        heldout=RES / "gap" / "heldout_speeds.csv",
        figs=[
            report(RES / "gap" / f"{name}.png", caption=f"../report/gap_{name}.rst",
                   category="Gap")
            for name in ("residual_map", "overlay_heldout", "candidate_ranking")
        ],
        figfiles=[RES / "gap" / f"{name}.{ext}"
                  for name in ("residual_map", "overlay_heldout", "candidate_ranking") for ext in ("pdf", "csv")],
    params:
        py=PY,
        dataset=RAW,
        results=Path(config["results_dir"]),
        outdir=lambda wc, output: Path(output.json).parent,
    # numba runs the sim's batch kernel on this many threads; declared, so Snakemake does
    # not run other jobs on the same cores (oversubscribed, the job took 55 s instead of 45)
    threads: 2
    conda:
        ENV
    log:
        RES / "logs" / "gap_diagnose.log",
    shell:
        "NUMBA_NUM_THREADS={threads:q} {params.py:q} -m threep_analysis.cli gap diagnose "
        "{params.dataset:q} --results {params.results:q} --out {params.outdir:q} > {log:q} 2>&1 "
        "&& (grep -h ': gap not_diagnosed:' {log:q} >&2 || true) || (cat {log:q} >&2; exit 1)"


# Blind benchmark of the diagnosis (not part of `all`): `snakemake --cores all gap_benchmark
# --config gap_benchmark_n=40`. Each dataset is an independent job, so Snakemake spreads
# them over cores or cluster nodes (profiles/slurm).
# BENCH (gap_benchmark.dir) is defined and checked in common.smk
BENCH_IDS = [f"{i:03d}" for i in range(int(config["gap_benchmark"]["n"]))]


rule gap_benchmark_one:
    """Generate one virtual-lab dataset with a hidden cause, measure it, diagnose it blind."""
    output:
        BENCH / "runs" / "b{index}.json",
    params:
        stage=STAGE,
        seed=config["gap_benchmark"]["seed"],
        work=BENCH / "work",
    wildcard_constraints:
        index=r"\d{3}",
    conda:
        ENV
    threads: 1
    log:
        BENCH / "logs" / "b{index}.log",
    shell:
        # numba's parallel loops would otherwise take every core inside one job; one thread
        # per job lets Snakemake spread the datasets over cores and cluster nodes
        "NUMBA_NUM_THREADS={threads:q} {params.stage:q} gap-bench-one --index "
        "{wildcards.index:q} --seed {params.seed:q} --work {params.work:q} --out {output:q} "
        "> {log:q} 2>&1 || (cat {log:q} >&2; exit 1)"


rule gap_benchmark:
    """Attribution accuracy, confusion matrix, false attributions, gap closure."""
    input:
        expand(BENCH / "runs" / "b{index}.json", index=BENCH_IDS),
    output:
        json=BENCH / "benchmark.json",
        png=BENCH / "benchmark.png",
    params:
        stage=STAGE,
        outdir=BENCH,
    conda:
        ENV
    log:
        BENCH / "logs" / "aggregate.log",
    shell:
        "{params.stage:q} gap-bench-aggregate {input:q} --out {params.outdir:q} > {log:q} 2>&1 "
        "|| (cat {log:q} >&2; exit 1)"
