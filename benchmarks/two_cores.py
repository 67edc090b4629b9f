"""Env-only steps/s of 4 MultiRoom-N6 envs in one process; run one alone, then two at once
(python two_cores.py 1 & python two_cores.py 2), to see what two cores give."""
import time, numpy as np, sys
from explab.config import EnvConfig
from explab.envs import make_vector_env
cfg = EnvConfig(id="minigrid:MiniGrid-MultiRoom-N6-v0", num_envs=4)
v = make_vector_env(cfg); v.reset(seed=int(sys.argv[1]))
acts = np.random.default_rng(0).integers(7, size=(3000, 4))
t0 = time.perf_counter()
for a in acts: v.step(a)
print(sys.argv[1], 3000*4/(time.perf_counter()-t0), "steps/s")
