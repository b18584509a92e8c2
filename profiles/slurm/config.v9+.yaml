# Snakemake >= 9 profile for a SLURM cluster via snakemake-executor-plugin-slurm (>= 2.8).
# Use:  snakemake --profile profiles/slurm            (target `all`)
#       snakemake --profile profiles/slurm gap_benchmark
# Snakemake 9 reads `profile.yaml`/`config.yaml` in a profile folder, optionally with a
# minimum-major infix (`config.v9+.yaml`); older Snakemake ignores this file on purpose.
# See docs/slurm.md for what to adjust on your cluster.
executor: slurm
jobs: 100                  # max SLURM jobs queued/running at once
latency-wait: 60           # s to wait for outputs to appear on the shared filesystem
rerun-incomplete: true     # rerun jobs whose outputs were left incomplete by a killed run
retries: 1                 # one resubmission; mem_mb and runtime below grow with `attempt`
keep-going: false
printshellcmds: true
# Every value below is a Python expression evaluated per job (snakemake resources).
# Partition and account come from the environment so the file need not be edited:
#   THREEP_SLURM_PARTITION=short THREEP_SLURM_ACCOUNT=mylab snakemake --profile profiles/slurm
# Empty means: the cluster's default partition / the plugin's account guess.
default-resources:
  slurm_partition: "__import__('os').environ.get('THREEP_SLURM_PARTITION', '')"
  slurm_account: "__import__('os').environ.get('THREEP_SLURM_ACCOUNT', '')"
  runtime: "30 * attempt"                              # minutes
  mem_mb: "max(2000, 4 * input.size_mb) * attempt"     # MB per job
  cpus_per_task: "threads"                             # follows each rule's `threads:`
# Heavier stages. Entries for rules the workflow does not (yet) have are ignored.
set-resources:
  tracks:             {mem_mb: "max(4000, 8 * input.size_mb) * attempt", runtime: "30 * attempt"}
  transmission:       {mem_mb: "4000 * attempt", runtime: "30 * attempt"}
  friction:           {mem_mb: "4000 * attempt", runtime: "30 * attempt"}
  stopping:           {mem_mb: "4000 * attempt", runtime: "30 * attempt"}
  locomotion:         {mem_mb: "8000 * attempt", runtime: "60 * attempt"}
  claws:              {mem_mb: "8000 * attempt", runtime: "60 * attempt"}
  summary:            {mem_mb: "2000 * attempt", runtime: "15 * attempt"}
  model_overlay:      {mem_mb: "4000 * attempt", runtime: "60 * attempt"}
  figures:            {mem_mb: "4000 * attempt", runtime: "30 * attempt"}
  viewer:             {mem_mb: "4000 * attempt", runtime: "30 * attempt"}
  gap_diagnose:       {mem_mb: "4000 * attempt", runtime: "120 * attempt"}
  gap_benchmark_one:  {mem_mb: "4000 * attempt", runtime: "120 * attempt"}
