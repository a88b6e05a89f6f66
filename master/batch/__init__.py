"""Sweeps of many runs and the paper's studies built on them."""

#: The studies' names, in the paper's order (:data:`railjoint.batch.studies.STUDIES` holds them
#: in this order; kept here so that the command line lists them without importing the studies).
STUDY_NAMES = ("response", "elements", "layers-beams", "pad-stiffness", "support-stiffness",
               "wheelset-mass", "joint-shape", "formulas", "speed-comparison", "joint-stiffness",
               "joint-geometry", "hanging-sleepers")
