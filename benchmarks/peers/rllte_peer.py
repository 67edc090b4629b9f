"""rllte's PPO + RND on explab's MiniGrid envs and networks, timed; run inside rllte's own venv.

``benchmarks/peers/peers.py`` creates that venv (rllte pins Gymnasium 1.0 and pulls torchvision, so
it cannot live beside explab's environment), installs rllte-core there with pip, constrained
to the torch explab runs on, and runs this script in it, one process per timed round. It
imports explab from the checkout's ``src/`` (not installed there: explab needs a newer
Gymnasium), only for what makes the comparison like for like:

- the envs: ``explab.envs.minigrid.make_minigrid`` (same wrappers, fixed layout seed), in a
  Gymnasium ``SyncVectorEnv`` with ``RecordEpisodeStatistics`` under rllte's own
  ``Gymnasium2Torch``, as rllte's ``make_minigrid_env`` builds them;
- the policy's encoder: explab's, set with ``agent.set(encoder=...)``; rllte's heads on an
  image-shaped observation are linear, as explab's;
- RND's target and predictor: explab's ``RNDNet`` for the observation, put in place of rllte's
  ``ObservationEncoder`` (whose Mnih CNN cannot take a 7x7 view), with a fresh Adam.

The rest is rllte as shipped: ``rllte.agent.PPO`` with its storage, its training loop
(``agent.train``), and ``rllte.xplore.reward.RND`` (one pass over the rollout per update, a
random ``update_proportion`` of each minibatch in the loss, the intrinsic reward added to the
extrinsic one). rllte's ``train`` closes the env when it ends; the env here ignores that until
the script is done, so that warm-up and timed calls share one env, and the model export at the
end of ``train`` is skipped.

rllte imports torchvision for one augmentation (``RandomColorJitter``) that PPO + RND never
uses; where the torchvision wheel does not load beside the CPU torch build, a stand-in module
takes its place so that the import succeeds.

Prints one JSON line: ``{"steps": ..., "seconds": ..., "steps_per_s": ...}``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _torchvision_stand_in() -> None:
    try:
        import torchvision  # noqa: F401
    except Exception:  # noqa: BLE001 - any failure to load the wheel
        for name in [m for m in sys.modules if m == "torchvision" or m.startswith("torchvision.")]:
            del sys.modules[name]
        tv = types.ModuleType("torchvision")
        transforms = types.ModuleType("torchvision.transforms")

        class ColorJitter:  # never constructed by PPO + RND
            def __init__(self, *args: object, **kwargs: object) -> None:
                raise RuntimeError("torchvision did not load; ColorJitter is unavailable")

        transforms.ColorJitter = ColorJitter  # type: ignore[attr-defined]
        tv.transforms = transforms  # type: ignore[attr-defined]
        sys.modules["torchvision"] = tv
        sys.modules["torchvision.transforms"] = transforms


def _layout_seed(text: str) -> int | None:
    return None if text.lower() in ("none", "null") else int(text)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="MiniGrid-MultiRoom-N6-v0")
    p.add_argument("--obs", default="symbolic", choices=("symbolic", "rgb"))
    p.add_argument("--encoder", default="auto")
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--layout-seed", type=_layout_seed, default=1,
                   help="explab's minigrid.layout_seed; none: a new layout every episode")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rollout", type=int, default=128)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--lr", type=float, default=2.5e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--rnd-hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--rnd-embed", type=int, default=128)
    p.add_argument("--rnd-lr", type=float, default=1e-4)
    p.add_argument("--update-proportion", type=float, default=0.25)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--updates", type=int, default=10, help="timed updates")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    sys.path.insert(0, str(ROOT / "src"))
    _torchvision_stand_in()

    import gymnasium as gym
    import torch
    from rllte.agent import PPO
    from rllte.common.prototype import BaseEncoder
    from rllte.env.utils import Gymnasium2Torch
    from rllte.xplore.reward import RND

    from explab.envs.minigrid import make_minigrid
    from explab.intrinsic.rnd import RNDNet
    from explab.nets.encoders import build_encoder

    torch.set_num_threads(args.threads)
    pixels = args.obs == "rgb"

    def thunk() -> gym.Env:
        env = make_minigrid(args.env, obs=args.obs, layout_seed=args.layout_seed)
        return gym.wrappers.RecordEpisodeStatistics(env)

    class VectorAsEnv(gym.Env):
        """The vector env as the ``gym.Env`` that rllte's ``Gymnasium2Torch`` wraps (written for
        Gymnasium 0.29, where a VectorEnv was one), with ``close`` deferred: rllte's ``train``
        closes its env when it ends."""

        def __init__(self, venv: gym.vector.VectorEnv) -> None:
            self.venv = venv
            self.num_envs = venv.num_envs
            self.observation_space, self.action_space = venv.observation_space, venv.action_space
            self.single_observation_space = venv.single_observation_space
            self.single_action_space = venv.single_action_space

        def reset(self, **kwargs):
            return self.venv.reset(**kwargs)

        def step(self, actions):
            return self.venv.step(actions)

        def close(self) -> None:
            pass

    venv = gym.vector.SyncVectorEnv([thunk for _ in range(args.num_envs)])
    env = Gymnasium2Torch(VectorAsEnv(venv), device="cpu")
    shape = tuple(venv.single_observation_space.shape)

    class ExplabEncoder(BaseEncoder):
        def __init__(self) -> None:
            net = build_encoder(args.encoder, shape, list(args.hidden), pixels)
            super().__init__(venv.single_observation_space, feature_dim=net.out_dim)
            self.net = net

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.net(obs)

    batch = args.num_envs * args.rollout
    encoder = ExplabEncoder()
    # rllte's constructors build their default networks (a Mnih CNN) before ``set`` can replace
    # them, and those cannot take a 7x7 view: build explab's in their place instead.
    import rllte.agent.legacy.ppo as rllte_ppo
    import rllte.xplore.reward.rnd as rllte_rnd

    rllte_ppo.MnihCnnEncoder = lambda observation_space, feature_dim: encoder
    rllte_rnd.ObservationEncoder = lambda **kwargs: torch.nn.Linear(1, 1)  # replaced below
    work = tempfile.mkdtemp(prefix="rllte-peer-")
    os.chdir(work)  # rllte writes its logs and model under the working directory
    agent = PPO(
        env=env, device="cpu", seed=args.seed, num_steps=args.rollout, feature_dim=encoder.feature_dim,
        batch_size=batch // args.minibatches, lr=args.lr, eps=1e-5, clip_range=args.clip,
        clip_range_vf=args.clip, n_epochs=args.epochs, vf_coef=args.vf_coef, ent_coef=args.ent_coef,
        max_grad_norm=args.max_grad_norm, discount=args.gamma,
    )
    agent.storage.gae_lambda = args.gae_lambda
    rnd = RND(env, device="cpu", latent_dim=args.rnd_embed, lr=args.rnd_lr,
              batch_size=batch // args.minibatches, update_proportion=args.update_proportion)
    rnd.predictor = RNDNet(shape, list(args.rnd_hidden), args.rnd_embed, predictor=True, pixels=pixels)
    rnd.target = RNDNet(shape, list(args.rnd_hidden), args.rnd_embed, predictor=False, pixels=pixels)
    for p in rnd.target.parameters():
        p.requires_grad = False
    rnd.opt = torch.optim.Adam(rnd.predictor.parameters(), lr=args.rnd_lr)
    agent.set(encoder=encoder, reward=rnd)
    agent.save = lambda: None  # train() ends with a model export, which is not training

    big = 10**9
    try:
        agent.train(num_train_steps=batch, log_interval=big, eval_interval=big, save_interval=big)  # warm-up
        t0 = time.perf_counter()
        agent.train(num_train_steps=args.updates * batch, log_interval=big, eval_interval=big, save_interval=big)
        dt = time.perf_counter() - t0
    finally:
        venv.close()
    steps = args.updates * batch
    print(json.dumps({"steps": steps, "seconds": dt, "steps_per_s": steps / dt}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
