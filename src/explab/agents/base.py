"""The learner protocol, and the actor-critic base that PPO and A2C share.

A learner acts (``act`` for training, ``predict`` for evaluation and users), turns a filled
:class:`~explab.core.rollout.RolloutBuffer` into an update (``learn``), and saves itself. The
trainer owns the one collection loop (``Trainer.collect``): on-policy learners learn from each
rollout through GAE; off-policy ones (DQN) move each collected segment into their replay
buffer and train from that. Learners register in :data:`explab.registry.LEARNERS` with a
config dataclass of their own, which becomes the config section named after them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from explab.agents.policy import ActorCritic, State
from explab.core.advantage import gae
from explab.core.precision import FP32, Precision
from explab.core.rollout import RolloutBuffer
from explab.errors import ExplabError

if TYPE_CHECKING:
    from explab.config import Config

Extras = dict[str, torch.Tensor]


class Learner(ABC):
    name: ClassVar[str]
    config_class: ClassVar[type | None] = None
    description: ClassVar[str] = ""
    #: The entries of ``state_dict()`` that are weights, which a warm start (``init_from``)
    #: copies into a new run; optimisers, RNGs and counters stay fresh. None: undeclared, and
    #: a warm start refuses this learner rather than guess.
    warm_keys: ClassVar[tuple[str, ...] | None] = None
    #: An on-policy actor-critic with the :class:`ActorCritic` policy (what
    #: :class:`ActorCriticLearner` is): ``model.separate_critic``, ``model.freeze_actor_layers``
    #: and ``normalize_reward`` apply to it. ``explab.config.assemble`` reads this, importing no learner.
    actor_critic: ClassVar[bool] = False
    #: the context of the gradient passes: fp32 until the trainer gives the run's ``precision``
    amp: Precision = FP32

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Config, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        self.obs_space, self.action_space = obs_space, action_space
        self.cfg = cfg
        self.pixels = pixels
        self.use_intrinsic = use_intrinsic
        self.int_episodic = int_episodic
        self.device = torch.device(cfg.device)

    @property
    def section(self) -> Any:
        """This learner's own config section."""
        return getattr(self.cfg, self.name)

    @property
    def num_steps(self) -> int:
        """Steps per environment in one collected segment (a rollout, for on-policy learners)."""
        return int(self.section.num_steps)

    def initial_state(self, batch: int) -> State:
        return None

    def check_obs(self, obs: torch.Tensor) -> None:
        """One line naming the expected and the received shape, where a network would fail
        deep inside (a plain env's observation, not the view the run was trained on)."""
        want = tuple(self.obs_space.shape or ())
        if tuple(obs.shape[1:]) != want:
            raise ExplabError(
                f"predict: this policy takes observations of shape {want}, one or a batch "
                f"[N, {', '.join(map(str, want))}], got {tuple(obs.shape)}. Step the env it was "
                "trained on, explab.make_env(run) (README: a plain Gymnasium env)"
            )

    @abstractmethod
    def act(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, Extras, State]:
        """Training actions for N envs, what to store beside them in the rollout
        (buffer field -> ``[N]`` tensor), and the next recurrent state."""

    @abstractmethod
    def predict(self, obs: torch.Tensor, starts: torch.Tensor, state: State,
                deterministic: bool = False) -> tuple[torch.Tensor, State]:
        """Actions for evaluation and for users."""

    @abstractmethod
    def env_action(self, action: torch.Tensor) -> np.ndarray:
        """What the vector env takes for ``action`` (Box samples clipped to the bounds)."""

    def final_values(self, obs: torch.Tensor, state: State) -> torch.Tensor | None:
        """V_ext of truncated episodes' final observations, if this learner bootstraps them
        from the rollout (None: it does not need them)."""
        return None

    @abstractmethod
    def learn(self, buf: RolloutBuffer, last_obs: torch.Tensor, last_starts: torch.Tensor,
              state: State, state0: State, progress: float) -> dict[str, float]:
        """One update from a filled rollout. ``state0`` is the recurrent state the rollout
        began with; ``progress`` the fraction of training done (for schedules)."""

    def parameters(self) -> Iterable[torch.Tensor]:
        """Every trained tensor, checked for NaN/Inf after each update."""
        return []

    @abstractmethod
    def state_dict(self) -> dict[str, Any]: ...

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def two_stream_advantages(learner: ActorCriticLearner, buf: RolloutBuffer, last_ext: torch.Tensor,
                          last_int: torch.Tensor, gae_lambda: float) -> None:
    """``advantage = ext_coef * A_E + int_coef * A_I`` into ``buf``. The extrinsic stream is
    episodic (``gamma`` of the learner); the intrinsic one is non-episodic for RND-like
    bonuses (Burda et al. 2018: it ignores episode ends) and cut at episode ends for methods
    that say they are episodic (Episodic Curiosity)."""
    ic = learner.cfg.intrinsic
    adv_e, buf.returns_ext = gae(
        buf.rewards, buf.values_ext, last_ext, buf.terminated, buf.truncated,
        buf.final_values_ext, learner.section.gamma, gae_lambda,
    )
    buf.advantages = ic.ext_coef * adv_e
    if learner.use_intrinsic:
        never = torch.zeros_like(buf.rewards)
        cut = buf.dones if learner.int_episodic else never
        adv_i, buf.returns_int = gae(
            buf.int_rewards, buf.values_int, last_int, cut, never, never, ic.gamma, gae_lambda,
        )
        buf.advantages = buf.advantages + ic.int_coef * adv_i


class ActorCriticLearner(Learner):
    """The :class:`ActorCritic` policy, its acting, bootstrapping and advantages."""

    warm_keys = ("policy",)
    actor_critic = True

    def __init__(self, obs_space: gym.Space, action_space: gym.Space, cfg: Config, pixels: bool,
                 use_intrinsic: bool, int_episodic: bool = False) -> None:
        super().__init__(obs_space, action_space, cfg, pixels, use_intrinsic, int_episodic)
        self.policy = ActorCritic(obs_space, action_space, cfg.model, pixels).to(self.device)

    def initial_state(self, batch: int) -> State:
        state = self.policy.initial_state(batch)
        return None if state is None else (state[0].to(self.device), state[1].to(self.device))

    def _dev(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(self.device)

    def act(self, obs: torch.Tensor, starts: torch.Tensor, state: State) -> tuple[torch.Tensor, Extras, State]:
        action, logp, v_ext, v_int, state = self.policy.act(self._dev(obs), self._dev(starts), state)
        extras = {"logprobs": logp.cpu(), "values_ext": v_ext.cpu(), "values_int": v_int.cpu()}
        return action.cpu(), extras, state

    def predict(self, obs: torch.Tensor, starts: torch.Tensor, state: State,
                deterministic: bool = False) -> tuple[torch.Tensor, State]:
        self.check_obs(obs)
        action, _, _, _, state = self.policy.act(self._dev(obs), self._dev(starts), state, deterministic)
        return action.cpu(), state

    def env_action(self, action: torch.Tensor) -> np.ndarray:
        return self.policy.env_action(action)

    def final_values(self, obs: torch.Tensor, state: State) -> torch.Tensor:
        v, _ = self.policy.values(self._dev(obs), torch.zeros(len(obs), device=self.device), state)
        return v.cpu()

    def learn(self, buf: RolloutBuffer, last_obs: torch.Tensor, last_starts: torch.Tensor,
              state: State, state0: State, progress: float) -> dict[str, float]:
        with torch.inference_mode():
            last_ext, last_int = self.policy.values(self._dev(last_obs), self._dev(last_starts), state)
        two_stream_advantages(self, buf, last_ext.cpu().clone(), last_int.cpu().clone(), self.gae_lambda)
        if self.section.anneal_lr:
            for optimizer, lr in self.scheduled_optimizers():
                for group in optimizer.param_groups:
                    group["lr"] = lr * (1.0 - progress)
        return self.update(buf.to(self.device), state0)

    def scheduled_optimizers(self) -> list[tuple[torch.optim.Optimizer, float]]:
        """Each optimiser with the learning rate it starts at, which ``anneal_lr`` decays
        linearly to 0 over the run."""
        return [(self.optimizer, self.section.lr)]

    @property
    def gae_lambda(self) -> float:
        return float(self.section.gae_lambda)

    @abstractmethod
    def update(self, buf: RolloutBuffer, state0: State) -> dict[str, float]:
        """Gradient steps on a rollout whose advantages and returns are filled in."""

    def parameters(self) -> Iterable[torch.Tensor]:
        return self.policy.parameters()

    def value_loss(self, v: torch.Tensor, old_v: torch.Tensor, ret: torch.Tensor,
                   clip: float | None) -> torch.Tensor:
        if clip is None:
            return 0.5 * ((v - ret) ** 2).mean()
        clipped = old_v + (v - old_v).clamp(-clip, clip)
        return 0.5 * torch.max((v - ret) ** 2, (clipped - ret) ** 2).mean()
