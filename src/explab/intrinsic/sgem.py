"""Sequential Generative Exploration Model (SGEM): a multi-step, sequential prediction error
of a fixed random embedding, for partially observable tasks.

A fixed random network ``f*`` (an RND target, never trained) embeds each observation,
``x_k = f*(o_k)``. SGEM predicts ``x_k`` from the episode's observations up to ``o_{k-δ}``
and the δ actions ``a_{k-δ..k-1}`` taken since (``a_t`` is taken at ``o_t``):

* ``LSTM_o`` filters the embedded observations ``o_1 .. o_{k-δ}`` of the episode, giving
  ``h_o``; ``LSTM_a`` runs over the δ embedded actions of the window from a fresh state,
  giving ``h_a`` (both of size ``lstm_hidden``);
* the belief is ``b = [h_o, h_a, h_o ⊙ h_a]``; one linear layer ``f_p`` maps it to the mean
  ``μ`` and the standard deviation ``σ = softplus(·) + SIGMA_MIN`` of ``q(z | b)``;
* a decoder ``g`` maps ``z`` to the mean of a unit-variance Gaussian over ``x_k``.

Training minimises ``½‖g(z) - x_k‖² + β·KL(q ‖ N(0, I))`` with the reparameterised
``z = μ + σ·ε`` (the negative ELBO, up to a constant), averaged over the predictions of the
rollout. The bonus of observation ``o_k`` is ``η/2·‖g(μ_k) - x_k‖²``: the decoded *mean*
latent, so that the bonus is deterministic. It exists for ``k > δ`` only (1-based, ``o_1``
opening the episode). In explab the bonus of transition ``t`` (``obs[t]`` to its successor)
is that of the successor, so transition ``j`` (0-based within its episode) has one iff
``j >= δ - 1``; the others are returned as invalid in :class:`Bonus` and the trainer gives
them 0 and keeps them out of its normaliser.

Per environment the method keeps, across rollouts (Algorithm 1, lines 10-13), the last
``δ - 1`` observations and actions, where the episode of each started, how many transitions
the current episode has had (up to ``δ - 1``), and the ``LSTM_o`` state from before those
kept observations. Each rollout runs ``LSTM_o`` from that state through the kept context and
the rollout (backpropagating through all of it on update, the kept state detached), so a
rollout's bonuses do not depend on where the rollouts were cut, and ``state_dict`` saves it
all for an exact resume.

Deviations from the paper, and what it leaves open:

* The paper trains SGEM and the policy under one objective, ``-λ·L_SGEM`` (Eq. 2). Here
  SGEM shares no parameters with the policy and has its own Adam optimizer; Adam is
  invariant to a constant weight on the loss, so λ would change nothing but the gradient
  clip's effect, and there is no ``lam`` setting (``lr=0`` is the analogue of λ=0).
* The bonus is the quantity the loss trains down: ``η·E_q[½‖g(z) - x_k‖²]``, estimated with
  ``bonus_samples`` draws of ``z`` (the same draws the loss uses), rather than Eq. (1)'s
  ``‖x̂ - x‖²`` with ``x̂ = g(μ)``. A decoder trained only on samples need not be good at
  ``μ``: with ``g(μ)`` the training loss fell 4.6× while the bonus doubled. ``bonus=mean``
  keeps Eq. (1)'s literal reading.
* ``f*`` is RND's target network on RND's input (Burda et al.): observations whitened by a
  running per-pixel mean and std, clipped at ``±obs_clip``, after a random-policy warm-up.
  ``target_input=raw`` keeps the first version's ``f*`` (the A3C conv stack on pixels / 255),
  whose output varied across frames by only 0.07–0.11 of its mean's squared size.
* The KL term is ``β·max(KL, free_nats)`` (free nats, as in Dreamer): with β = 0.1 and no
  floor the posterior collapsed online (KL 35 → 0.4 nats within 64k steps) and the bonus rose
  toward the predict-the-mean value. The defaults (``beta``, ``free_nats``) are set by the
  bonus-health check (:mod:`explab.experiments.health`, ``benchmarks/diagnoses/bonus_health.py``).
* ``embed=policy`` is the paper's partial sharing of the observation embedding: ``LSTM_o``
  reads the policy's encoder output, with the gradient stopped there, so the policy's loss
  alone trains it and SGEM's update skips a conv stack's forward and backward (the ViZDoom
  speed issue's lever). The default, ``embed=own``, keeps SGEM's own encoder, trained by its
  loss, with which the experiments were run.
* Layer sizes, ``lr``, the clip, the σ parameterisation and the decoder's shape are ours (the
  paper gives none); δ = 6 is the paper's ViZDoom setting.

``target_input=raw bonus=mean beta=0.1 free_nats=0`` is the first version (``LEGACY``), kept
for the ablation.

The return stream is not episodic (``episodic = False``), as RND's and ICM's: the bonus
measures how well a model trained across all episodes predicts, so an observation that is new
stays worth reaching from the episode before; only the belief restarts with an episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from explab.config.checks import check_positive, check_range
from explab.core.normalize import RunningMeanStd
from explab.core.optim import adam
from explab.core.precision import fp32_out
from explab.core.rollout import Transitions
from explab.errors import ConfigError
from explab.intrinsic.actions import ActionCoding
from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.intrinsic.icm import PixelEncoder, VectorEncoder
from explab.intrinsic.rnd import RNDNet
from explab.nets import LSTMCore, layer_init, mlp

#: Floor on the posterior's σ, so that log σ² and the KL stay finite.
SIGMA_MIN = 1e-3
TARGET_INPUTS = ("whitened", "raw")
BONUSES = ("expected", "mean")
EMBEDS = ("own", "policy")
#: The first version's settings (before the bonus-health check), for the ablation.
LEGACY: dict[str, Any] = {"target_input": "raw", "bonus": "mean", "beta": 0.1, "free_nats": 0.0}


@dataclass
class SGEMConfig:
    """The ``intrinsic.sgem.`` section. Defaults other than ``delta`` are ours."""

    # Prediction horizon: x_k is predicted from o_{1:k-δ} and a_{k-δ..k-1}. 6 in the paper's
    # ViZDoom runs; 1 is its one-step ablation.
    delta: int = 6
    # Bonus scale: bonus = eta / 2 * ||g(mu) - x||^2.
    eta: float = 1.0
    # Weight of the KL term in the loss. 0.01 by the bonus-health check on ViZDoom frames:
    # novel/familiar 11.0 after 5 passes (KL 98 nats) against 8.1 at 0.1 (KL 16); the first
    # version's 0.1 on the raw target collapsed to 1.5 nats (docs/results/bonus-health.md).
    beta: float = 0.01
    lr: float = 5e-4
    # Size l of h_o and h_a.
    lstm_hidden: int = 256
    z_dim: int = 64
    # Size of the random target embedding x = f*(o).
    target_dim: int = 128
    # Observation embedding of the MLP encoder (non-pixel observations); for pixels the
    # conv stack's output decides (288 for 42 x 42).
    feature_dim: int = 288
    encoder_hidden: list[int] = field(default_factory=lambda: [256])
    # Hidden layers of f* for non-pixel observations.
    target_hidden: list[int] = field(default_factory=lambda: [256])
    action_embed: int = 64
    decoder_hidden: list[int] = field(default_factory=lambda: [256])
    epochs: int = 1
    # Clip on the global gradient norm of each step; None: no clipping.
    max_grad_norm: float | None = 5.0
    # What f* reads: "whitened" (RND's: running per-pixel mean and std, clipped at obs_clip,
    # after a warm-up) or "raw" (pixels / 255 into the A3C conv stack: the first version).
    target_input: str = "whitened"
    obs_clip: float = 5.0
    # The bonus: "expected" (E_q[1/2 ||g(z) - x||^2], what the loss trains down) or "mean"
    # (1/2 ||g(mu) - x||^2, Eq. (1) read literally: the first version).
    bonus: str = "expected"
    # Draws of z per prediction for the "expected" bonus and the loss.
    bonus_samples: int = 4
    # Floor of the KL term in nats: beta * max(KL, free_nats); 0: no floor.
    free_nats: float = 0.0
    # What LSTM_o reads: "own" (SGEM's conv stack or MLP, trained by its loss) or "policy"
    # (the policy's encoder, gradient stopped: the paper's shared embedding, cheaper).
    embed: str = "own"

    def check(self, cfg: Any = None) -> None:
        """One :class:`ConfigError` naming the first bad key, through the config's range
        checks as every section's."""
        key = "intrinsic.sgem."
        ints = ("delta", "epochs", "lstm_hidden", "z_dim", "target_dim", "feature_dim", "action_embed",
                "bonus_samples")
        for name in ints:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"config key '{key}{name}' must be an integer, got {value!r}")
        check_positive({key + n: getattr(self, n) for n in ints})
        for name, choices in (("target_input", TARGET_INPUTS), ("bonus", BONUSES), ("embed", EMBEDS)):
            value = getattr(self, name)
            if value not in choices:
                raise ConfigError(f"config key '{key}{name}' must be one of {', '.join(choices)}, got {value!r}")
        check_positive({key + "obs_clip": self.obs_clip, key + "max_grad_norm": self.max_grad_norm,
                        **{key + n: list(getattr(self, n)) for n in ("encoder_hidden", "target_hidden",
                                                                     "decoder_hidden")}})
        check_range({key + n: getattr(self, n) for n in ("eta", "beta", "lr", "free_nats")}, 0,
                    hint="0 turns it off")
        for name in ("eta", "beta", "lr", "free_nats"):
            if math.isinf(getattr(self, name)):
                raise ConfigError(f"config key '{key}{name}' must be finite, got {getattr(self, name)}")


def kl_standard_normal(mu: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """``KL(N(μ, σ²) ‖ N(0, I))`` in closed form, summed over the last axis."""
    var = sigma.pow(2)
    return 0.5 * (var + mu.pow(2) - 1.0 - var.log()).sum(-1)


class RandomTarget(nn.Module):
    """``f*``: a fixed random embedding. With ``target_input=whitened`` it is RND's target
    network (:class:`~explab.intrinsic.rnd.RNDNet`) on whitened observations; with ``raw``,
    the first version's: the A3C conv stack on pixels scaled to [0, 1], or an MLP on the
    flattened vector."""

    def __init__(self, shape: tuple[int, ...], cfg: SGEMConfig, pixels: bool) -> None:
        super().__init__()
        self.net: nn.Module
        if cfg.target_input == "whitened":
            self.net = RNDNet(shape, cfg.target_hidden, cfg.target_dim, predictor=False, pixels=pixels)
        elif pixels:
            body = PixelEncoder(shape)
            self.net = nn.Sequential(body, layer_init(nn.Linear(body.out_dim, cfg.target_dim), gain=1.0))
        else:
            self.net = nn.Sequential(
                nn.Flatten(), mlp(math.prod(shape), cfg.target_hidden, cfg.target_dim, act=nn.ELU)
            )
        self.pixels = pixels and cfg.target_input == "raw"
        for p in self.parameters():
            p.requires_grad_(False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs if self.pixels else obs.float()
        # RNDNet keeps its own output layer in fp32 under bf16; the others' last layer is here
        return self.net(x) if isinstance(self.net, RNDNet) else fp32_out(self.net, x)


class SGEMNet(nn.Module):
    """The trained part: embeddings, the two LSTMs, ``f_p`` and the decoder ``g``."""

    def __init__(self, shape: tuple[int, ...], act_dim: int, cfg: SGEMConfig, pixels: bool,
                 embed_dim: int | None = None) -> None:
        """``embed_dim``: the size of the policy's features that ``LSTM_o`` reads instead of an
        encoder of its own (``embed=policy``)."""
        super().__init__()
        self.obs_embed: nn.Module | None = None
        if embed_dim is None:
            self.obs_embed = (PixelEncoder(shape) if pixels
                              else VectorEncoder(shape, cfg.encoder_hidden, cfg.feature_dim))
            embed_dim = self.obs_embed.out_dim
        self.act_embed = nn.Sequential(layer_init(nn.Linear(act_dim, cfg.action_embed)), nn.ELU())
        l = cfg.lstm_hidden
        self.lstm_o = LSTMCore(embed_dim, l)
        self.lstm_a = nn.LSTM(cfg.action_embed, l)
        self.posterior = layer_init(nn.Linear(3 * l, 2 * cfg.z_dim), gain=1.0)
        self.decoder = mlp(cfg.z_dim, cfg.decoder_hidden, cfg.target_dim, act=nn.ELU)

    def latent(self, h_o: torch.Tensor, h_a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``μ, σ = f_p([h_o, h_a, h_o ⊙ h_a])``."""
        mu, s = fp32_out(self.posterior, torch.cat([h_o, h_a, h_o * h_a], -1)).chunk(2, -1)
        return mu, F.softplus(s) + SIGMA_MIN


class EnvState(NamedTuple):
    """Per-environment memory between rollouts (K = δ - 1 kept transitions)."""

    h: torch.Tensor  # [1, N, l] LSTM_o state before ctx_obs[0]
    c: torch.Tensor  # [1, N, l]
    ctx_obs: torch.Tensor  # [K, N, ...] observations of the last K transitions
    ctx_act: torch.Tensor  # [K, N] action indices or [K, N, A] clipped vectors
    ctx_start: torch.Tensor  # [K, N] 1 where a kept observation opens an episode (or is padding)
    ep_step: torch.Tensor  # [N] transitions of the current episode so far, capped at K


class Pass(NamedTuple):
    """One forward pass over a rollout."""

    bonus: torch.Tensor  # [T, N], 0 where invalid
    valid: torch.Tensor  # [T, N] float
    loss: torch.Tensor | None  # scalar with graph, None without valid predictions or sampling
    recon: torch.Tensor | None
    kl: torch.Tensor | None
    state: EnvState  # the state after the rollout
    x: torch.Tensor | None = None  # f* of the valid transitions' successors


class SGEM(IntrinsicReward):
    name = "sgem"
    config_class = SGEMConfig
    episodic = False
    description = "Sequential Generative Exploration Model: multi-step dual-LSTM VAE prediction error of an RND embedding"
    warm_keys = ("net", "target", "obs_rms")
    # Below a few nats the posterior says little about x_k: the check's ViZDoom frames gave
    # 1.5 nats for the first version after 5 passes, 16 for the fixed one (bonus-health.md).
    health_floors: ClassVar[dict[str, float]] = {"sgem/kl": 5.0}

    def __init__(
        self, obs_space: gym.Space, action_space: gym.Space, num_envs: int, cfg: SGEMConfig,
        pixels: bool = False, device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels, device)
        cfg.check()
        self.actions = ActionCoding(action_space, self.device, "SGEM")
        self.K = cfg.delta - 1
        shape = tuple(obs_space.shape)
        self.obs_shape = shape
        self.obs_dtype = torch.from_numpy(np.zeros(0, obs_space.dtype)).dtype
        # embed=policy: a stand-in until share_encoder gives the policy's encoder (its size)
        self.policy_encoder: nn.Module | None = None
        self.net = SGEMNet(shape, self.actions.dim, cfg, pixels).to(self.device)
        self.target = RandomTarget(shape, cfg, pixels).to(self.device)
        self.obs_rms = RunningMeanStd(shape)  # f*'s whitening (target_input=whitened)
        self.optimizer = adam(self.net.parameters(), lr=cfg.lr)
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(int(torch.randint(0, 2**31 - 1, ()).item()))
        self.env_state = self.initial_state()

    def initial_state(self) -> EnvState:
        """No context: padding slots marked as episode starts, so nothing leaks from them."""
        N, K, l, dev = self.num_envs, self.K, self.cfg.lstm_hidden, self.device
        return EnvState(
            h=torch.zeros(1, N, l, device=dev), c=torch.zeros(1, N, l, device=dev),
            ctx_obs=torch.zeros(K, N, *self.obs_shape, dtype=self.obs_dtype, device=dev),
            ctx_act=torch.zeros(K, N, *self.actions.shape, dtype=self.actions.dtype, device=dev),
            ctx_start=torch.ones(K, N, device=dev),
            ep_step=torch.zeros(N, dtype=torch.long, device=dev),
        )

    def share_encoder(self, encoder: nn.Module | None) -> None:
        """``embed=policy``: read ``encoder`` (the policy's) from now on; the model is rebuilt
        for its feature size, which is why this comes before any training or loading."""
        if self.cfg.embed != "policy":
            return
        dim = getattr(encoder, "out_dim", None)
        if encoder is None or not isinstance(dim, int):
            raise ConfigError(
                "intrinsic.sgem.embed=policy reads the policy's observation encoder, but this agent "
                "has none with an out_dim; use intrinsic.sgem.embed=own"
            )
        self.policy_encoder = encoder
        self.net = SGEMNet(self.obs_shape, self.actions.dim, self.cfg, self.pixels, embed_dim=dim).to(self.device)
        self.optimizer = adam(self.net.parameters(), lr=self.cfg.lr)

    def _embed(self, obs: torch.Tensor) -> torch.Tensor:
        """``LSTM_o``'s input: SGEM's own encoder, or the policy's with the gradient stopped."""
        if self.cfg.embed == "own":
            assert self.net.obs_embed is not None
            return self.net.obs_embed(obs)
        if self.policy_encoder is None:
            raise RuntimeError("SGEM with embed=policy needs share_encoder(the policy's encoder) first")
        with torch.no_grad():
            return self.policy_encoder(obs)

    @property
    def needs_warmup(self) -> bool:  # type: ignore[override]
        """The whitening needs statistics before the first bonus, as RND's does."""
        return self.cfg.target_input == "whitened"

    def warmup(self, obs: torch.Tensor) -> None:
        if self.needs_warmup:
            self.obs_rms.update(obs)

    # -- pieces ---------------------------------------------------------------------------

    def _episode_index(self, starts: torch.Tensor, ep_step: torch.Tensor) -> torch.Tensor:
        """``[T, N]`` index of each transition within its episode (0-based), capped at K."""
        T = starts.shape[0]
        t = torch.arange(T, device=starts.device).unsqueeze(1)
        last = torch.where(starts > 0, t, -1).cummax(0).values  # latest start at or before t
        return torch.where(last >= 0, t - last, ep_step.unsqueeze(0) + t).clamp(max=self.K)

    def targets(self, batch: Transitions, flat_idx: torch.Tensor) -> torch.Tensor:
        """``x = f*(successor)`` of the transitions at flat indices ``t * N + env``."""
        with torch.no_grad():
            obs = batch.gather_next(flat_idx.cpu())
            if self.cfg.target_input == "whitened":
                obs = self.obs_rms.normalize(obs, clip=self.cfg.obs_clip)
            return self.target(obs.to(self.device))

    def _belief(self, batch: Transitions) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, EnvState]:
        """``LSTM_o`` over the kept context and the rollout, from the kept state.

        Returns ``h_o`` at sequence positions ``0 .. T-1`` of ``[context; rollout]``
        (``[T * N, l]``), the sequence's actions (``[K + T, N, ...]``), the validity mask and
        the state after the rollout. The prediction for transition ``t`` reads ``h_o`` at
        position ``t`` (the observation ``K`` steps before it) and the actions at positions
        ``t .. t + K`` (the window ``a_{k-δ..k-1}``, ending with ``a_t``). Only the first
        ``T`` positions' observations go through the encoder and ``LSTM_o``: the last ``K``
        become the next rollout's context and are embedded then."""
        T, N = batch.num_steps, batch.num_envs
        if N != self.num_envs:
            raise ValueError(f"SGEM keeps state for {self.num_envs} environments, got a batch of {N}")
        if batch.actions is None:
            raise ValueError("SGEM needs the actions of the transitions")
        K, st, dev = self.K, self.env_state, self.device
        starts = (torch.zeros(T, N, device=dev) if batch.episode_starts is None
                  else batch.episode_starts.to(dev).float())
        seq_obs = torch.cat([st.ctx_obs, batch.obs.to(dev)])
        seq_act = torch.cat([st.ctx_act, self.actions.read(batch.actions)])
        seq_start = torch.cat([st.ctx_start, starts])
        j = self._episode_index(starts, st.ep_step)
        emb = self._embed(seq_obs[:T].reshape(T * N, *self.obs_shape)).view(T, N, -1)
        h_o, (h, c) = self.net.lstm_o(emb, seq_start[:T], (st.h, st.c))
        new_state = EnvState(
            # fp32 between rollouts (bf16 under autocast): the belief is carried, not rounded
            h=h.detach().float(), c=c.detach().float(), ctx_obs=seq_obs[T:], ctx_act=seq_act[T:],
            ctx_start=seq_start[T:], ep_step=(j[-1] + 1).clamp(max=K),
        )
        return h_o.flatten(0, 1), seq_act, j >= K, new_state

    def _latent(self, h_o: torch.Tensor, seq_act: torch.Tensor, idx: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``μ, σ`` of the transitions at flat indices ``idx``: ``LSTM_a`` runs over their
        windows of δ actions at once, each from a zero state."""
        T = seq_act.shape[0] - self.K
        a_emb = self.net.act_embed(self.actions.encode(seq_act))  # [K + T, N, E]
        windows = torch.stack([a_emb[k:k + T] for k in range(self.K + 1)])  # [δ, T, N, E]
        _, (h_a, _) = self.net.lstm_a(windows.flatten(1, 2)[:, idx])
        return self.net.latent(h_o[idx], h_a[0])

    def _pass(self, batch: Transitions, sample: bool, x: torch.Tensor | None = None) -> Pass:
        """Bonuses (and, with ``sample``, the loss) of the rollout's valid transitions.

        Without ``sample`` the draws of ``z`` come from a copy of the generator, so that
        ``compute`` gives ``score``'s bonus and changes nothing. Under ``precision=bf16`` the
        encoder, the LSTMs and the decoder's hidden layers run in bf16; ``f_p``, the decoder's
        output and ``f*``'s output in fp32, and so the error and the KL."""
        with self.amp():
            return self._forward(batch, sample, x)

    def _forward(self, batch: Transitions, sample: bool, x: torch.Tensor | None) -> Pass:
        cfg = self.cfg
        T, N = batch.num_steps, batch.num_envs
        h_o, seq_act, valid, new_state = self._belief(batch)
        idx = torch.nonzero(valid.flatten()).flatten()  # flat t * N + env
        bonus = torch.zeros(T * N, device=self.device)
        if len(idx) == 0:
            return Pass(bonus.view(T, N), valid.float(), None, None, None, new_state, x)
        mu, sigma = self._latent(h_o, seq_act, idx)
        if x is None:
            x = self.targets(batch, idx)
        if cfg.bonus == "mean":
            # g(μ) on its own (not batched with g(z)), so that score's bonus is compute's bit for bit
            bonus[idx] = 0.5 * cfg.eta * (fp32_out(self.net.decoder, mu).detach() - x).pow(2).sum(-1)
            if not sample:
                return Pass(bonus.view(T, N), valid.float(), None, None, None, new_state, x)
            draws = 1
        else:
            draws = cfg.bonus_samples
        gen = self.gen
        if not sample:
            gen = torch.Generator(device=self.device)
            gen.set_state(self.gen.get_state())
        eps = torch.randn((draws, *mu.shape), generator=gen, device=self.device)
        err = 0.5 * (fp32_out(self.net.decoder, mu + sigma * eps) - x).pow(2).sum(-1).mean(0)  # [B]
        if cfg.bonus == "expected":
            bonus[idx] = cfg.eta * err.detach()
            if not sample:
                return Pass(bonus.view(T, N), valid.float(), None, None, None, new_state, x)
        recon = err.mean()
        kl = kl_standard_normal(mu, sigma).mean()
        kl_term = kl.clamp(min=cfg.free_nats) if cfg.free_nats > 0 else kl
        return Pass(bonus.view(T, N), valid.float(), recon + cfg.beta * kl_term, recon, kl,
                    new_state, x)

    def predict(self, batch: Transitions) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``x̂ = g(μ)`` and ``x = f*(successor)`` for every transition (``[T, N, D]``; where
        the mask is 0 they are computed from padding or another episode and mean nothing),
        and the mask, from the model and state as they are. For tests and analysis."""
        T, N = batch.num_steps, batch.num_envs
        with torch.no_grad(), self.amp():
            h_o, seq_act, valid, _ = self._belief(batch)
            mu, _ = self._latent(h_o, seq_act, torch.arange(T * N, device=self.device))
            x_hat = fp32_out(self.net.decoder, mu).view(T, N, -1)
            x = self.targets(batch, torch.arange(T * N)).view(T, N, -1)
        return x_hat, x, valid.float()

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.net.parameters(), self.cfg.max_grad_norm)
        self.optimizer.step()

    def _train(self, batch: Transitions, first: Pass) -> dict[str, float]:
        """Step on ``first`` (epoch 1's pass), run the other epochs from the same kept state,
        then keep the state after the rollout, as the model before this update saw it."""
        passes = [first]
        if first.loss is not None:
            self._step(first.loss)
            for _ in range(self.cfg.epochs - 1):  # f* is fixed: its x serve every epoch
                p = self._pass(batch, sample=True, x=first.x)
                self._step(p.loss)
                passes.append(p)
        self.env_state = first.state
        if self.cfg.target_input == "whitened":  # after this rollout's targets, as RND's
            for idx in torch.arange(len(batch)).split(1024):
                self.obs_rms.update(batch.gather_next(idx))
        if first.loss is None:
            return {}
        return {
            "sgem/loss": float(torch.stack([p.loss.detach() for p in passes]).mean()),
            "sgem/recon": float(torch.stack([p.recon.detach() for p in passes]).mean()),
            "sgem/kl": float(torch.stack([p.kl.detach() for p in passes]).mean()),
        }

    # -- the interface --------------------------------------------------------------------

    def compute(self, batch: Transitions) -> Bonus:
        """The bonuses of the rollout from the kept state; changes nothing (``update`` moves
        the state on)."""
        with torch.no_grad():
            p = self._pass(batch, sample=False)
        return Bonus(p.bonus.to(batch.obs.device), p.valid.to(batch.obs.device))

    def update(self, batch: Transitions) -> dict[str, float]:
        return self._train(batch, self._pass(batch, sample=True))

    def score(self, batch: Transitions) -> tuple[Bonus, dict[str, float]]:
        """``compute`` then ``update``, sharing the first forward pass: its bonus (from μ)
        is what ``compute`` gives, since the model has not been stepped yet (up to rounding:
        torch's LSTM runs another kernel under ``no_grad``)."""
        first = self._pass(batch, sample=True)
        bonus = Bonus(first.bonus.to(batch.obs.device), first.valid.to(batch.obs.device))
        return bonus, self._train(batch, first)

    def state_dict(self) -> dict[str, Any]:
        return {
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "obs_rms": self.obs_rms.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.gen.get_state(),
            "env_state": {k: v.detach().cpu().clone() for k, v in self.env_state._asdict().items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.target.load_state_dict(state["target"])
        if "obs_rms" in state:  # absent from the first version's checkpoints (raw f*)
            self.obs_rms.load_state_dict(state["obs_rms"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.gen.set_state(state["generator"])
        self.env_state = EnvState(**{k: v.to(self.device) for k, v in state["env_state"].items()})
