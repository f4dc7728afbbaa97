"""Range-of-motion coverage against human reference ranges (Bloom et al. Table IV)."""

from __future__ import annotations

import numpy as np


def coverage_pct(human_deg, device_deg):
    """Device maximum as a percentage of the human limit in the same direction, capped at 100.

    Angles carry the direction's sign (extension, adduction, internal rotation negative); a
    device value on the other side of zero covers 0 %. Works element-wise on arrays.
    """
    human = np.asarray(human_deg, dtype=float)
    device = np.asarray(device_deg, dtype=float)
    ratio = np.divide(
        device, human, out=np.zeros(np.broadcast(human, device).shape), where=human != 0
    )
    return np.clip(100.0 * ratio, 0.0, 100.0) + 0.0  # + 0.0 turns -0.0 into 0.0
