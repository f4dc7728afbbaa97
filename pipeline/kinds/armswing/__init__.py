"""Arm-swing induction study (Bloom et al. IV-A): a motor drives a passive arm through a cable.

Modules: ``protocol`` (schema of pipeline/kinds/armswing/protocols/armswing-induction.toml, trial names), ``dynamics``
(forward model of the bench), ``synth`` (synthetic bench generator), ``angles`` (IMU quaternion
to swing angle), ``pendulum`` (filtered derivatives and
the one-DOF pendulum torque), ``cycles`` (steady cycles from the motor angle), ``analysis`` (one
trial, cross-correlation by ``pipeline.stages.xcorr``), ``report`` (HTML + PDF). The study
runs through the one runner as the kind ``pipeline.kinds.armswing``. See docs/armswing.md.
"""
