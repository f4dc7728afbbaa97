"""Text of ``ground_truth/README.md`` written beside every generated study."""

README = """\
# Ground truth of a synthetic exocompat study

Written by `exocompat synth` (pipeline/synth). Every value below comes from the generator's
noise-free forward model, so results of `exocompat run` can be compared with it row by row.

## Clocks
The true clock of a trial is the robot clock (it also exists, unrecorded, in baseline trials).
Each other device samples regularly on its own clock, with
`t_true = t_dev + offset_s + drift_ppm * 1e-6 * (t_dev - t0_dev)`, t0_dev = its first sample.

## Contract tables (docs/results-tables.md columns)
- `sync.csv`: t_reference = t_target + offset_s at the target's first sample, drifting by
  drift_ppm (exact values of the clock model). Reference robot in unlocked/locked trials
  (robot-emg by trigger, robot-aurora by abrupt movement), emg in baseline (emg-aurora).
  quality = 1 (truth). Only the 9 task trials have rows (calib, cor and mvc trials need no sync).
- `calibration.csv`: gh_center_x|y|z = P_GH in the AM sensor frame (mm, constant by
  construction: the AM sensor is rigid with the GH centre); gh_radius = |UA sensor - GH centre|
  (mm), the radius of the sphere the UA positions in the AM frame lie on; cor_residual_rms = 0,
  the noise-free residual (the recorded positions add about 0.7-1 mm of tracker noise);
  calib_position_x|y|z and calib_rotation_deg = translation (mm) and rotation angle (deg) of
  T_B^S = (T_S^O)^-1 T_B^O, T_B^O from the protocol.
- `kinematics.csv`: cycles = the true cycles (see cycles.csv), the last `analysed_repetitions`
  analysed. For each cycle the noise-free limb angle, P_GH and P_Trk (frame O, mm) are evaluated
  at `cycle_points` equally spaced true times from its start to its end (both included) and
  averaged over the analysed cycles. dP = mean trajectory minus its first point.
  limb_angle_rmse (deg) = RMS over the points of (mean θ_lb of the condition - baseline's);
  gh_rmse / trunk_rmse (mm, axis x|y|z) = RMS of (dP condition - dP baseline) per axis;
  limb_angle_rom (deg) = max - min of the mean θ_lb cycle (all three conditions).
  In unlocked and locked trials the GH centre and the trunk also deviate randomly from the
  natural pattern on the axes the task does not drive (x, y in abd-frontal; x, z in the
  flexions), drawn from the same distribution in both conditions (cohort spec hil_*_dev_sd_mm),
  so those RMSE components are a few mm in both.
- `emg_mvc.csv`: the protocol's EMG chain (band-pass, notch, rectification, moving average,
  pipeline.stages.emg_filters) applied to the clean EMG of the muscle's mvc trial (same carrier
  realisation, without mains, motion artefact, ADC clipping/quantisation or faults); MVC = maximum
  of that envelope over the three contraction windows (V).
- `emg_peaks.csv`: the same chain on each task trial's clean EMG, divided by the MVC (% MVC);
  per analysed cycle (true boundaries mapped to the EMG clock) the mean of the top
  `peak_top_fraction` of the samples with t0 <= t <= t1; the trial's peak = mean over cycles.
- `cor_tracking.csv` (trials with the robot): subject, task, condition, quantity, axis, value,
  unit, as the results table. pipeline.stages.cor_tracking applied on the robot clock (100 Hz)
  to the noise-free robot CoR (the passive chain's O_GH before encoder quantisation) and the
  true GH centre over the true analysed cycles, without noise correction. The cohort spec's
  `[cor_tracking]` table sets the chain model: a per-subject donning offset
  (normal, `donning_offset_sd_mm` per axis), a friction deadband (play operator per axis of
  frame O, width uniform in `deadband_mm`) and a first-order lag (time constant uniform in
  `time_constant_s`); the locked chain is frozen where the model puts it at the first robot
  sample. Without the table the chain follows GH exactly (offsets and errors 0).

## Other files
- `cycles.csv`: subject, task, condition, cycle (1..12), analysed, t_start_s, t_end_s (true
  clock), t_far_s (far turning point), and the same boundaries on the EMG and Aurora clocks.
  A cycle starts and ends at the turning point at the zero-pose end of the movement: maxima of
  θ_lb in abd-frontal and flex-sagittal (zero pose 90°, arm horizontal), minima in
  flex-horizontal (zero pose 0°, arm lateral).
- `trajectories/<trial>.npz`: t_s (true clock, robot rate), limb_angle_deg, p_gh_mm (n, 3),
  p_trk_mm (n, 3) in frame O, cycles_s (12, 2), t_event_s (sync jerk centre; NaN if none).
- `field_generator.csv`: T_S^O per subject (16 matrix entries T_S_O_ij, position m, quaternion).
- `subjects.csv`: drawn anthropometry (height, upper-arm length, GH radius, EMG gains).
- `faults.csv`: injected faults (subject, trial file, kind, target, start_s, end_s on the
  device clock of the target, detail). Kinds: tracker-dropout, emg-detached, emg-saturation, emg-dropped-blocks,
  missing-trial, truncated-file, missing-sync-event. Truth rows are written for faulty trials too
  (they are the model's values, not what a pipeline can recover).

## Limb angle conventions (Pan et al. 2023 eq. 10-12)
abd-frontal / flex-sagittal: θ_lb = elevation in the task plane, 90° at the zero pose;
flex-horizontal: θ_lb = azimuth of the horizontal arm from lateral (+x) towards anterior (+y),
0° at the zero pose. The robot encoders satisfy eq. 12 up to their quantisation.
"""
