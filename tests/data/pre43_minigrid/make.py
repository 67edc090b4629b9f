"""How tests/data/pre43_minigrid was made, with explab at commit fce1382 (before issue 43 moved
the suites into packages): ``PYTHONPATH=<fce1382's src> python make.py OUT ROOT`` writes the
half-way checkpoint, and policy_at_256.json holds the sha256 of each tensor of the unbroken
run's final policy (tests/envs/test_moved_modules.py)."""
import hashlib
import json
import shutil
import sys
from pathlib import Path

from explab.config import build_config
from explab.training import Trainer
from explab.training.trainer import CHECKPOINT

out = Path(sys.argv[1])
root = Path(sys.argv[2])
ov = ["env.id=minigrid:MiniGrid-SequentialRooms-v0", "minigrid.layout_seed=1", "env.num_envs=2",
      "env.max_episode_steps=30", "ppo.num_steps=32", "ppo.epochs=1", "ppo.num_minibatches=2",
      "model.hidden=[16]", "total_steps=256", "eval.every_steps=0", "checkpoint_every_steps=128",
      "progress=false", "tensorboard=false", f"run_root={root}", "keep_checkpoints=1"]
cfg = build_config(overrides=ov)
full = Trainer(cfg, run_dir=root / "full")
try:
    full.train()
    params = {k: v.detach().clone() for k, v in full.policy.state_dict().items()}
finally:
    full.close()
split = Trainer(cfg, run_dir=root / "split")
try:
    split.train(stop_at_step=128)
finally:
    split.close()
out.mkdir(parents=True, exist_ok=True)
shutil.copy(root / "split" / CHECKPOINT, out / "checkpoint.pt")
digest = {k: hashlib.sha256(v.detach().cpu().contiguous().numpy().tobytes()).hexdigest() for k, v in params.items()}
(out / "policy_at_256.json").write_text(json.dumps(digest, indent=1, sort_keys=True))
