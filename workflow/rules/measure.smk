# Stages 2-6 - measurements: transmission, friction, locomotion, claws, summary.
