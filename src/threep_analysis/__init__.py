"""threep_analysis: analysis and figure pipeline for the 3P push-pull crawling robot.

Subpackages mirror the architecture: ``io`` (readers, writers, validation), ``lab``
(virtual lab; imported only by the CLI, the gap benchmark orchestration and tests),
``measure`` (estimators), ``model`` (kinematics and two-anchor solvers), ``gap``
(sim-to-real diagnosis), ``figures``, ``viewer`` and ``cli``.
"""

__version__ = "0.1.0"
