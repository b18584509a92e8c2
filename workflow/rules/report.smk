# The Snakemake HTML report: front page, headline table, and the `report` target.
#   snakemake --cores all report                                    # build what it shows
#   snakemake --cores all --report results/<dataset>/report.html report   # self-contained HTML


report: "../report/workflow.rst"


# Truth of a virtual-lab dataset; only the headline table reads it (real data has none).
TRUTH_FILE = Path(config.get("truth_dir", "data/truth")) / f"{DATASET}.json"


rule headline:
    """The paper's reported numbers beside the estimates with 95 % CI (and the truth)."""
    input:
        summary=RES / "summary.json",
        stages=stage_jsons(),
        truth=[str(TRUTH_FILE)] if TRUTH_FILE.is_file() else [],
    output:
        html=report(RES / "report" / "headline.html", caption="../report/headline.rst",
                    category="Headline"),
        csv=report(RES / "report" / "headline.csv", caption="../report/headline_csv.rst",
                   category="Headline"),
    params:
        py=PY,
        dataset=DATASET,
        truth=lambda wc, input: ["--truth", input.truth] if input.truth else [],
    conda:
        ENV
    log:
        RES / "logs" / "headline.log",
    shell:
        "{params.py:q} -m threep_analysis.reporting --summary {input.summary:q} "
        "--stages {input.stages:q} {params.truth:q} --html {output.html:q} --csv {output.csv:q} "
        "--dataset {params.dataset:q} "
        "> {log:q} 2>&1 || (cat {log:q} >&2; exit 1)"


rule report:
    """Everything the report shows: `all` plus the headline table (then run --report)."""
    input:
        all_outputs,
        rules.headline.output,
    localrule: True
