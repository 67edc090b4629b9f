"""Archived one-off (issue 43): this VM's two cores give 1.57x on pure Python (5,792 + 5,135
steps/s against 6,971 alone); cited in docs/performance.md and src/explab/envs/workers.py.

What two cores give this machine's Python: env-only steps/s of 4 MultiRoom-N6 envs in one
process; run it alone, then two at once::

    python benchmarks/archive/two_cores.py 0
    python benchmarks/archive/two_cores.py 1 & python benchmarks/archive/two_cores.py 2; wait
"""

from __future__ import annotations

import sys
import time

import numpy as np

from explab.config import Config
from explab.envs import make_vector_env

if __name__ == "__main__":
    seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
    # layout_seed 1, as docs/performance.md's numbers were measured (then the default).
    envs = make_vector_env(Config.for_env(id="minigrid:MiniGrid-MultiRoom-N6-v0", num_envs=4, layout_seed=1))
    envs.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(7, size=(3000, 4))
    t0 = time.perf_counter()
    for a in actions:
        envs.step(a)
    print(seed, f"{actions.size / (time.perf_counter() - t0):,.0f} steps/s")
