"""Intrinsic Curiosity Module (Pathak et al. 2017, "Curiosity-driven Exploration by
Self-supervised Prediction").

An encoder ``phi`` maps observations to features. An inverse model predicts the action from
``[phi(s), phi(s')]``; a forward model predicts ``phi(s')`` from ``[phi(s), action]``. The
bonus of a transition is the forward model's error in feature space,
``eta / 2 * ||phi_hat(s') - phi(s')||^2``. The inverse loss shapes the features towards what
the agent's actions control, so noise the agent cannot affect does not keep the bonus high.

Actions may be discrete (one-hot for the forward model, cross-entropy for the inverse model)
or continuous ``Box`` (the vector clipped to the space's bounds for both, mean squared error
for the inverse model), as in the continuous-control ICM-PPO variant.

Differences from the reference code (pathak22/noreward-rl, ``src/model.py``
``StateActionPredictor`` and ``src/a3c.py``):

* The reference does not stop gradients anywhere: its forward loss trains the encoder, through
  both ``phi(s)`` (the forward model's input) and ``phi(s')`` (its target). Here, by default
  (``forward_trains_encoder=False``), the forward loss sees detached features, so only the
  inverse loss shapes the encoder and the forward model cannot shrink the features to make its
  own task easy; ``forward_trains_encoder=True`` gives the reference's gradients.
* The reference's heads have one hidden layer of 256 units; here ``hidden`` sets them.
* The reference scales its forward loss by the constant 288 (its feature count) over a mean;
  here the squared error is summed over however many features there are, which is the same
  thing at 288 features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from explab.config.checks import check_positive, check_range, check_unit
from explab.core.optim import make_optimizer
from explab.core.precision import fp32_out
from explab.core.rollout import Transitions
from explab.errors import ConfigError
from explab.intrinsic.actions import ActionCoding
from explab.intrinsic.base import Bonus, IntrinsicReward
from explab.nets import mlp
from explab.nets.encoders import UniverseConv

CHUNK = 1024  # transitions per forward pass when scoring a whole rollout


@dataclass
class ICMConfig:
    lr: float = 1e-3
    # Feature size of the MLP encoder (non-pixel observations); for pixels the conv stack's
    # output size decides (288 for 42 x 42 inputs, as in the paper).
    feature_dim: int = 288
    # Hidden layers of the MLP encoder (non-pixel observations only).
    encoder_hidden: list[int] = field(default_factory=lambda: [256])
    # Hidden layers of the inverse and forward models.
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    # Loss = (1 - beta) * inverse loss + beta * forward loss.
    beta: float = 0.2
    # Bonus scale: bonus = eta / 2 * ||phi_hat(s') - phi(s')||^2.
    eta: float = 1.0
    epochs: int = 1
    num_minibatches: int = 4
    # False: the forward loss does not train the encoder (its features are detached).
    # True: it does, through phi(s) and phi(s'), as in Pathak's reference code.
    forward_trains_encoder: bool = False
    # learned: phi is the encoder above (the paper's). identity: phi(s) is the observation
    # itself, flattened, as the arm report does on the arm's low-dimensional state (its 3.1: with
    # beta = 1 no inverse model is needed, the state being a sufficient feature space).
    encoder: Literal["learned", "identity"] = "learned"
    optimizer: Literal["adam", "rmsprop"] = "adam"

    #: the section's name in messages: a method built on ICM's keys (RIDE) names its own
    section: ClassVar[str] = "intrinsic.icm"

    def check(self, cfg: Any) -> None:
        key = f"{self.section}.{{}}".format
        check_positive({key("lr"): self.lr, key("epochs"): self.epochs,
                        key("num_minibatches"): self.num_minibatches, key("feature_dim"): self.feature_dim,
                        key("encoder_hidden"): self.encoder_hidden, key("hidden"): self.hidden})
        check_unit({key("beta"): self.beta}, hint="the forward loss's weight")
        check_range({key("eta"): self.eta}, 0, hint="the bonus's scale")
        if self.encoder == "identity" and self.beta == 0.0:
            raise ConfigError(f"config key '{key('beta')}' is 0 with {key('encoder')}=identity: "
                              "fixed features leave only the forward model to train; set beta > 0")


#: Pathak's "universe head": four 3x3 stride-2 convs of 32 filters with ELUs, flattened (the
#: policy's ``model.encoder=universe`` uses the same stack)
PixelEncoder = UniverseConv


class VectorEncoder(nn.Module):
    """An MLP on the flattened float observation (vectors and symbolic grids alike)."""

    def __init__(self, shape: tuple[int, ...], hidden: list[int], feature_dim: int) -> None:
        super().__init__()
        self.net = nn.Sequential(mlp(math.prod(shape), hidden, feature_dim, act=nn.ELU), nn.ELU())
        self.out_dim = feature_dim

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.flatten(1).float())


class IdentityEncoder(nn.Module):
    """The observation as its own feature vector: no parameters to learn."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        super().__init__()
        self.out_dim = math.prod(shape)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs.flatten(1).float()


def feature_encoder(shape: tuple[int, ...], pixels: bool, feature_dim: int, encoder_hidden: list[int],
                    identity: bool = False) -> nn.Module:
    """``phi``: the universe head for pixels, an MLP otherwise (E3B reads the same features)."""
    if identity:
        return IdentityEncoder(shape)
    if pixels:
        return PixelEncoder(shape)
    return VectorEncoder(shape, encoder_hidden, feature_dim)


def inverse_loss(actions: ActionCoding, pred_a: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """Per-sample loss of the inverse model's prediction: cross-entropy over Discrete
    actions, squared error over Box ones."""
    if actions.discrete:
        return F.cross_entropy(pred_a, a, reduction="none")
    return (pred_a - a).pow(2).mean(1)


def gather_transitions(batch: Transitions, idx: torch.Tensor, method: str) -> tuple[torch.Tensor, ...]:
    """Observations, successors and actions at flat indices ``idx``."""
    if batch.actions is None:
        raise ValueError(f"{method} needs the actions of the transitions")
    obs = batch.obs.reshape(-1, *batch.obs.shape[2:])[idx]
    actions = batch.actions.reshape(len(batch), *batch.actions.shape[2:])[idx]
    return obs, batch.gather_next(idx), actions


class InverseDynamics(nn.Module):
    """ICM's encoder and inverse model without its forward model: the action-controlled
    features E3B and NGU read."""

    def __init__(self, shape: tuple[int, ...], act_dim: int, feature_dim: int, encoder_hidden: list[int],
                 hidden: list[int], pixels: bool) -> None:
        super().__init__()
        self.encoder = feature_encoder(shape, pixels, feature_dim, encoder_hidden)
        self.feature_dim = self.encoder.out_dim
        self.inverse = mlp(2 * self.feature_dim, hidden, act_dim)

    def features(self, obs: torch.Tensor, device: torch.device) -> torch.Tensor:
        """``[B, D]`` fp32 features of ``[B, ...]`` observations, in chunks."""
        outs = [self.encoder(part.to(device)).float() for part in obs.split(CHUNK)]
        return torch.cat(outs) if outs else torch.zeros(0, self.feature_dim, device=device)

    def fit(self, method: IntrinsicReward, optimizer: torch.optim.Optimizer, actions: ActionCoding,
            batch: Transitions, rng: np.random.Generator, epochs: int, num_minibatches: int) -> float | None:
        """Train on the inverse loss over ``epochs`` shuffled passes of ``batch`` under
        ``method``'s precision; the mean loss (None: no step)."""
        losses = []
        for _ in range(epochs):
            order = torch.from_numpy(rng.permutation(len(batch)))
            for idx in torch.chunk(order, num_minibatches):
                obs, nxt, a = gather_transitions(batch, idx, method.name)
                with method.amp():
                    phi = self.encoder(torch.cat([obs, nxt]).to(method.device))
                    pred = fp32_out(self.inverse, torch.cat([phi[:len(idx)], phi[len(idx):]], dim=1))
                loss = inverse_loss(actions, pred, actions.read(a)).mean()
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                losses.append(loss.detach())
        return float(torch.stack(losses).mean()) if losses else None


class ICMNet(nn.Module):
    def __init__(self, shape: tuple[int, ...], act_dim: int, cfg: ICMConfig, pixels: bool) -> None:
        super().__init__()
        self.encoder = feature_encoder(shape, pixels, cfg.feature_dim, cfg.encoder_hidden,
                                       identity=cfg.encoder == "identity")
        d = self.encoder.out_dim
        self.feature_dim = d
        self.inverse = mlp(2 * d, cfg.hidden, act_dim)
        self.forward_model = mlp(d + act_dim, cfg.hidden, d)


class ICM(IntrinsicReward):
    name = "icm"
    description = "Intrinsic Curiosity Module (Pathak et al. 2017): forward-model error in a learned feature space"
    warm_keys = ("net",)
    config_class = ICMConfig
    needs_warmup = False
    episodic = False

    def __init__(
        self,
        obs_space: gym.Space,
        action_space: gym.Space,
        num_envs: int,
        cfg: ICMConfig,
        pixels: bool = False,
        *,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(obs_space, action_space, num_envs, cfg, pixels)
        self.device = torch.device(device)
        self.actions = ActionCoding(action_space, self.device, "ICM")
        self.net = ICMNet(tuple(obs_space.shape), self.actions.dim, cfg, pixels).to(self.device)
        self.optimizer = make_optimizer(cfg.optimizer, self.net.parameters(), lr=cfg.lr, eps=1e-8)
        self.rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, ()).item()))

    # -- pieces ---------------------------------------------------------------------------

    def _losses(
        self, obs: torch.Tensor, next_obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-sample inverse and forward losses, ``[B]`` each."""
        B = obs.shape[0]
        with self.amp():
            phi = self.net.encoder(torch.cat([obs, next_obs]).to(self.device))
            return self._heads(phi[:B], phi[B:], actions)

    def _heads(
        self, phi_s: torch.Tensor, phi_next: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # Under bf16 autocast the heads' last layers run in fp32 (fp32_out) and the forward
        # error is taken against fp32 features: the bonus is a difference of near-equal numbers.
        a = self.actions.read(actions)
        pred_a = fp32_out(self.net.inverse, torch.cat([phi_s, phi_next], dim=1))
        inv = inverse_loss(self.actions, pred_a, a)
        if not self.cfg.forward_trains_encoder:
            phi_s, phi_next = phi_s.detach(), phi_next.detach()
        phi_hat = fp32_out(self.net.forward_model, torch.cat([phi_s, self.actions.encode(a)], dim=1))
        fwd = 0.5 * (phi_hat - phi_next.float()).pow(2).sum(1)
        return inv, fwd

    def _gather(self, batch: Transitions, idx: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return gather_transitions(batch, idx, "ICM")

    @torch.no_grad()
    def bonus(
        self, obs: torch.Tensor, next_obs: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """Bonus of ``[B]`` transitions: ``eta / 2 * ||phi_hat(s') - phi(s')||^2``."""
        return self.cfg.eta * self._losses(obs, next_obs, actions)[1]

    # -- the interface --------------------------------------------------------------------

    def compute(self, batch: Transitions) -> torch.Tensor:
        chunks = torch.arange(len(batch)).split(CHUNK)
        bonus = torch.cat([self.bonus(*self._gather(batch, idx)) for idx in chunks])
        return bonus.view(batch.num_steps, batch.num_envs).to(batch.obs.device)

    def score(self, batch: Transitions) -> tuple[Bonus, dict[str, float]]:
        """With one pass over the whole rollout (``epochs`` = ``num_minibatches`` = 1, as on
        ViZDoom), the bonus and the update share one forward pass, and each of the rollout's
        ``T + 1`` frames (and each episode's final one) is encoded once instead of once as
        ``s`` and once as ``s'``: a third of the convolutions of compute-then-update, with
        the same bonus (the model before its step) and the same step, up to rounding."""
        cfg = self.cfg
        if cfg.epochs != 1 or cfg.num_minibatches != 1 or batch.successors is None:
            return super().score(batch)
        if batch.actions is None:
            raise ValueError("ICM needs the actions of the transitions")
        T, N = batch.num_steps, batch.num_envs
        frames = torch.cat([batch.obs, batch.successors[-1:]]).to(self.device)
        actions = batch.actions.reshape(T * N, *batch.actions.shape[2:])
        with self.amp():
            phi = self.net.encoder(frames.reshape(-1, *frames.shape[2:])).view(T + 1, N, -1)
            phi_s, phi_next = phi[:T].reshape(T * N, -1), phi[1:].reshape(T * N, -1)
            if batch.finals:
                idx = torch.tensor([t * N + i for t, i in batch.finals], device=self.device)
                phi_f = self.net.encoder(torch.stack(list(batch.finals.values())).to(self.device))
                phi_next = phi_next.index_copy(0, idx, phi_f.to(phi_next.dtype))
            inv, fwd = self._heads(phi_s, phi_next, actions)
        bonus = (cfg.eta * fwd.detach()).view(T, N).to(batch.obs.device)
        metrics = self._step(inv.mean(), fwd.mean())
        return Bonus(bonus), {"icm/inverse_loss": metrics[0], "icm/forward_loss": metrics[1]}

    def _step(self, inv: torch.Tensor, fwd: torch.Tensor) -> tuple[float, float]:
        # A head whose weight is zero gets no gradient at all (rather than a zero one), so
        # Adam leaves its parameters exactly as they are.
        terms = []
        if self.cfg.beta < 1:
            terms.append((1 - self.cfg.beta) * inv)
        if self.cfg.beta > 0:
            terms.append(self.cfg.beta * fwd)
        loss = torch.stack(terms).sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(inv.detach()), float(fwd.detach())

    def update(self, batch: Transitions) -> dict[str, float]:
        cfg = self.cfg
        B = len(batch)
        inv_losses, fwd_losses = [], []
        for _ in range(cfg.epochs):
            order = torch.from_numpy(self.rng.permutation(B))
            for idx in torch.chunk(order, cfg.num_minibatches):
                inv, fwd = self._losses(*self._gather(batch, idx))
                i, f = self._step(inv.mean(), fwd.mean())
                inv_losses.append(i)
                fwd_losses.append(f)
        return {"icm/inverse_loss": float(np.mean(inv_losses)), "icm/forward_loss": float(np.mean(fwd_losses))}

    def state_dict(self) -> dict[str, Any]:
        return {
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = state["rng"]
