"""Learners: actor-critic policies and the PPO update."""

from explab.agents.policy import ActorCritic
from explab.agents.ppo import PPO

ALGORITHMS = ("ppo",)

__all__ = ["ALGORITHMS", "PPO", "ActorCritic"]
