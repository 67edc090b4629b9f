"""Training throughput of explab against its peers, and against the limit the hardware sets.

    python benchmarks/peers/peers.py [--install] [--env ID] [--steps N] [--pixel-steps N]
                               [--num-envs 8] [--rollout 128] [--epochs 4] [--minibatches 4]
                               [--threads 1] [--fast-threads N] [--rounds 4]
                               [--modes same fast] [--cases OBS:ENCODER|CASE ...] [--json PATH]
                               [--classic-steps N] [--classic-set KEY=VALUE ...]
                               [--lean-reference]

``--install`` first installs the peers (the ``bench`` extra of pyproject.toml, i.e.
Stable-Baselines3) into the running interpreter's environment with pip, constrained to the
torch that is installed, so pip fails rather than replace torch; explab itself is never
reinstalled. Without Stable-Baselines3 its rows are skipped.

On one task (``MiniGrid-MultiRoom-N6-v0`` by default), the same number of envs, rollout
length, epochs, minibatches and network, for each case of ``--cases`` (the observation and
explab's encoder: ``symbolic:mlp``, the 7x7x3 view through explab's two-layer MLP;
``symbolic:grid_cnn``, the same view through the small ``GridCNN``; ``rgb:pixel_cnn``,
56x56x3 pixels through ``PixelCNN``: the three kinds of SB3 policy of issue 3's table) and each
mode of ``--modes``:

- ``same``: every trainer steps Gymnasium MiniGrid (every episode reset with layout seed 1,
  pixels from minigrid's renderer unless ``--render atlas``) on ``--threads`` torch threads.
  Only the training loops differ.
- ``fast``: explab on its fastest path for that task (``minigrid.backend=envpool``, pixels from the
  atlas, ``--fast-threads`` torch threads, by default one per usable core) against each peer
  as its authors ship it, on torch's default threads: SB3 on a ``DummyVecEnv`` of Gymnasium
  MiniGrid (SB3 has no envpool support), the CleanRL-style reference on envpool (CleanRL's
  script is ``ppo_rnd_envpool.py``), through explab's envpool vector env with its auto-reset
  step masked. envpool draws a new layout every episode, so the envs are the same task, not
  the same layouts.

it measures training steps/s of

1. **explab PPO** (``explab.training.Trainer``, whole updates: ``collect`` + ``learn``, as
   ``benchmarks/speed/throughput.py`` times them) vs **Stable-Baselines3 PPO** (``DummyVecEnv`` over
   explab's own ``make_minigrid`` envs, ``features_extractor_class`` wrapping the very same
   explab encoder, ``net_arch=[]`` so actor and critic heads are linear, ``normalize_images=
   False`` because explab's encoders scale their input themselves, value clipping on as in
   explab; timed ``model.learn`` calls);
2. **explab PPO + RND** vs a **CleanRL-style PPO + RND** (``benchmarks/peers/cleanrl_rnd.py``: CleanRL's
   ``ppo_rnd_envpool.py`` logic on a Gymnasium ``SyncVectorEnv`` of the same envs (envpool in the
   ``fast`` mode), with explab's
   encoder and explab's RND target/predictor architecture). rllte is not a peer here: it pins
   an older Gymnasium and brings its own torch stack, so it cannot live beside explab's pinned
   torch, and a separate venv would mean another multi-GB torch download.
   ``--lean-reference`` removes two of CleanRL's avoidable costs (its second forward pass per
   step and the per-step bonus computed with autograd on), to tell them from the rest.

Each pair is built and warmed up (RND's random-step normaliser warm-up, then one untimed
update, or one SB3 ``learn`` call of one update), then timed over the same number of updates,
in ``--rounds`` alternating chunks (A then B, then B then A, ...) so that background load on a
shared machine hits both alike; each trainer runs on its own thread count (see the modes).

**The limit.** Training cannot be faster than the environments plus the network arithmetic,
so it also measures

- *env cost per step*: random actions through ``explab.envs.make_vector_env`` (the backend
  explab trains on in that mode), ``num_envs`` steps per vector step;
- *network cost per sample*, with explab's own modules on random tensors of the right shapes:
  the rollout forward (``ActorCritic.act`` at batch ``num_envs``, plus the bootstrap value
  once per update), ``epochs`` x (forward + PPO loss + backward + grad clip + Adam step at the
  minibatch size), and for PPO + RND the bonus model's share as explab's ``RND`` does it
  (``RND.compute``: normalise + target + predictor forward on the whole batch; ``RND.update``:
  the normaliser update, then its own epochs x minibatches of forward + backward + Adam step,
  timed as they are, on a filled ``RolloutBuffer``'s transitions -- explab runs only the kept
  ``update_proportion`` of each minibatch, where CleanRL runs the whole minibatch and masks
  the loss);

These run in chunks before each timed round, so they see the same background load as the
trainers. It reports the bound ``1 / (env cost per step + network cost per sample)`` steps/s
and each trainer's steps/s as a fraction of it (a peer's too, against explab's bound, where it
steps the same envs: same envs and networks, though the peers step their own vector envs). What is left between the two is per-step Python,
tensor bookkeeping, GAE and the normalisers.

**Classic control** (``benchmarks/peers/classic_peers.py``, ``--cases mountaincar:gauss cartpole:dqn``):
explab's Gaussian PPO on ``MountainCarContinuous-v0`` against SB3's ``PPO``, and explab's DQN on
``CartPole-v1`` against SB3's ``DQN``, each with the settings of explab's preset for the task
(pinned there) and the same network on both sides, on the same Gymnasium envs, in the same modes
(threads as above), over ``--classic-steps`` env steps per trainer (default: ``--steps``), timed
and alternated as above. Each trainer's time is split into env stepping, the rest of collection
and learning, from the timed runs themselves (no bound is computed for them).

Prints Markdown tables. Timings on a shared machine are noisy: compare ratios from one run, on
an otherwise idle machine for numbers to quote.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

# The peers, should pyproject.toml have no ``bench`` extra (yet).
FALLBACK_PEERS = ["stable-baselines3>=2.3"]
OBS_MODES = ("symbolic", "rgb")
ENCODERS = ("mlp", "grid_cnn", "pixel_cnn")
# SB3's three kinds of policy network in issue 3's table: an MLP and a small CNN on the
# symbolic view, a CNN on 56x56 pixels.
CASES = ("symbolic:mlp", "symbolic:grid_cnn", "rgb:pixel_cnn")
# same: every trainer on the same Gymnasium envs and --threads (the loops compared);
# fast: explab on its fastest path against each peer as its authors ship it.
MODES = ("same", "fast")


# --------------------------------------------------------------------------------- installing
def _version(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def bench_requirements() -> list[str]:
    """The ``bench`` extra of pyproject.toml, or the built-in list of peers."""
    import tomllib

    try:
        data = tomllib.loads((ROOT / "pyproject.toml").read_text())
        reqs = data["project"]["optional-dependencies"]["bench"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return list(FALLBACK_PEERS)
    return list(reqs) or list(FALLBACK_PEERS)


def install_peers() -> None:
    """pip-install the peers next to explab, pinning torch to the installed build: if a peer
    needed another torch, pip fails instead of downloading one."""
    torch_before = _version("torch")
    if torch_before is None:
        raise SystemExit("torch is not installed in this environment; install explab first")
    reqs = bench_requirements()
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        f.write(f"torch=={torch_before}\n")
        constraints = f.name
    cmd = [sys.executable, "-m", "pip", "install", "--constraint", constraints, *reqs]
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    try:
        rc = subprocess.call(cmd)
    finally:
        os.unlink(constraints)
    if rc != 0:
        raise SystemExit(f"pip failed (exit {rc}) installing {reqs} beside torch {torch_before}")
    torch_after = _version("torch")
    if torch_after != torch_before:  # pragma: no cover - the constraint forbids it
        raise SystemExit(f"torch changed from {torch_before} to {torch_after}")


# rllte pins Gymnasium 1.0 and matplotlib 3.6 (built against numpy 1) and pulls torchvision, so
# it gets a venv of its own, with the torch explab runs on.
RLLTE_VENV = ROOT / ".bench" / "rllte-venv"
RLLTE_REQUIREMENTS = ["rllte-core==1.0.1", "minigrid>=3.0"]


def rllte_python(venv: Path = RLLTE_VENV) -> Path:
    return venv / "bin" / "python"


def install_rllte(venv: Path = RLLTE_VENV) -> None:
    """Create rllte's venv and pip-install rllte there, torch pinned to the build installed
    here (and numpy below 2, which rllte's matplotlib pin needs)."""
    import venv as venv_mod

    torch_version = _version("torch")
    if torch_version is None:
        raise SystemExit("torch is not installed in this environment; install explab first")
    if not rllte_python(venv).exists():
        print(f"+ creating {venv}", file=sys.stderr, flush=True)
        venv_mod.EnvBuilder(with_pip=True, clear=True).create(venv)
    constraints = venv / "constraints.txt"
    constraints.write_text(f"torch=={torch_version}\nnumpy<2\n")
    cmd = [str(rllte_python(venv)), "-m", "pip", "install", "--quiet", "--constraint", str(constraints),
           f"torch=={torch_version}", *RLLTE_REQUIREMENTS]
    print("+", " ".join(cmd), file=sys.stderr, flush=True)
    rc = subprocess.call(cmd)
    if rc != 0:
        raise SystemExit(f"pip failed (exit {rc}) installing {RLLTE_REQUIREMENTS} into {venv}")


def rllte_version(venv: Path = RLLTE_VENV) -> str | None:
    out = subprocess.run([str(rllte_python(venv)), "-c",
                          "import importlib.metadata as m; print(m.version('rllte-core'))"],
                         check=False, capture_output=True, text=True)
    return out.stdout.strip() or None


def rllte_available(venv: Path = RLLTE_VENV) -> bool:
    py = rllte_python(venv)
    return py.exists() and subprocess.call([str(py), "-c", "import rllte.xplore.reward"],
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) == 0


# --install adds only the peers (imported lazily below), never explab, torch or numpy.
import numpy as np
import torch

# torch's own default (one thread per core), before anything sets it: the peers' threads
# in the "fast" mode, where each one runs as its users would run it.
DEFAULT_THREADS = torch.get_num_threads()

from classic_peers import CASES as CLASSIC
from classic_peers import (
    CLASSIC_CASES,
    ClassicExplabContender,
    SB3DDPGContender,
    SB3DQNContender,
    SB3GaussianPPOContender,
    classic_overrides,
    sb3_ppo_settings,
    settings,
)

from explab.agents import ActorCritic
from explab.config import Config, build_config
from explab.core.rollout import RolloutBuffer
from explab.envs import is_pixel_obs, make_vector_env, split_env_id, usable_cores
from explab.envs.minigrid import env_factory
from explab.errors import ConfigError
from explab.intrinsic import make_intrinsic
from explab.training import Trainer

# The MiniGrid cases, then classic control against SB3 (benchmarks/peers/classic_peers.py).
ALL_CASES = CASES + CLASSIC_CASES


# ----------------------------------------------------------------------------------- config
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--install", action="store_true",
                   help="pip-install the peers (pyproject's bench extra) first, keeping torch")
    p.add_argument("--env", default="MiniGrid-MultiRoom-N6-v0", help="MiniGrid id (suite prefix optional)")
    p.add_argument("--steps", type=int, default=40_960,
                   help="timed environment steps per trainer with symbolic observations")
    p.add_argument("--pixel-steps", type=int, default=None,
                   help="timed environment steps per trainer with pixels (default: 0.3 x --steps)")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--rollout", type=int, default=128, help="steps per environment per update")
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--threads", type=int, default=1,
                   help="torch.set_num_threads for every trainer in the 'same' mode")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                   help="same: one env implementation and thread count for all; fast: explab's "
                        "fastest path (envpool, atlas, --fast-threads) against each peer as shipped")
    p.add_argument("--fast-threads", type=int, default=None,
                   help="explab's torch threads in the 'fast' mode (default: the usable cores)")
    p.add_argument("--rounds", type=int, default=4,
                   help="alternating timed chunks per pair (A B, B A, ...)")
    p.add_argument("--cases", nargs="+", default=list(ALL_CASES), metavar="OBS:ENCODER|CASE",
                   help="MiniGrid's observation mode and explab encoder, e.g. symbolic:mlp, or a "
                        f"classic-control case ({', '.join(CLASSIC_CASES)}) (default: {' '.join(ALL_CASES)})")
    p.add_argument("--classic-steps", type=int, default=None,
                   help="timed environment steps per trainer in the classic-control cases "
                        "(default: --steps)")
    p.add_argument("--classic-set", nargs="+", default=[], metavar="KEY=VALUE",
                   help="explab config overrides for the classic-control cases after their own "
                        "(e.g. ppo.num_steps=64); SB3 is configured from the result, so both sides "
                        "keep the same settings")
    p.add_argument("--render", choices=("minigrid", "atlas"), default="minigrid",
                   help="explab's minigrid.render for rgb (its limit too). The peers always use "
                        "minigrid's renderer, so only the default compares the same envs")
    p.add_argument("--rllte-venv", type=Path, default=RLLTE_VENV,
                   help="rllte's own venv (created by --install)")
    p.add_argument("--lean-reference", action="store_true",
                   help="CleanRL-style reference without CleanRL's second forward pass per step "
                        "and with its per-step bonus under no_grad")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None, help="also write the results here as JSON")
    args = p.parse_args(argv)
    if args.pixel_steps is None:
        args.pixel_steps = max(1, round(0.3 * args.steps))
    if args.classic_steps is None:
        args.classic_steps = args.steps
    if args.fast_threads is None:
        args.fast_threads = usable_cores()
    for name in ("steps", "pixel_steps", "classic_steps", "num_envs", "rollout", "epochs", "minibatches", "threads",
                 "fast_threads", "rounds"):
        if getattr(args, name) <= 0:
            p.error(f"--{name.replace('_', '-')} must be positive")
    if (args.num_envs * args.rollout) % args.minibatches:
        p.error("--minibatches must divide --num-envs * --rollout")
    args.cases = [_parse_case(p, c) for c in args.cases]
    _, args.env_name = split_env_id(args.env if ":" in args.env else f"minigrid:{args.env}")
    return args


def _parse_case(p: argparse.ArgumentParser, case: str) -> tuple[str, str]:
    obs, _, encoder = case.partition(":")
    if case in CLASSIC_CASES:
        return obs, encoder
    if obs not in OBS_MODES or encoder not in ENCODERS:
        p.error(f"--cases: {case!r} is not OBS:ENCODER with OBS in {OBS_MODES} and ENCODER in {ENCODERS}, "
                f"nor one of {', '.join(CLASSIC_CASES)}")
    if obs == "symbolic" and encoder == "pixel_cnn":
        p.error("--cases: pixel_cnn needs pixels; use rgb:pixel_cnn")
    return obs, encoder


def explab_overrides(
    args: argparse.Namespace, obs: str, method: str, encoder: str = "auto", mode: str = "same",
    extra: Sequence[str] = (),
) -> list[str]:
    fast = mode == "fast"
    out = [
        f"model.encoder={encoder}",
        f"env.id=minigrid:{args.env_name}",
        f"minigrid.obs={obs}",
        f"env.num_envs={args.num_envs}",
        "minigrid.layout_seed=1",
        "env.vectorization=sync",
        f"ppo.num_steps={args.rollout}",
        f"ppo.epochs={args.epochs}",
        f"ppo.num_minibatches={args.minibatches}",
        f"torch_threads={args.fast_threads if fast else args.threads}",
        f"seed={args.seed}",
        f"intrinsic.method={method}",
        "progress=false",
        "tensorboard=false",
        "eval.every_steps=0",
        "checkpoint_every_steps=0",
        # Never reached, so no final evaluation; the learning rate stays at ~its initial value.
        "total_steps=1e12",
        # The peers step Gymnasium MiniGrid through its own renderer: keep explab on the same
        # backend and (unless --render says otherwise) the same renderer, whatever its defaults.
        f"minigrid.backend={'envpool' if fast else 'gymnasium'}",
        f"minigrid.render={'atlas' if fast else args.render}",
    ]
    if method == "rnd":
        out += [
            # What the pairs were measured with, and what the CleanRL-style reference and
            # rllte are handed (explab's defaults until the intrinsic section was split out;
            # unset, ext_coef is now 2, the warm-up 50 rollouts and update_proportion
            # min(1, 32 / num_envs)).
            "intrinsic.int_coef=1.0",
            "intrinsic.ext_coef=1.0",
            "intrinsic.warmup_steps=64",
            "intrinsic.rnd.update_proportion=0.25",
            f"intrinsic.rnd.epochs={args.epochs}",
            f"intrinsic.rnd.num_minibatches={args.minibatches}",
        ]
    return out + list(extra)


def make_cfg(
    args: argparse.Namespace, obs: str, method: str, encoder: str = "auto", mode: str = "same",
    extra: Sequence[str] = (),
) -> Config:
    return build_config(overrides=explab_overrides(args, obs, method, encoder, mode, extra))


# ------------------------------------------------------------------------------ contenders
class Contender:
    """A trainer that can be warmed up and then run for whole updates."""

    label: str
    steps_per_update: int
    threads: int  # torch intra-op threads while it runs
    env_desc: str  # which environments it steps

    def prepare(self) -> None: ...

    def run(self, n_updates: int) -> tuple[int, float]:
        """Run ``n_updates`` updates; returns (env steps, seconds)."""
        raise NotImplementedError

    def close(self) -> None: ...


class ExplabContender(Contender):
    def __init__(self, cfg: Config, label: str) -> None:
        self.label = label
        self._tmp = tempfile.TemporaryDirectory(prefix="explab-peers-")
        self.trainer = Trainer(cfg, run_dir=Path(self._tmp.name) / "run")
        self.steps_per_update = self.trainer.steps_per_update
        self.encoder = type(self.trainer.policy.encoder).__name__
        self.threads = cfg.torch_threads
        self.env_desc = _env_desc(cfg.minigrid.backend, cfg)

    def _update(self) -> None:
        # The body of Trainer.train minus logging, evaluation and checkpoints, as
        # benchmarks/speed/throughput.py times it.
        tr = self.trainer
        st = tr.state
        state0 = None if st is None else (st[0].clone(), st[1].clone())
        tr.collect()
        tr.learn(state0)
        tr.update_idx += 1

    def prepare(self) -> None:
        tr = self.trainer
        if tr.intrinsic is not None and tr.intrinsic.needs_warmup and not tr.warmed_up:
            tr.warmup()
        self._update()

    def run(self, n_updates: int) -> tuple[int, float]:
        before = self.trainer.global_step
        t0 = time.perf_counter()
        for _ in range(n_updates):
            self._update()
        return self.trainer.global_step - before, time.perf_counter() - t0

    def close(self) -> None:
        try:
            self.trainer.close()
        finally:
            self._tmp.cleanup()


def sb3_available() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def _sb3_extractor_class() -> type:
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    from explab.nets.encoders import build_encoder

    class ExplabEncoder(BaseFeaturesExtractor):
        """explab's encoder (GridCNN / PixelCNN, chosen as ActorCritic chooses it) as SB3's
        features extractor. SB3 hands image-like spaces over channels-first (its
        VecTransposeImage); the permute back to H x W x C is a view that the encoder's own
        permute undoes, so the convolutions see the same contiguous tensor as in explab."""

        def __init__(
            self, observation_space, hwc_shape: tuple[int, ...], hidden: list[int], pixels: bool, name: str
        ) -> None:
            encoder = build_encoder(name, tuple(hwc_shape), list(hidden), pixels)
            super().__init__(observation_space, features_dim=encoder.out_dim)
            self.encoder = encoder
            self.channels_first = tuple(observation_space.shape) != tuple(hwc_shape)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            if self.channels_first:
                obs = obs.permute(0, 2, 3, 1)
            return self.encoder(obs)

    return ExplabEncoder


def _env_desc(backend: str, cfg: Config, render: str | None = None) -> str:
    """Which envs a trainer steps: ``backend``, and for pixels ``render`` (default: the
    config's ``minigrid.render``)."""
    if backend == "envpool":
        return "envpool" + (" + atlas" if is_pixel_obs(cfg) else "")
    return "Gymnasium" + (f" ({render or cfg.minigrid.render} pixels)" if is_pixel_obs(cfg) else "")


class SB3Contender(Contender):
    """SB3 as its users run it: a DummyVecEnv of Gymnasium MiniGrid envs (SB3 has no envpool
    support), whatever explab's backend, pixels from minigrid's renderer."""

    def __init__(self, cfg: Config, args: argparse.Namespace, threads: int) -> None:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv

        self.label = "Stable-Baselines3 PPO"
        ppo = cfg.ppo
        # explab's make_minigrid envs (Gymnasium, minigrid's renderer), whatever the backend.
        fns = [env_factory(cfg) for _ in range(cfg.env.num_envs)]
        venv = DummyVecEnv(fns)
        hwc = tuple(venv.observation_space.shape)
        self.model = PPO(
            "CnnPolicy" if len(hwc) == 3 else "MlpPolicy",
            venv,
            **sb3_ppo_settings(ppo, cfg.env.num_envs),
            policy_kwargs={
                "features_extractor_class": _sb3_extractor_class(),
                "features_extractor_kwargs": {
                    "hwc_shape": hwc, "hidden": cfg.model.hidden, "pixels": is_pixel_obs(cfg),
                    "name": cfg.model.encoder,
                },
                "net_arch": [],
                "normalize_images": False,
            },
            device="cpu",
            seed=cfg.seed,
            verbose=0,
        )
        self.steps_per_update = cfg.env.num_envs * ppo.num_steps
        self.encoder = type(self.model.policy.features_extractor.encoder).__name__
        self.threads = threads
        self.env_desc = _env_desc("gymnasium", cfg, render="minigrid")

    def prepare(self) -> None:
        self.model.learn(total_timesteps=self.steps_per_update)

    def run(self, n_updates: int) -> tuple[int, float]:
        before = self.model.num_timesteps
        t0 = time.perf_counter()
        self.model.learn(total_timesteps=n_updates * self.steps_per_update, reset_num_timesteps=False)
        return self.model.num_timesteps - before, time.perf_counter() - t0

    def close(self) -> None:
        self.model.get_env().close()


class CleanRLContender(Contender):
    """In the "fast" mode on envpool, the envs CleanRL's ppo_rnd_envpool.py is written for."""

    def __init__(self, cfg: Config, args: argparse.Namespace, threads: int, backend: str) -> None:
        from cleanrl_rnd import Args, CleanRLPPORND

        ppo, ic, rnd, mg = cfg.ppo, cfg.intrinsic, cfg.intrinsic.rnd, cfg.minigrid
        ref = Args(
            env_id=args.env_name,
            obs=mg.obs,
            layout_seed=mg.layout_seed,
            seed=cfg.seed,
            num_envs=cfg.env.num_envs,
            num_steps=ppo.num_steps,
            learning_rate=ppo.lr,
            anneal_lr=ppo.anneal_lr,
            gamma=ppo.gamma,
            gae_lambda=ppo.gae_lambda,
            num_minibatches=ppo.num_minibatches,
            update_epochs=ppo.epochs,
            norm_adv=ppo.norm_adv,
            clip_coef=ppo.clip_coef,
            clip_vloss=ppo.clip_vloss,
            ent_coef=ppo.ent_coef,
            vf_coef=ppo.vf_coef,
            max_grad_norm=ppo.max_grad_norm,
            update_proportion=rnd.update_proportion,
            int_coef=ic.int_coef,
            ext_coef=ic.ext_coef,
            int_gamma=ic.gamma,
            rnd_hidden=tuple(rnd.hidden),
            rnd_embed=rnd.embed_dim,
            obs_norm_init_steps=ic.warmup_steps,
            hidden=tuple(cfg.model.hidden),
            encoder=cfg.model.encoder,
            lean=args.lean_reference,
            backend=backend,
        )
        self.threads = threads
        self.env_desc = _env_desc(backend, cfg, render="atlas" if backend == "envpool" else "minigrid")
        self.label = "CleanRL-style PPO + RND" + (" (lean)" if ref.lean else "")
        self.ref = CleanRLPPORND(ref)
        self.steps_per_update = ref.batch_size
        self.encoder = type(self.ref.agent.network).__name__

    def prepare(self) -> None:
        self.ref.obs_norm_init()
        self.ref.update()

    def run(self, n_updates: int) -> tuple[int, float]:
        before = self.ref.global_step
        t0 = time.perf_counter()
        for _ in range(n_updates):
            self.ref.update()
        return self.ref.global_step - before, time.perf_counter() - t0

    def close(self) -> None:
        self.ref.close()


class RLLTEContender(Contender):
    """rllte's PPO + RND (benchmarks/peers/rllte_peer.py) in its own venv, one process per timed chunk:
    each builds, warms up one update untimed and times its updates itself."""

    def __init__(self, cfg: Config, args: argparse.Namespace, threads: int) -> None:
        ppo, rnd, env, mg = cfg.ppo, cfg.intrinsic.rnd, cfg.env, cfg.minigrid
        self.label = "rllte PPO + RND"
        self.threads = threads
        self.env_desc = _env_desc("gymnasium", cfg, render="minigrid")
        self.steps_per_update = env.num_envs * ppo.num_steps
        self.encoder = cfg.model.encoder
        self.python = rllte_python(args.rllte_venv)
        self.cmd = [
            str(self.python), str(HERE / "rllte_peer.py"), "--env", args.env_name, "--obs", mg.obs,
            "--encoder", cfg.model.encoder, "--hidden", *map(str, cfg.model.hidden),
            "--layout-seed", str(mg.layout_seed), "--seed", str(cfg.seed), "--num-envs", str(env.num_envs),
            "--rollout", str(ppo.num_steps), "--epochs", str(ppo.epochs), "--minibatches", str(ppo.num_minibatches),
            "--lr", str(ppo.lr), "--gamma", str(ppo.gamma), "--gae-lambda", str(ppo.gae_lambda),
            "--clip", str(ppo.clip_coef), "--ent-coef", str(ppo.ent_coef), "--vf-coef", str(ppo.vf_coef),
            "--max-grad-norm", str(ppo.max_grad_norm), "--rnd-hidden", *map(str, rnd.hidden),
            "--rnd-embed", str(rnd.embed_dim), "--rnd-lr", str(rnd.lr),
            "--update-proportion", str(rnd.update_proportion), "--threads", str(threads),
        ]

    def run(self, n_updates: int) -> tuple[int, float]:
        out = subprocess.run([*self.cmd, "--updates", str(n_updates)], check=False, capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"rllte_peer.py failed (exit {out.returncode}):\n{out.stderr[-3000:]}")
        res = json.loads(out.stdout.strip().splitlines()[-1])
        return int(res["steps"]), float(res["seconds"])


def race(
    a: Contender,
    b: Contender | None,
    steps: int,
    rounds: int,
    between: Callable[[int], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Time ``a`` and ``b`` over the same number of updates, in ``rounds`` alternating chunks
    (a b, b a, ...); ``between(i)`` runs before round ``i`` (the limit's measurements, so that
    they see the same background load as the trainers)."""
    contenders = [c for c in (a, b) if c is not None]
    assert len({c.steps_per_update for c in contenders}) == 1
    n_updates = max(rounds, math.ceil(steps / a.steps_per_update))
    chunks = [n_updates // rounds + (i < n_updates % rounds) for i in range(rounds)]
    totals = {c.label: {"steps": 0, "seconds": 0.0, "updates": 0, "rounds_steps_per_s": []} for c in contenders}
    for i, chunk in enumerate(chunks):
        if between is not None:
            between(i)
        for c in contenders if i % 2 == 0 else contenders[::-1]:
            torch.set_num_threads(c.threads)
            n, dt = c.run(chunk)
            t = totals[c.label]
            t["steps"] += n
            t["seconds"] += dt
            t["updates"] += chunk
            t["rounds_steps_per_s"].append(n / dt)
    for c in contenders:
        t = totals[c.label]
        t["steps_per_s"] = t["steps"] / t["seconds"]
        t["median_steps_per_s"] = float(np.median(t["rounds_steps_per_s"]))
        t["encoder"] = getattr(c, "encoder", None)
        t["threads"] = c.threads
        t["envs"] = c.env_desc
    return totals


# ----------------------------------------------------------------------------------- limit
class EnvBench:
    """Random actions through explab's vector env (the backend explab trains on), ``num_envs``
    steps per vector step, as benchmarks/speed/throughput.py measures env-only; ``measure`` adds
    chunks, so it can run between the trainers' rounds."""

    def __init__(self, cfg: Config) -> None:
        self.num_envs = cfg.env.num_envs
        self.envs = make_vector_env(cfg)
        self.envs.reset(seed=cfg.seed)
        self.n_act = int(self.envs.single_action_space.n)
        self.rng = np.random.default_rng(cfg.seed)
        for a in self.rng.integers(self.n_act, size=(16, self.num_envs)):  # warm-up
            self.envs.step(a)
        self.steps, self.seconds = 0, 0.0

    def measure(self, steps: int) -> None:
        vec_steps = math.ceil(steps / self.num_envs)
        actions = self.rng.integers(self.n_act, size=(vec_steps, self.num_envs))
        t0 = time.perf_counter()
        for a in actions:
            self.envs.step(a)
        self.seconds += time.perf_counter() - t0
        self.steps += vec_steps * self.num_envs

    def result(self) -> dict[str, Any]:
        return {"steps": self.steps, "seconds": self.seconds, "steps_per_s": self.steps / self.seconds,
                "us_per_step": 1e6 * self.seconds / self.steps}

    def close(self) -> None:
        self.envs.close()


def _per_call(fn: Callable[[], Any], batch_s: float, repeats: int) -> list[float]:
    """Seconds per call of ``fn``, one sample per batch of calls lasting >= ``batch_s``."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < batch_s:
        fn()
        n += 1
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        samples.append((time.perf_counter() - t0) / n)
    return samples


class NetBench:
    """The network arithmetic of one explab update, per sample (environment step), with
    explab's modules on random tensors of the right shapes: ``ActorCritic.act`` at batch
    ``num_envs`` (T times per update) and ``values`` once, then epochs x minibatches of
    ``ActorCritic.evaluate`` + PPO loss + backward + grad clip + Adam step, and with RND the
    bonus model's ``compute`` and ``update`` on a filled ``RolloutBuffer``'s transitions."""

    def __init__(self, cfg: Config, with_rnd: bool) -> None:
        from explab.envs.minigrid import make_minigrid

        torch.manual_seed(cfg.seed)
        _, name = split_env_id(cfg.env.id)
        mg = cfg.minigrid
        env = make_minigrid(name, obs=mg.obs, layout_seed=mg.layout_seed, tile_size=mg.tile_size)
        obs_space, act_space = env.observation_space, env.action_space
        env.close()
        pixels = is_pixel_obs(cfg)
        self.N, self.T = N, T = cfg.env.num_envs, cfg.ppo.num_steps
        self.B, self.E, self.K = B, _, K = N * T, cfg.ppo.epochs, cfg.ppo.num_minibatches
        self.M = M = B // K
        n_act = int(act_space.n)
        high = 256 if pixels else 11  # symbolic cells hold small ids (objects 0..10)

        def rand_obs(*shape: int) -> torch.Tensor:
            return torch.randint(0, high, (*shape, *obs_space.shape), dtype=torch.uint8)

        policy = ActorCritic(obs_space, act_space, cfg.model, pixels)
        optim = torch.optim.Adam(policy.parameters(), lr=cfg.ppo.lr, eps=1e-5)
        obs_n, starts_n = rand_obs(N), torch.zeros(N)

        def act() -> None:
            with torch.inference_mode():
                policy.act(obs_n, starts_n, None)

        def values() -> None:
            with torch.inference_mode():
                policy.values(obs_n, starts_n, None)

        mb_obs, mb_act, mb_starts = rand_obs(1, M), torch.randint(0, n_act, (1, M)), torch.zeros(1, M)
        old_logp = torch.full((1, M), -math.log(n_act))
        adv, old_v, ret = torch.randn(1, M), torch.randn(1, M), torch.randn(1, M)
        c, ppo = cfg.ppo.clip_coef, cfg.ppo

        def minibatch() -> None:
            # The arithmetic of one PPO minibatch: forward, clipped losses, backward, clip, step.
            logp, ent, v_ext, v_int = policy.evaluate(mb_obs, mb_act, mb_starts, None)
            a = (adv - adv.mean()) / (adv.std() + 1e-8)
            ratio = (logp - old_logp).exp()
            pg = torch.max(-a * ratio, -a * ratio.clamp(1 - c, 1 + c)).mean()
            vc = old_v + (v_ext - old_v).clamp(-c, c)
            loss = pg - ppo.ent_coef * ent.mean() + ppo.vf_coef * 0.5 * torch.max((v_ext - ret) ** 2, (vc - ret) ** 2).mean()
            if with_rnd:
                loss = loss + ppo.vf_coef * 0.5 * ((v_int - ret) ** 2).mean()
            optim.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), ppo.max_grad_norm)
            optim.step()

        self.fns: dict[str, Callable[[], Any]] = {"act": act, "values": values, "minibatch": minibatch}
        if with_rnd:
            rnd = make_intrinsic("rnd", obs_space, act_space, N, cfg.intrinsic, pixels=pixels)
            rnd.warmup(rand_obs(B))
            # A rollout as the trainer hands it over: a filled RolloutBuffer's transitions.
            buf = RolloutBuffer(T, N, tuple(obs_space.shape), torch.uint8)
            buf.obs.copy_(rand_obs(T + 1, N))
            buf.actions.copy_(torch.randint(0, n_act, (T, N)))
            batch = buf.transitions()
            self.fns["rnd_compute"] = lambda: rnd.compute(batch)
            self.fns["rnd_update"] = lambda: rnd.update(batch)
        self.samples: dict[str, list[float]] = {k: [] for k in self.fns}
        self.warm = False

    def measure(self, batch_s: float = 0.05, repeats: int = 3) -> None:
        for name, fn in self.fns.items():
            if not self.warm:
                fn()
                fn()
            self.samples[name] += _per_call(fn, batch_s, repeats)
        self.warm = True

    def result(self) -> dict[str, float]:
        med = {k: float(np.median(v)) for k, v in self.samples.items()}
        N, B, E, K = self.N, self.B, self.E, self.K
        out = {
            "act_us": 1e6 * med["act"] / N,
            "learn_us": 1e6 * (med["values"] + E * K * med["minibatch"]) / B,
            "act_call_us": 1e6 * med["act"],
            "minibatch_call_ms": 1e3 * med["minibatch"],
            "minibatch_size": self.M,
        }
        if "rnd_compute" in med:
            out["rnd_bonus_us"] = 1e6 * med["rnd_compute"] / B
            out["rnd_train_us"] = 1e6 * med["rnd_update"] / B
        out["net_us"] = out["act_us"] + out["learn_us"] + out.get("rnd_bonus_us", 0.0) + out.get("rnd_train_us", 0.0)
        return out


# ------------------------------------------------------------------------------------ main
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_case(
    args: argparse.Namespace, mode: str, obs: str, encoder: str, have_sb3: bool, have_rllte: bool,
    pairs: list[dict[str, Any]], limits: list[dict[str, Any]], log: Callable[[str], None],
) -> None:
    """Race both pairs of one mode and case, and the limit of that case's explab setup."""
    fast = mode == "fast"
    steps = args.steps if obs == "symbolic" else args.pixel_steps
    case = f"{obs}, {encoder}"
    try:
        cfg_ppo = make_cfg(args, obs, "none", encoder, mode)
        cfg_rnd = make_cfg(args, obs, "rnd", encoder, mode)
        # rllte's RND makes one pass over the rollout per update: explab does the same for it.
        cfg_rnd1 = make_cfg(args, obs, "rnd", encoder, mode, extra=["intrinsic.rnd.epochs=1"])
    except ConfigError as e:  # e.g. an id envpool does not have, in the fast mode
        log(f"{mode}: {case}: skipped: {e}")
        return
    threads = cfg_ppo.torch_threads
    peer_threads = DEFAULT_THREADS if fast else args.threads
    torch.set_num_threads(threads)
    log(f"{mode}: {case}: setting up the limit's measurements ...")
    env_bench = EnvBench(cfg_ppo)
    runs: list[tuple[str, Config, Callable[[], Contender] | None, str]] = [
        ("PPO", cfg_ppo, (lambda c=cfg_ppo: SB3Contender(c, args, peer_threads)) if have_sb3 else None,
         "Stable-Baselines3 PPO"),
        ("PPO + RND", cfg_rnd,
         lambda c=cfg_rnd: CleanRLContender(c, args, peer_threads, "envpool" if fast else "gymnasium"),
         "CleanRL-style PPO + RND" + (" (lean)" if args.lean_reference else "")),
    ]
    if have_rllte:
        runs.append(("PPO + RND, 1 RND epoch", cfg_rnd1, lambda c=cfg_rnd1: RLLTEContender(c, args, peer_threads),
                     "rllte PPO + RND"))
    done = []
    try:
        for what, cfg, make_peer, peer_label in runs:
            torch.set_num_threads(threads)
            net_bench = NetBench(cfg, with_rnd=what != "PPO")
            mine = ExplabContender(cfg, f"explab {what}")
            peer = None
            try:
                if make_peer is not None:
                    peer = make_peer()
                else:
                    log(f"{mode}: {case}: {what}: stable-baselines3 is not installed (run with --install); explab alone")
                log(f"{mode}: {case}: {what}: warm-up ...")
                torch.set_num_threads(mine.threads)
                mine.prepare()
                if peer is not None:
                    torch.set_num_threads(peer.threads)
                    peer.prepare()

                def between(
                    i: int, net_bench: NetBench = net_bench, env_bench: EnvBench = env_bench,
                    env_steps: int = max(args.num_envs, steps // args.rounds),
                ) -> None:
                    torch.set_num_threads(threads)
                    env_bench.measure(env_steps)
                    net_bench.measure()

                log(f"{mode}: {case}: {what}: timing {mine.label}" + (f" vs {peer.label}" if peer else "")
                    + f" in {args.rounds} rounds, with the limit's measurements between them ...")
                res = race(mine, peer, steps, args.rounds, between)
            finally:
                mine.close()
                if peer is not None:
                    peer.close()
            r_mine = res[mine.label]
            r_peer = res[peer.label] if peer is not None else None
            ratio = r_mine["steps_per_s"] / r_peer["steps_per_s"] if r_peer else None
            pairs.append({"mode": mode, "obs": obs, "encoder": encoder, "case": case, "what": what,
                          "explab": r_mine, "peer_name": peer_label, "peer": r_peer, "ratio": ratio})
            log(f"{mode}: {case}: {what}: explab {r_mine['steps_per_s']:,.0f} steps/s"
                + (f", peer {r_peer['steps_per_s']:,.0f} steps/s, ratio {ratio:.2f}" if r_peer else ""))
            done.append((what, net_bench.result(), r_mine, peer_label, r_peer))
        env = env_bench.result()
    finally:
        env_bench.close()
    for what, n, r_mine, peer_label, r_peer in done:
        bound = 1e6 / (env["us_per_step"] + n["net_us"])
        # A peer's fraction of explab's bound means something only on the same envs.
        same_envs = r_peer is not None and r_peer["envs"] == r_mine["envs"]
        limits.append({
            "mode": mode, "obs": obs, "encoder": encoder, "case": case, "what": what,
            "env_us": env["us_per_step"], "env_steps_per_s": env["steps_per_s"], **n,
            "threads": threads,
            "bound_steps_per_s": bound,
            "explab_steps_per_s": r_mine["steps_per_s"],
            "explab_fraction": r_mine["steps_per_s"] / bound,
            "peer_name": peer_label,
            "peer_fraction": r_peer["steps_per_s"] / bound if same_envs else None,
        })
        log(f"{mode}: {case}: {what}: env {env['us_per_step']:.0f} + net {n['net_us']:.0f} us/step: "
            f"bound {bound:,.0f} steps/s, explab at {r_mine['steps_per_s'] / bound:.2f} of it")


def run_classic_case(
    args: argparse.Namespace, mode: str, key: str, have_sb3: bool, pairs: list[dict[str, Any]],
    log: Callable[[str], None],
) -> None:
    """Race explab against SB3 on one classic-control case (benchmarks/peers/classic_peers.py)."""
    case = CLASSIC[key]
    fast = mode == "fast"
    threads = args.fast_threads if fast else args.threads
    peer_threads = DEFAULT_THREADS if fast else args.threads
    cfg = build_config(overrides=classic_overrides(case, threads, args.seed) + list(args.classic_set))
    what = f"{mode}: {key}"
    torch.set_num_threads(threads)
    mine = ClassicExplabContender(cfg, f"explab {case.what}")
    peer: Any = None
    try:
        if not have_sb3:
            log(f"{what}: stable-baselines3 is not installed (run with --install); explab alone")
        elif case.algo == "dqn":
            peer = SB3DQNContender(cfg, peer_threads)
        elif case.algo == "ddpg":
            peer = SB3DDPGContender(cfg, peer_threads)
        else:
            peer = SB3GaussianPPOContender(cfg, peer_threads, _sb3_extractor_class())
        log(f"{what}: warm-up ...")
        for c in (mine, peer):
            if c is not None:
                torch.set_num_threads(c.threads)
                c.prepare()
        log(f"{what}: timing {mine.label}" + (f" vs {peer.label}" if peer else "")
            + f" in {args.rounds} rounds ...")
        res = race(mine, peer, args.classic_steps, args.rounds)
    finally:
        mine.close()
        if peer is not None:
            peer.close()
    r_mine = res[mine.label]
    r_mine["profile"] = mine.phases.result()
    r_peer = res[peer.label] if peer is not None else None
    if r_peer is not None:
        r_peer["profile"] = peer.phases.result()
    ratio = r_mine["steps_per_s"] / r_peer["steps_per_s"] if r_peer else None
    ratio_median = r_mine["median_steps_per_s"] / r_peer["median_steps_per_s"] if r_peer else None
    hidden = cfg.ddpg.hidden if cfg.algo == "ddpg" else cfg.model.hidden
    net = "mlp " + "x".join(map(str, hidden))
    pairs.append({"mode": mode, "obs": case.env_name, "encoder": "mlp", "case": f"{case.env_name}, {net}",
                  "classic": key, "what": case.what, "explab": r_mine, "peer_name": case.peer, "peer": r_peer,
                  "ratio": ratio, "ratio_median": ratio_median, "settings": settings(cfg)})
    log(f"{what}: explab {r_mine['steps_per_s']:,.0f} steps/s"
        + (f", peer {r_peer['steps_per_s']:,.0f} steps/s, ratio {ratio:.2f} (of the round medians "
           f"{ratio_median:.2f})" if r_peer else ""))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.install:
        install_peers()
        install_rllte(args.rllte_venv)
        import importlib

        importlib.invalidate_caches()
    torch.set_num_threads(args.threads)
    have_sb3 = sb3_available()
    have_rllte = rllte_available(args.rllte_venv)
    if not have_rllte:
        print(f"rllte is not installed in {args.rllte_venv} (run with --install): its rows are skipped",
              file=sys.stderr)
    cpu_count = os.cpu_count()
    usable = usable_cores()
    meta = {
        "env": args.env_name,
        "layout_seed": 1,
        "explab": _version("explab"),
        "torch": torch.__version__,
        "stable-baselines3": _version("stable-baselines3"),
        "rllte-core": rllte_version(args.rllte_venv) if have_rllte else None,
        "gymnasium": _version("gymnasium"),
        "minigrid": _version("minigrid"),
        "envpool": _version("envpool"),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "threads": args.threads,
        "fast_threads": args.fast_threads,
        "peer_threads_fast": DEFAULT_THREADS,
        "modes": args.modes,
        "num_envs": args.num_envs,
        "rollout": args.rollout,
        "epochs": args.epochs,
        "minibatches": args.minibatches,
        "rounds": args.rounds,
        "classic_steps": args.classic_steps,
        "classic_set": list(args.classic_set),
        "explab_render_same": args.render,
        "cpu_count": cpu_count,
        "cpus_usable": usable,
        "cpu": _cpu_model(),
    }
    pairs: list[dict[str, Any]] = []
    limits: list[dict[str, Any]] = []
    t_start = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t_start:6.1f}s] {msg}", file=sys.stderr, flush=True)

    for mode in args.modes:
        for obs, encoder in args.cases:
            if f"{obs}:{encoder}" in CLASSIC_CASES:
                run_classic_case(args, mode, f"{obs}:{encoder}", have_sb3, pairs, log)
            else:
                run_case(args, mode, obs, encoder, have_sb3, have_rllte, pairs, limits, log)

    wall = time.perf_counter() - t_start
    print()
    usable_s = f" ({usable} usable)" if usable != cpu_count else ""
    minigrid = [c for c in args.cases if f"{c[0]}:{c[1]}" not in CLASSIC_CASES]
    classic = [f"{c[0]}:{c[1]}" for c in args.cases if f"{c[0]}:{c[1]}" in CLASSIC_CASES]
    if minigrid:
        print(
            f"`{args.env_name}` (layout seed 1 on Gymnasium), explab {meta['explab']}, torch {meta['torch']}, "
            f"stable-baselines3 {meta['stable-baselines3'] or 'not installed'}, "
            f"rllte-core {meta['rllte-core'] or 'not installed'} (own venv), gymnasium {meta['gymnasium']}, "
            f"minigrid {meta['minigrid']}, envpool {meta['envpool'] or 'not installed'}, Python {meta['python']}; "
            f"{args.num_envs} envs x {args.rollout} steps ({args.num_envs * args.rollout} per update), "
            f"{args.epochs} epochs x {args.minibatches} minibatches; {cpu_count} CPUs{usable_s} ({meta['cpu']}); "
            f"{args.steps} symbolic / {args.pixel_steps} pixel steps per trainer in {args.rounds} alternating "
            f"rounds; {wall:.0f} s in all"
        )
        print()
    if classic:
        print(
            f"Classic control ({', '.join(classic)}): explab {meta['explab']} vs stable-baselines3 "
            f"{meta['stable-baselines3'] or 'not installed'}, torch {meta['torch']}, gymnasium {meta['gymnasium']}, "
            f"Python {meta['python']}; the settings of benchmarks/peers/classic_peers.py on both sides; "
            f"{args.classic_steps} steps per trainer in {args.rounds} alternating rounds; {cpu_count} CPUs{usable_s} "
            f"({meta['cpu']}); {wall:.0f} s in all"
        )
        print()
    print("| mode | obs, network | pair | explab steps/s (envs, threads) | peer steps/s (envs, threads) "
          "| ratio (explab/peer) |")
    print("|---|---|---|---:|---:|---:|")
    for p in pairs:
        e = p["explab"]
        mine = f"{e['steps_per_s']:,.0f} ({e['envs']}, {e['threads']})"
        if p["peer"]:
            q = p["peer"]
            peer, ratio = f"{q['steps_per_s']:,.0f} ({q['envs']}, {q['threads']})", f"{p['ratio']:.2f}"
        else:
            peer, ratio = "n/a", "n/a"
        print(f"| {p['mode']} | {p['case']} | explab {p['what']} vs {p['peer_name']} | {mine} | {peer} | {ratio} |")
    print()
    if limits:
        print("The limit: env cost per step (random actions through the envs explab trains on) plus the "
              "network's cost per sample (explab's modules on random tensors, explab's threads); "
              "bound = 1 / (env + net). A peer's fraction only where it steps the same envs.")
        print()
        print("| mode | obs, network | run | env µs/step | act µs | learn µs | RND µs (bonus + train) | net µs/sample "
              "| bound steps/s | explab steps/s | explab / bound | peer / bound |")
        print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in limits:
            rnd = (f"{r['rnd_bonus_us']:.1f} + {r['rnd_train_us']:.1f}" if "rnd_bonus_us" in r else "–")
            peer = f"{r['peer_fraction']:.2f}" if r["peer_fraction"] is not None else "–"
            print(f"| {r['mode']} | {r['case']} | {r['what']} | {r['env_us']:.1f} | {r['act_us']:.1f} | "
                  f"{r['learn_us']:.1f} | {rnd} | {r['net_us']:.1f} | {r['bound_steps_per_s']:,.0f} | "
                  f"{r['explab_steps_per_s']:,.0f} | {r['explab_fraction']:.2f} | {peer} |")
        print()
    profiled = [p for p in pairs if "classic" in p]
    if profiled:
        print("Classic control, where each trainer's time goes, per env step, from its timed rounds: env "
              "stepping (the vector env's step), acting (explab's learner.act, SB3 PPO's policy forward, "
              "SB3 DQN's _sample_action), the rest of collection (buffers, bookkeeping), learning "
              "(explab's Trainer.learn, SB3's train).")
        print()
        print("| mode | obs, network | trainer | env µs | act µs | rest of collection µs | learn µs "
              "| total µs/step |")
        print("|---|---|---|---:|---:|---:|---:|---:|")
        for p in profiled:
            for name, r in ((f"explab {p['what']}", p["explab"]), (p["peer_name"], p["peer"])):
                if r is not None:
                    f = r["profile"]
                    print(f"| {p['mode']} | {p['case']} | {name} | {f['env_us']:.1f} | {f['act_us']:.1f} "
                          f"| {f['collect_other_us']:.1f} | {f['learn_us']:.1f} | {f['total_us']:.1f} |")
        print()
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        meta["wall_s"] = wall
        args.json.write_text(json.dumps({"meta": meta, "pairs": pairs, "limits": limits}, indent=2) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
