"""The shoulder-compatibility kind (the NESM-γ study of Pan et al., IEEE TNSRE 2023): its protocol schema, trial analyses, statistics, report, generator, exports, simulated devices and 3D view."""
