# Snakemake >= 9 profile for one machine: all cores, safe restarts.
# Use:  snakemake --profile profiles/local   (override with e.g. --cores 2)
cores: all
rerun-incomplete: true
printshellcmds: true
