"""Rerun recordings of locomotion trials (3-D tracks, kinematics, claw states, model overlay).

``recording.build_recording`` writes one trial's ``.rrd``; ``batch.write_recordings`` writes
the chosen trials of a dataset; ``open.open_trial`` opens a recording in the native or web
viewer. Analytics are kept off (see ``_analytics``); the force-on switch is removed from the
environment here, before rerun is imported anywhere in the package.
"""

from threep_analysis.viewer._analytics import disable_in_process as _disable_analytics

_disable_analytics()
