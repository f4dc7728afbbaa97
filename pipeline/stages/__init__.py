"""Analysis stages as pure functions on numpy arrays (no file access).

Kinematic: ``sync`` (clock alignment), ``calibrate`` (tracker frame S -> robot frame O),
``ghfit`` (GH centre sphere fit), ``angles`` (limb angle, eq. 10-12), ``gaps`` (tracker
dropouts), ``segment`` (cycles). EMG: ``emg_settings``, ``emg_segments``, ``emg_filters``,
``emg_mvc``, ``emg_cycles``, ``emg_qc``. The study runner (``pipeline.runner.study`` via
``pipeline.kinds.shoulder.trial``) composes them per trial; the shoulder's kinematic metrics
are its own (``pipeline.kinds.shoulder.metrics``).
"""
