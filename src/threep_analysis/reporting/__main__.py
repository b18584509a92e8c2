"""``python -m threep_analysis.reporting``: write the headline table (see :mod:`.headline`)."""

from threep_analysis.reporting.headline import main

raise SystemExit(main())
