"""Skip an update whose gradient is far larger than the recent ones.

Every policy collapse measured on the ViZDoom runs opened with one update whose gradient norm
was 51-1,232x the run's median (docs/performance.md, "What opened each collapse"). Under
RMSprop a gradient far above the running RMS moves each coordinate it touches by up to
1/sqrt(1 - alpha) learning rates at once, whatever its norm, so a norm clip set for the usual
updates (A3C's 40) never acts and a tighter one barely helps. Skipping such an update, as
large-model training does for loss spikes, leaves the weights and the optimiser's state as
they were; the norm still joins the history, so a lasting change of scale is followed within
half a window.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

#: updates whose norms the median is taken over, and how many are needed before any skip
WINDOW, MIN_HISTORY = 100, 20


class SpikeGuard:
    """``skip(norm)``: whether an update of gradient norm ``norm`` is over ``ratio`` times the
    median of the last :data:`WINDOW` updates' norms (never before :data:`MIN_HISTORY`)."""

    def __init__(self, ratio: float, window: int = WINDOW, min_history: int = MIN_HISTORY) -> None:
        self.ratio, self.min_history = ratio, min_history
        self.history: deque[float] = deque(maxlen=window)

    def skip(self, norm: float) -> bool:
        over = (len(self.history) >= self.min_history and np.isfinite(norm)
                and norm > self.ratio * float(np.median(self.history)))
        if np.isfinite(norm):
            self.history.append(float(norm))
        return bool(over)

    def state_dict(self) -> dict[str, Any]:
        return {"history": list(self.history)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.history.clear()
        self.history.extend(float(x) for x in state["history"])
