"""Training: the trainer, evaluation, run directories, checkpoints and exploration metrics."""

from explab.training.trainer import Trainer

__all__ = ["Trainer"]
