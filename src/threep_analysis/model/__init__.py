"""Models of the 3P robot: transmission kinematics (eqs. 1-3) and the deterministic and
stochastic two-anchor push-pull models (eqs. 4-19) with an exact event-driven solver.

Entry points: :func:`threep_analysis.model.two_anchor.mean_speed`,
:func:`threep_analysis.model.sweep.sweep`, :func:`threep_analysis.model.overlay.fit_overlay`,
:func:`threep_analysis.model.fig10.write_fig10`. See docs/model.md.
"""
