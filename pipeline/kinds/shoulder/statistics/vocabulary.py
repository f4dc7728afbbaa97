"""The shoulder study's label vocabulary for the statistics library: its protocol's tasks,
conditions and muscles, the kinematic metrics, the condition pairs and the waveform curves, in
the order the tables list them."""

from __future__ import annotations

from pipeline.kinds.shoulder.protocol import (
    CONDITION_PAIRS,
    KNOWN_CONDITIONS,
    KNOWN_TASKS,
    Protocol,
)
from pipeline.stats.vocabulary import Vocabulary

#: kinematics.csv metrics in table order (docs/results-tables.md).
METRIC_ORDER = ("limb_angle_rmse", "gh_rmse", "trunk_rmse", "limb_angle_rom")
#: The reference study's muscles (Pan et al. 2023, III-C-1), the order of pipeline/kinds/shoulder/protocols/nesm-gamma.toml.
PAPER_MUSCLES = ("TD", "MD", "AD", "PD", "PM")
#: The SPM curves of trajectories.csv (quantity, axis, untested leading points), in report
#: order: θ_lb, then ΔP_GH and ΔP_Trk per axis, which are offsets from their first point (zero
#: there for everyone, so it is not tested).
SPM_CURVES = (
    ("limb_angle", "", 0),
    ("delta_gh", "x", 1),
    ("delta_gh", "y", 1),
    ("delta_gh", "z", 1),
    ("delta_trunk", "x", 1),
    ("delta_trunk", "y", 1),
    ("delta_trunk", "z", 1),
)

#: The reference protocol's vocabulary: the default of the comparisons when no protocol is given.
PAPER = Vocabulary(
    task=KNOWN_TASKS,
    condition=KNOWN_CONDITIONS,
    muscle=PAPER_MUSCLES,
    metric=METRIC_ORDER,
    pairs=CONDITION_PAIRS,
    curves=SPM_CURVES,
)


def vocabulary(protocol: Protocol) -> Vocabulary:
    """The vocabulary of ``protocol``: its tasks, conditions and muscles in its order."""
    return Vocabulary(
        task=tuple(protocol.tasks),
        condition=tuple(protocol.conditions),
        muscle=tuple(protocol.devices.emg.muscles),
        metric=METRIC_ORDER,
        pairs=CONDITION_PAIRS,
        curves=SPM_CURVES,
    )
