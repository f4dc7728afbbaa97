"""Synthetic cohort generator: a forward model of subjects, the NESM-γ exoskeleton and the
sensors, writing study folders with their ground truth (``pipeline.kinds.shoulder.synth.cohort``)."""
