# Default configuration. Override on the command line, e.g.
#   snakemake --cores all all --config dataset=mydata
dataset: demo
raw_dir: data/raw
results_dir: results
truth_dir: data/truth   # virtual-lab truth <truth_dir>/<dataset>.json, read only by the report's headline table
claw_threshold_mm_s: 35.0
locomotion:
  dip_min_rel_depth: 0.05   # a narrow-band speed dip must be >= 5 % below its neighbours' line
bootstrap:
  n_resamples: 2000
  seed: 0
viewer:
  trials: default   # default = one per frequency and setup; all = every locomotion trial
gap_benchmark:      # `snakemake --cores all gap_benchmark` (not part of `all`)
  n: 40
  seed: 0
  dir: results/benchmark
