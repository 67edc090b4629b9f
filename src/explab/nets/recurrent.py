"""An LSTM core that resets its state at episode starts inside a sequence."""

from __future__ import annotations

import itertools

import torch
from torch import nn


class LSTMCore(nn.Module):
    """Runs ``[T, B, F]`` inputs through an LSTM, zeroing the state of every sequence whose
    ``episode_starts[t]`` is 1 before step t.

    Rather than stepping one time index at a time, it cuts the sequence only at the time
    indices where some sequence restarts and runs each stretch in between as one cuDNN/MKL
    call; in sparse-reward tasks episodes are long, so the stretches are too.
    """

    def __init__(self, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.lstm = nn.LSTM(in_dim, hidden)
        for name, param in self.lstm.named_parameters():
            if "bias" in name:
                nn.init.constant_(param, 0.0)
            elif "weight" in name:
                nn.init.orthogonal_(param, 1.0)

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        zeros = torch.zeros(1, batch, self.hidden)
        return zeros, zeros.clone()

    def forward(
        self,
        x: torch.Tensor,
        episode_starts: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        T = x.shape[0]
        h, c = state
        restarts = torch.nonzero(episode_starts[1:].any(dim=1)).flatten() + 1
        cuts = [0, *restarts.tolist(), T]
        outs = []
        for a, b in itertools.pairwise(cuts):
            keep = (1.0 - episode_starts[a]).view(1, -1, 1)
            h, c = h * keep, c * keep
            out, (h, c) = self.lstm(x[a:b], (h, c))
            outs.append(out)
        return torch.cat(outs, dim=0), (h, c)
