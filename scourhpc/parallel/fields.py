"""The State fields a halo exchange sends between the passes of a step (parallel/halos.py), kept in one place."""

# stress-pass outputs that a later pass may read from neighbours (absent effects have 1-element placeholders)
POST_STRESS_FIELDS = ("tau_a", "tau_b", "yielded", "conc", "mu_eff")  # mu_eff: interface pairs
# what a step changes in the State before an evaluation or the shift reads it from neighbours: positions and
# densities, velocities and pressures, the yield flags (stress pass), the predictor's accelerations (read by
# the yield decision of the corrector's stress pass); phase, id and wall mirrors never change within a step
REFRESH_FIELDS = ("pos", "vel", "yielded", "acc")
