"""Values reported by Bloom et al. (Tables II and III) for the passive-arm induction test.

Keyed by (condition, frequency_hz). Lags are as printed: negative. They are read here as the
output of a correlation xcorr(motor, arm) whose lag is negative when the arm follows the motor
(MATLAB's convention), i.e. this pipeline's lag_s = −(paper lag); docs/armswing.md explains.
"""

from __future__ import annotations

# Table II: cross-correlation coefficient and time lag (s).
TABLE_II = {
    ("inplane", 0.67): (-0.99, -0.03),
    ("inplane", 0.80): (-0.99, -0.02),
    ("inplane", 1.10): (-0.99, -0.05),
    ("outofplane", 0.67): (-0.99, -0.02),
    ("outofplane", 0.80): (-0.99, -0.03),
    ("outofplane", 1.10): (-0.99, -0.05),
}

# Table III: range of motion (deg) and maximum computed torque (N·m).
TABLE_III = {
    ("inplane", 0.67): (34.8, 2.65),
    ("inplane", 0.80): (43.7, 4.38),
    ("inplane", 1.10): (69.6, 7.19),
    ("outofplane", 0.67): (35.2, 3.19),
    ("outofplane", 0.80): (43.6, 4.53),
    ("outofplane", 1.10): (63.2, 6.87),
}


def lookup(table: dict, condition: str, frequency_hz: float):
    """The paper's pair for (condition, frequency) or None when the paper has no such cell."""
    for (c, f), v in table.items():
        if c == condition and abs(f - frequency_hz) < 1e-6:
            return v
    return None
