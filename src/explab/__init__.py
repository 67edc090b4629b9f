"""explab: curiosity-driven exploration for sparse-reward, partially observable RL."""

__version__ = "0.1.0"
