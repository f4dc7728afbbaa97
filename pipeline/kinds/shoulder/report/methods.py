"""The report's Methods text, generated from the protocol that was actually used.

Every number in these paragraphs is read from the ``Protocol`` (no default is restated here), so a
changed protocol value appears in the text. The paragraphs are plain strings (the template
escapes them) meant to be pasted into a paper's methods section and edited there.
"""

from __future__ import annotations

from pipeline.kinds.shoulder.protocol import Protocol, SyncLink
from pipeline.kinds.shoulder.report.cor_tracking import methods_paragraph as cor_tracking_paragraph
from pipeline.stages.emg_filters import envelope_window_samples

_STREAM_NAMES = {"robot": "robot", "aurora": "EM tracker", "emg": "EMG"}
_METHOD_NAMES = {
    "trigger": "the wired digital trigger the robot sends to the EMG system",
    "abrupt-movement": "an abrupt movement at the start of the trial (cross-correlation of the "
    "event signals)",
    "common-clock": "their common recording clock (Lab Streaming Layer time stamps; offset 0)",
}
_ADJUST_NAMES = {"bonf": "Bonferroni", "holm": "Holm–Bonferroni"}
_CONDITION_NAMES = {"baseline": "baseline", "unlocked": "HIL-unlocked", "locked": "HIL-locked"}


def _num(x: float) -> str:
    """A protocol number as written in prose: no trailing zeros (20.0 -> 20, 0.05 -> 0.05)."""
    return f"{x:g}"


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _join(items: list[str]) -> str:
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def condition_label(condition: str) -> str:
    """The condition's name in prose (``locked`` -> ``HIL-locked``)."""
    return _CONDITION_NAMES.get(condition, condition)


def bandpass_orders(design_order: int) -> tuple[int, int]:
    """(transfer-function order per pass, effective order after forward-backward filtering).

    A Butterworth band-pass of design order N has a 2N-order transfer function; running it forward
    and backward squares its magnitude response, so the effective order is 4N (see
    ``pipeline.stages.emg_settings.EmgSettings``).
    """
    return 2 * design_order, 4 * design_order


def _sync_sentence(conditions: list[str], links: tuple[SyncLink, ...], delay_s: float) -> str:
    parts = []
    for link in links:
        how = _METHOD_NAMES.get(link.method, link.method)
        parts.append(
            f"the {_STREAM_NAMES.get(link.target, link.target)} clock was aligned to the "
            f"{_STREAM_NAMES.get(link.reference, link.reference)} clock by {how}"
        )
    where = _join([condition_label(c) for c in conditions])
    text = f"In {where} trials, {_join(parts)}"
    robot_free = all(link.reference != "robot" for link in links)
    if robot_free and any(link.method == "abrupt-movement" for link in links):
        text += (
            f", allowing an electromechanical delay of {_num(delay_s * 1000)} ms between the EMG "
            "burst and the movement it causes"
        )
    return text + "."


def sync_paragraph(protocol: Protocol) -> str:
    """One sentence per group of conditions that share the same sync links."""
    groups: dict[tuple[SyncLink, ...], list[str]] = {}
    for c in protocol.conditions:
        links = protocol.sync.links_for(c)
        if links:
            groups.setdefault(links, []).append(c)
    delay = protocol.sync.electromechanical_delay_s
    sentences = [_sync_sentence(conds, links, delay) for links, conds in groups.items()]
    return " ".join(sentences) + " Times are expressed on the clock of the reference stream."


def methods_paragraphs(protocol: Protocol) -> list[str]:
    """The Methods section as a list of paragraphs (plain text, units written out)."""
    p = protocol
    dev, mv, mvc, emg, st = p.devices, p.movement, p.mvc, p.emg, p.statistics
    tf_order, eff_order = bandpass_orders(emg.bandpass_order)
    low, high = emg.bandpass_hz
    win_ms = emg.envelope_window_s * 1000
    win_n = envelope_window_samples(emg.envelope_window_s, dev.emg.rate_hz)
    conditions = _join([condition_label(c) for c in p.conditions])

    out = [
        f"Protocol {p.name} version {p.version} was applied to {len(p.tasks)} tasks "
        f"({_join(list(p.tasks))}) under {len(p.conditions)} conditions ({conditions}). "
        f"Robot joint encoders ({dev.robot.model}) were sampled at {_num(dev.robot.rate_hz)} Hz, "
        f"the {dev.aurora.model} electromagnetic tracker at {_num(dev.aurora.rate_hz)} Hz "
        f"(sensors {_join(list(dev.aurora.sensors))}) and surface EMG ({dev.emg.model}) at "
        f"{_num(dev.emg.rate_hz)} Hz from {len(dev.emg.muscles)} muscles "
        f"({_join(list(dev.emg.muscles))}). Each trial comprised {mv.repetitions} back-and-forth "
        f"repetitions paced by a metronome at {_num(mv.metronome_bpm)} bpm "
        f"({mv.beats_per_repetition} beats per repetition, {_num(mv.repetition_s)} s); the last "
        f"{mv.analysed_repetitions} repetitions were analysed.",
        #
        sync_paragraph(p),
        #
        "Tracker poses were mapped to the robot frame through the pose of the calibration "
        f"sensor held still on the calibration link ({_num(p.calibration.static_window_s[0])}–"
        f"{_num(p.calibration.static_window_s[1])} s of the calibration trial; samples more than "
        f"{_num(p.calibration.max_position_dev_m * 1000)} mm or "
        f"{_num(p.calibration.max_angle_dev_deg)}° from the medoid pose rejected). The "
        "glenohumeral (GH) centre was located in the acromion sensor frame by a least-squares "
        "sphere fit to the upper-arm sensor positions of the centre-of-rotation trial"
        + (", refined geometrically after the algebraic solution" if p.gh_fit.refine else "")
        + f" (sweeps narrower than {_num(p.gh_fit.min_span_deg)}° rejected). Tracker dropouts "
        f"of up to {p.gaps.max_fill_samples} samples "
        f"({_num(p.gaps.max_fill_samples / dev.aurora.rate_hz * 1000)} ms) were interpolated; "
        "cycles touching longer dropouts were excluded, and a trial with fewer than "
        f"{p.gaps.min_cycles} remaining cycles was excluded.",
        #
        "The limb angle θ_lb was computed from the robot encoders when the robot was worn and "
        "from the upper-arm sensor orientation relative to the zero pose otherwise. Cycles were "
        f"delimited by successive {'minima' if mv.cycle_boundary == 'min' else 'maxima'} of "
        f"θ_lb and time-normalised to {mv.cycle_points} points (0–100 %). Per subject, task and "
        "condition, the mean and standard deviation across cycles of θ_lb and of the GH and trunk "
        "positions were computed; the mean trajectories offset by their first point give ΔP_GH "
        "and ΔP_Trk. The root-mean-square error (RMSE) of each HIL condition's mean trajectory "
        "against the baseline's was computed for θ_lb and for each axis of ΔP_GH and ΔP_Trk, "
        "together with the range of motion of θ_lb.",
        #
        f"EMG signals were band-pass filtered between {_num(low)} and {_num(high)} Hz with a "
        f"Butterworth filter of design order {emg.bandpass_order} ({_ordinal(tf_order)}-order "
        "transfer function) applied forward and backward (zero phase; effective order "
        f"{eff_order}, cut-offs at −6 dB), and notch filtered at {_num(emg.notch_hz)} Hz "
        f"(second-order IIR, Q = {_num(emg.notch_q)}"
        + (
            f", plus {emg.notch_harmonics} harmonic(s)"
            if emg.notch_harmonics
            else ", fundamental only"
        )
        + ", forward-backward). The signals were full-wave rectified and smoothed with a "
        f"centred {_num(win_ms)} ms moving average ({win_n} samples). Each muscle's envelope was "
        f"normalised to its maximum voluntary contraction (MVC): {mvc.contractions} contractions "
        f"of {_num(mvc.contraction_s)} s separated by {_num(mvc.rest_s)} s of rest, processed "
        "identically, the MVC being the global maximum of the envelope over the detected "
        "contractions. The peak of each cycle was the mean of the top "
        f"{_num(emg.peak_top_fraction * 100)} % of its normalised values, and a subject's peak "
        "the mean over the analysed cycles.",
        #
        cor_tracking_paragraph(p),
        #
        f"Statistics used a significance level α = {_num(st.alpha)}. Normality was assessed with "
        "the Shapiro-Wilk test (normal when p ≥ α). Kinematic metrics were compared between "
        "HIL-unlocked and HIL-locked with a paired t-test (effect size Cohen's d_z) when the "
        + (
            "paired differences were normal"
            if st.kinematic_normality == "differences"
            else "values of both conditions were normal"
        )
        + ", otherwise with the Wilcoxon signed-rank test (effect "
        "size matched-pairs rank-biserial r). EMG peaks were compared across the three "
        "conditions with a one-way repeated-measures ANOVA (Mauchly's sphericity test, "
        "Greenhouse-Geisser correction when rejected; effect size partial η²) followed by paired "
        "t-tests when "
        + (
            "every condition's values were normal"
            if st.emg_normality == "conditions"
            else "the model residuals were normal"
        )
        + ", otherwise with the Friedman test (effect size Kendall's W) followed by Wilcoxon "
        "signed-rank tests; post hoc p-values were adjusted with the "
        f"{_ADJUST_NAMES.get(st.adjust, st.adjust)} method over the three pairs. Group results "
        "are reported as median [interquartile range, 25th–75th percentile]; changes are "
        "percentages of the first condition's median.",
    ]
    return out
