"""The virtual lab: a mechanism-level digital twin of the 3P robot and its instruments
that writes raw datasets in the raw-data contract plus a separate truth file.

Only the CLI (``threep lab generate``), the gap benchmark orchestration and tests may
import this package; analysis code must not (tests/test_architecture.py).
"""
