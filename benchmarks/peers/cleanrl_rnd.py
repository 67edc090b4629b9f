"""A reference PPO + RND in CleanRL's single-file style, on Gymnasium MiniGrid.

The benchmark ``benchmarks/peers/peers.py`` times it against explab's PPO + RND. It follows the logic
of CleanRL's ``ppo_rnd_envpool.py`` (Huang et al., written anew here, not copied), adapted to
MiniGrid:

- environments: ``gymnasium.vector.SyncVectorEnv`` over ``explab.envs.minigrid.make_minigrid``
  (same wrappers and fixed layout seed as explab), each wrapped in
  ``RecordEpisodeStatistics`` as CleanRL's Gymnasium scripts do; with ``backend="envpool"``,
  envpool's C++ MiniGrid (the envs CleanRL's script is written for) through explab's vector
  env;
- network: explab's own encoder (``GridCNN`` for symbolic views, ``PixelCNN`` for pixels)
  with a linear actor and two linear value heads (extrinsic, intrinsic), as explab's
  ``ActorCritic``; RND target and predictor are explab's ``RNDNet`` for that observation, so
  every network has exactly explab's architecture;
- the per-step loop as CleanRL writes it: numpy observations become float32 tensors each step
  (``torch.Tensor(next_obs)``), ``agent.get_value`` and then ``agent.get_action_and_value``
  (two forward passes, as in CleanRL), ``action.cpu().numpy()`` to the envs, and the RND bonus
  of the next observation computed per step from a numpy ``RunningMeanStd`` (outside
  ``no_grad``, as in CleanRL);
- after the rollout: the reward forward filter (a discounted sum of intrinsic rewards; here
  taken through time, per environment, as Burda et al. define it -- CleanRL's loop over
  ``.T`` mixes environments, its issue 360; the cost is the same), the intrinsic reward
  divided by the running std of that sum, episodic extrinsic and non-episodic intrinsic GAE,
  ``advantage = ext_coef * A_E + int_coef * A_I``, the observation normaliser updated on the
  batch, then ``epochs`` x ``num_minibatches`` minibatches, each one loss (clipped PPO +
  both value losses + entropy + RND predictor loss on a random ``update_proportion`` of the
  minibatch) through one Adam over the agent and the predictor.

``lean=True`` drops CleanRL's two avoidable costs (the second forward pass per step and the
bonus forward with autograd on); the default is CleanRL as written.

Standalone::

    python benchmarks/peers/cleanrl_rnd.py --env MiniGrid-MultiRoom-N6-v0 --obs symbolic --steps 20480
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions.categorical import Categorical

from explab.intrinsic.rnd import RNDNet
from explab.nets.encoders import build_encoder, layer_init


@dataclass
class Args:
    env_id: str = "MiniGrid-MultiRoom-N6-v0"
    obs: str = "symbolic"
    layout_seed: int | None = 1
    seed: int = 0
    num_envs: int = 8
    num_steps: int = 128
    learning_rate: float = 1e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 4
    update_epochs: int = 4
    norm_adv: bool = True
    clip_coef: float = 0.2
    clip_vloss: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    # RND: explab's networks (intrinsic.rnd.hidden, embed_dim), and the coefficients, warm-up
    # and update proportion that benchmarks/peers/peers.py pins on explab's side (explab's defaults
    # until its intrinsic section was split out; unset, explab now takes ext_coef 2, a warm-up
    # of 50 rollouts and update_proportion min(1, 32 / num_envs))
    update_proportion: float = 0.25
    int_coef: float = 1.0
    ext_coef: float = 1.0
    int_gamma: float = 0.99
    rnd_hidden: tuple[int, ...] = (256, 256)
    rnd_embed: int = 128
    obs_norm_init_steps: int = 64  # random steps per env, as explab's intrinsic.warmup_steps
    hidden: tuple[int, ...] = (64, 64)
    encoder: str = "auto"  # explab's model.encoder: auto, mlp, grid_cnn, pixel_cnn
    # "envpool": the envs CleanRL's script is written for (envpool's C++ MiniGrid, through
    # explab's vector env, which masks envpool's auto-reset step; pixels from explab's atlas)
    backend: str = "gymnasium"
    total_updates: int = 10**9  # for the learning-rate annealing only
    lean: bool = False

    @property
    def pixels(self) -> bool:
        return self.obs in ("rgb", "full_rgb")

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches


def make_env(args: Args):
    from explab.envs.minigrid import make_minigrid

    def thunk() -> gym.Env:
        env = make_minigrid(args.env_id, obs=args.obs, layout_seed=args.layout_seed)
        return gym.wrappers.RecordEpisodeStatistics(env)

    return thunk


def make_envs(args: Args) -> gym.vector.VectorEnv:
    if args.backend == "envpool":
        from explab.config import Config
        from explab.envs import make_vector_env

        cfg = Config.for_env(id=f"minigrid:{args.env_id}", obs=args.obs, num_envs=args.num_envs,
                             layout_seed=args.layout_seed, backend="envpool", render="atlas")
        return gym.wrappers.vector.RecordEpisodeStatistics(make_vector_env(cfg))
    if args.backend != "gymnasium":
        raise ValueError(f"unknown backend {args.backend!r}; choices: gymnasium, envpool")
    return gym.vector.SyncVectorEnv([make_env(args) for _ in range(args.num_envs)])


class RunningMeanStd:
    """Gym's numpy running mean and variance (float64), as CleanRL imports it."""

    def __init__(self, epsilon: float = 1e-4, shape: tuple[int, ...] = ()) -> None:
        self.mean = np.zeros(shape, "float64")
        self.var = np.ones(shape, "float64")
        self.count = epsilon

    def update(self, x: np.ndarray) -> None:
        self.update_from_moments(np.mean(x, axis=0), np.var(x, axis=0), x.shape[0])

    def update_from_moments(self, batch_mean, batch_var, batch_count) -> None:
        delta = batch_mean - self.mean
        tot = self.count + batch_count
        self.mean = self.mean + delta * batch_count / tot
        m2 = self.var * self.count + batch_var * batch_count + np.square(delta) * self.count * batch_count / tot
        self.var = m2 / tot
        self.count = tot


class RewardForwardFilter:
    def __init__(self, gamma: float) -> None:
        self.rewems = None
        self.gamma = gamma

    def update(self, rews: np.ndarray) -> np.ndarray:
        self.rewems = rews if self.rewems is None else self.rewems * self.gamma + rews
        return self.rewems


class Agent(nn.Module):
    def __init__(self, envs: gym.vector.VectorEnv, args: Args) -> None:
        super().__init__()
        shape = tuple(envs.single_observation_space.shape)
        self.network = build_encoder(args.encoder, shape, list(args.hidden), args.pixels)
        feat = self.network.out_dim
        self.actor = layer_init(nn.Linear(feat, int(envs.single_action_space.n)), gain=0.01)
        self.critic_ext = layer_init(nn.Linear(feat, 1), gain=1.0)
        self.critic_int = layer_init(nn.Linear(feat, 1), gain=1.0)

    def get_action_and_value(self, x, action=None):
        hidden = self.network(x)
        probs = Categorical(logits=self.actor(hidden))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action), probs.entropy(), self.critic_ext(hidden), self.critic_int(hidden)

    def get_value(self, x):
        hidden = self.network(x)
        return self.critic_ext(hidden), self.critic_int(hidden)


class RNDModel(nn.Module):
    def __init__(self, shape: tuple[int, ...], args: Args) -> None:
        super().__init__()
        hidden, out = list(args.rnd_hidden), args.rnd_embed
        self.predictor = RNDNet(shape, hidden, out, predictor=True, pixels=args.pixels)
        self.target = RNDNet(shape, hidden, out, predictor=False, pixels=args.pixels)
        for param in self.target.parameters():
            param.requires_grad = False

    def forward(self, next_obs):
        return self.predictor(next_obs), self.target(next_obs)


class CleanRLPPORND:
    """CleanRL's script, cut at its update loop: ``__init__`` is everything above
    ``for update in ...``, ``obs_norm_init`` the random-step normaliser warm-up, and
    ``update`` one iteration of the loop (rollout + learning)."""

    def __init__(self, args: Args) -> None:
        self.args = args
        np.random.seed(args.seed)
        torch.manual_seed(args.seed)
        self.device = device = torch.device("cpu")
        self.envs = envs = make_envs(args)
        assert isinstance(envs.single_action_space, gym.spaces.Discrete)
        shape = tuple(envs.single_observation_space.shape)

        self.agent = Agent(envs, args).to(device)
        self.rnd_model = RNDModel(shape, args).to(device)
        self.combined_parameters = list(self.agent.parameters()) + list(self.rnd_model.predictor.parameters())
        self.optimizer = torch.optim.Adam(self.combined_parameters, lr=args.learning_rate, eps=1e-5)
        self.reward_rms = RunningMeanStd()
        self.obs_rms = RunningMeanStd(shape=shape)
        self.discounted_reward = RewardForwardFilter(args.int_gamma)

        T, N = args.num_steps, args.num_envs
        self.obs = torch.zeros((T, N) + shape).to(device)
        self.actions = torch.zeros((T, N) + envs.single_action_space.shape).to(device)
        self.logprobs = torch.zeros((T, N)).to(device)
        self.rewards = torch.zeros((T, N)).to(device)
        self.curiosity_rewards = torch.zeros((T, N)).to(device)
        self.dones = torch.zeros((T, N)).to(device)
        self.ext_values = torch.zeros((T, N)).to(device)
        self.int_values = torch.zeros((T, N)).to(device)
        self.episode_returns: list[float] = []

        self.global_step = 0
        self.update_idx = 0
        next_obs, _ = envs.reset(seed=args.seed)
        self.next_obs = torch.Tensor(next_obs).to(device)
        self.next_done = torch.zeros(N).to(device)

    def obs_norm_init(self) -> None:
        args, envs = self.args, self.envs
        next_ob = []
        for _ in range(args.obs_norm_init_steps):
            acs = np.random.randint(0, envs.single_action_space.n, size=(args.num_envs,))
            s, _, _, _, _ = envs.step(acs)
            next_ob += list(s)
            if len(next_ob) % (args.num_steps * args.num_envs) == 0:
                self.obs_rms.update(np.stack(next_ob))
                next_ob = []
        if next_ob:
            self.obs_rms.update(np.stack(next_ob))

    def update(self) -> None:
        args, device, agent, rnd_model = self.args, self.device, self.agent, self.rnd_model
        envs, optimizer, obs_rms = self.envs, self.optimizer, self.obs_rms
        obs, actions, logprobs, rewards = self.obs, self.actions, self.logprobs, self.rewards
        curiosity_rewards, dones = self.curiosity_rewards, self.dones
        ext_values, int_values = self.ext_values, self.int_values
        next_obs, next_done = self.next_obs, self.next_done

        self.update_idx += 1
        if args.anneal_lr:
            frac = 1.0 - (self.update_idx - 1.0) / args.total_updates
            optimizer.param_groups[0]["lr"] = frac * args.learning_rate

        for step in range(args.num_steps):
            self.global_step += args.num_envs
            obs[step] = next_obs
            dones[step] = next_done

            with torch.no_grad():
                if args.lean:
                    action, logprob, _, value_ext, value_int = agent.get_action_and_value(obs[step])
                else:
                    value_ext, value_int = agent.get_value(obs[step])
                    action, logprob, _, _, _ = agent.get_action_and_value(obs[step])
                ext_values[step], int_values[step] = value_ext.flatten(), value_int.flatten()
            actions[step] = action
            logprobs[step] = logprob

            next_obs, reward, terminations, truncations, infos = envs.step(action.cpu().numpy())
            done = np.logical_or(terminations, truncations)
            rewards[step] = torch.tensor(reward).to(device).view(-1)
            next_obs, next_done = torch.Tensor(next_obs).to(device), torch.Tensor(done).to(device)
            rnd_next_obs = (
                (next_obs - torch.from_numpy(obs_rms.mean).to(device))
                / torch.sqrt(torch.from_numpy(obs_rms.var).to(device))
            ).clip(-5, 5).float()
            if args.lean:
                with torch.no_grad():
                    predict_next_feature, target_next_feature = rnd_model(rnd_next_obs)
            else:
                target_next_feature = rnd_model.target(rnd_next_obs)
                predict_next_feature = rnd_model.predictor(rnd_next_obs)
            curiosity_rewards[step] = ((target_next_feature - predict_next_feature).pow(2).sum(1) / 2).data
            if "episode" in infos:
                for idx in np.flatnonzero(infos["_episode"]):
                    self.episode_returns.append(float(infos["episode"]["r"][idx]))
        self.next_obs, self.next_done = next_obs, next_done

        curiosity_reward_per_env = np.array(
            [self.discounted_reward.update(reward_per_step) for reward_per_step in curiosity_rewards.cpu().data.numpy()]
        )
        mean, std, count = (
            np.mean(curiosity_reward_per_env),
            np.std(curiosity_reward_per_env),
            curiosity_reward_per_env.size,
        )
        self.reward_rms.update_from_moments(mean, std**2, count)
        curiosity_rewards /= np.sqrt(self.reward_rms.var)

        with torch.no_grad():
            next_value_ext, next_value_int = agent.get_value(next_obs)
            next_value_ext, next_value_int = next_value_ext.reshape(1, -1), next_value_int.reshape(1, -1)
            ext_advantages = torch.zeros_like(rewards, device=device)
            int_advantages = torch.zeros_like(curiosity_rewards, device=device)
            ext_lastgaelam = 0
            int_lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    ext_nextnonterminal = 1.0 - next_done
                    int_nextnonterminal = 1.0
                    ext_nextvalues = next_value_ext
                    int_nextvalues = next_value_int
                else:
                    ext_nextnonterminal = 1.0 - dones[t + 1]
                    int_nextnonterminal = 1.0
                    ext_nextvalues = ext_values[t + 1]
                    int_nextvalues = int_values[t + 1]
                ext_delta = rewards[t] + args.gamma * ext_nextvalues * ext_nextnonterminal - ext_values[t]
                int_delta = curiosity_rewards[t] + args.int_gamma * int_nextvalues * int_nextnonterminal - int_values[t]
                ext_advantages[t] = ext_lastgaelam = (
                    ext_delta + args.gamma * args.gae_lambda * ext_nextnonterminal * ext_lastgaelam
                )
                int_advantages[t] = int_lastgaelam = (
                    int_delta + args.int_gamma * args.gae_lambda * int_nextnonterminal * int_lastgaelam
                )
            ext_returns = ext_advantages + ext_values
            int_returns = int_advantages + int_values

        shape = envs.single_observation_space.shape
        b_obs = obs.reshape((-1,) + shape)
        b_logprobs = logprobs.reshape(-1)
        b_actions = actions.reshape(-1)
        b_ext_advantages = ext_advantages.reshape(-1)
        b_int_advantages = int_advantages.reshape(-1)
        b_ext_returns = ext_returns.reshape(-1)
        b_int_returns = int_returns.reshape(-1)
        b_ext_values = ext_values.reshape(-1)
        b_advantages = b_int_advantages * args.int_coef + b_ext_advantages * args.ext_coef

        obs_rms.update(b_obs.cpu().numpy())

        b_inds = np.arange(args.batch_size)
        rnd_next_obs = (
            (b_obs - torch.from_numpy(obs_rms.mean).to(device)) / torch.sqrt(torch.from_numpy(obs_rms.var).to(device))
        ).clip(-5, 5).float()

        clipfracs = []
        for _epoch in range(args.update_epochs):
            np.random.shuffle(b_inds)
            for start in range(0, args.batch_size, args.minibatch_size):
                end = start + args.minibatch_size
                mb_inds = b_inds[start:end]

                predict_next_state_feature, target_next_state_feature = rnd_model(rnd_next_obs[mb_inds])
                forward_loss = F.mse_loss(
                    predict_next_state_feature, target_next_state_feature.detach(), reduction="none"
                ).mean(-1)
                mask = torch.rand(len(forward_loss), device=device)
                mask = (mask < args.update_proportion).type(torch.FloatTensor).to(device)
                forward_loss = (forward_loss * mask).sum() / torch.max(
                    mask.sum(), torch.tensor([1], device=device, dtype=torch.float32)
                )
                _, newlogprob, entropy, new_ext_values, new_int_values = agent.get_action_and_value(
                    b_obs[mb_inds], b_actions.long()[mb_inds]
                )
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > args.clip_coef).float().mean().item()]

                mb_advantages = b_advantages[mb_inds]
                if args.norm_adv:
                    mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                new_ext_values, new_int_values = new_ext_values.view(-1), new_int_values.view(-1)
                if args.clip_vloss:
                    ext_v_loss_unclipped = (new_ext_values - b_ext_returns[mb_inds]) ** 2
                    ext_v_clipped = b_ext_values[mb_inds] + torch.clamp(
                        new_ext_values - b_ext_values[mb_inds], -args.clip_coef, args.clip_coef
                    )
                    ext_v_loss_clipped = (ext_v_clipped - b_ext_returns[mb_inds]) ** 2
                    ext_v_loss = 0.5 * torch.max(ext_v_loss_unclipped, ext_v_loss_clipped).mean()
                else:
                    ext_v_loss = 0.5 * ((new_ext_values - b_ext_returns[mb_inds]) ** 2).mean()
                int_v_loss = 0.5 * ((new_int_values - b_int_returns[mb_inds]) ** 2).mean()
                v_loss = ext_v_loss + int_v_loss
                entropy_loss = entropy.mean()
                loss = pg_loss - args.ent_coef * entropy_loss + v_loss * args.vf_coef + forward_loss

                optimizer.zero_grad()
                loss.backward()
                if args.max_grad_norm:
                    nn.utils.clip_grad_norm_(self.combined_parameters, args.max_grad_norm)
                optimizer.step()

        # What CleanRL hands its SummaryWriter each update (the scalars, not the writing).
        self.last_stats = {
            "losses/value_loss": v_loss.item(),
            "losses/policy_loss": pg_loss.item(),
            "losses/entropy": entropy_loss.item(),
            "losses/fwd_loss": forward_loss.item(),
            "losses/approx_kl": approx_kl.item(),
            "losses/clipfrac": float(np.mean(clipfracs)),
        }

    def close(self) -> None:
        self.envs.close()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="CleanRL-style PPO + RND on MiniGrid (reference)")
    p.add_argument("--env", default=Args.env_id)
    p.add_argument("--obs", default="symbolic", choices=("symbolic", "rgb", "full", "full_rgb"))
    p.add_argument("--steps", type=int, default=20_480)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--lean", action="store_true")
    p.add_argument("--backend", default="gymnasium", choices=("gymnasium", "envpool"))
    p.add_argument("--encoder", default="auto", choices=("auto", "mlp", "grid_cnn", "pixel_cnn"))
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    args = Args(env_id=a.env.split(":", 1)[-1], obs=a.obs, num_envs=a.num_envs, lean=a.lean,
                backend=a.backend, encoder=a.encoder)
    args.total_updates = max(1, a.steps // args.batch_size)
    run = CleanRLPPORND(args)
    run.obs_norm_init()
    t0 = time.perf_counter()
    for _ in range(args.total_updates):
        run.update()
        print(f"global_step={run.global_step} SPS={int(run.global_step / (time.perf_counter() - t0))} "
              f"fwd_loss={run.last_stats['losses/fwd_loss']:.4f}")
    run.close()


if __name__ == "__main__":
    main()

