"""Learners: importing this registers the built-in ones (ppo, a2c, dqn, ddpg, random)."""

from explab.agents.a2c import A2C
from explab.agents.base import ActorCriticLearner, Learner
from explab.agents.ddpg import DDPG
from explab.agents.dqn import DQN
from explab.agents.policy import ActorCritic
from explab.agents.ppo import PPO
from explab.agents.random_agent import RandomAgent
from explab.registry import LEARNERS

__all__ = ["A2C", "DDPG", "DQN", "LEARNERS", "PPO", "ActorCritic", "ActorCriticLearner", "Learner", "RandomAgent"]
