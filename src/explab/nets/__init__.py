"""Encoders and recurrent cores, shared by policies and intrinsic-reward models."""

from explab.nets.encoders import build_encoder, layer_init, mlp
from explab.nets.recurrent import LSTMCore

__all__ = ["LSTMCore", "build_encoder", "layer_init", "mlp"]
