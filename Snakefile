# threep-analysis workflow: raw dataset -> tracks -> measurements -> models -> figures/report.
# This file only includes the rule modules; see workflow/rules/*.smk.

include: "workflow/rules/common.smk"
include: "workflow/rules/runlock.smk"
include: "workflow/rules/ingest.smk"
include: "workflow/rules/measure.smk"
include: "workflow/rules/model.smk"
include: "workflow/rules/viewer.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/gap.smk"
include: "workflow/rules/report.smk"


rule all:
    input:
        all_outputs,
    default_target: True
