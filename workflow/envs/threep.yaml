# Software of every rule: the project's own pinned environment (requirements.lock).
# `make all` builds it as .venv; with --use-conda Snakemake can build it as a conda env.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../requirements.lock
      - -e ../..
