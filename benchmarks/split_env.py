"""Env-only steps/s of MultiRoom-N6 (8 envs): SyncVectorEnv against SplitVectorEnv (one worker)."""
import time, numpy as np
from explab.config import EnvConfig
from explab.envs import make_vector_env
for mode in ["sync", "split"]:
    cfg = EnvConfig(id="minigrid:MiniGrid-MultiRoom-N6-v0", num_envs=8, vectorization=mode)
    v = make_vector_env(cfg); v.reset(seed=0)
    acts = np.random.default_rng(0).integers(7, size=(3000, 8))
    t0 = time.perf_counter()
    for a in acts: v.step(a)
    print(mode, 3000*8/(time.perf_counter()-t0), "steps/s")
    v.close()
