"""Statistics stage: decision rules, tests and effect sizes of Pan et al. 2023 (III-F), plus replication.

Public entry points (tidy DataFrames in, tidy DataFrames and qc records out):

- :func:`pipeline.kinds.shoulder.statistics.kinematic.compare_kinematics` -> stats_kinematics.csv rows
- :func:`pipeline.kinds.shoulder.statistics.emg.compare_emg` -> stats_emg.csv rows
- ``kinematic.describe_kinematics``, ``kinematic.kinematic_changes``, ``emg.describe_emg``,
  ``emg.emg_changes`` -> descriptives and changes of medians for the report
- ``replication.load_reference``, ``replication.build_replication`` -> replication.csv rows

Rules are documented in :mod:`pipeline.stats.decision`, effect sizes in
:mod:`pipeline.stats.effect_sizes`; pingouin is reached only through ``_pingouin``; the SPM
step's RFT threshold (spm1d's search, bit for bit) is computed in :mod:`pipeline.stats.rft`.
"""
