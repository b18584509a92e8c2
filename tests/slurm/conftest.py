"""tests/slurm holds the real-SLURM check (make test-slurm), not pytest tests: collect nothing."""

collect_ignore_glob = ["*"]
