"""Observation encoders: an MLP for flat inputs, a small CNN for symbolic grids, the
thesis's pixel CNN (Appendix A.1.1: 32 and 64 channels, kernels 8 and 4, strides 4 and 2),
and the "universe" CNN of the A3C agents that ICM and SGEM were measured with on ViZDoom."""

from __future__ import annotations

import math

import torch
from torch import nn


def layer_init(layer: nn.Module, gain: float = math.sqrt(2), bias: float = 0.0) -> nn.Module:
    """Orthogonal init, the usual choice for PPO (Engstrom et al. 2020)."""
    if isinstance(layer, (nn.Linear, nn.Conv2d)):
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.constant_(layer.bias, bias)
    return layer


def mlp(in_dim: int, hidden: list[int], out_dim: int | None = None, act: type = nn.ReLU) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [layer_init(nn.Linear(d, h)), act()]
        d = h
    if out_dim is not None:
        layers.append(layer_init(nn.Linear(d, out_dim), gain=1.0))
    return nn.Sequential(*layers)


class FlatEncoder(nn.Module):
    def __init__(self, obs_shape: tuple[int, ...], hidden: list[int]) -> None:
        super().__init__()
        self.net = mlp(math.prod(obs_shape), hidden)
        self.out_dim = hidden[-1] if hidden else math.prod(obs_shape)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.flatten(1).float())


class GridCNN(nn.Module):
    """For MiniGrid's symbolic H x W x 3 view: 2x2 convolutions keep the cell structure."""

    def __init__(self, obs_shape: tuple[int, ...], hidden: list[int]) -> None:
        super().__init__()
        h, w, c = obs_shape
        self.conv = nn.Sequential(
            layer_init(nn.Conv2d(c, 16, 2)), nn.ReLU(),
            layer_init(nn.Conv2d(16, 32, 2)), nn.ReLU(),
            layer_init(nn.Conv2d(32, 64, 2)), nn.ReLU(),
            nn.Flatten(),
        )
        n = 64 * (h - 3) * (w - 3)
        self.head = mlp(n, hidden)
        self.out_dim = hidden[-1] if hidden else n

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.float().permute(0, 3, 1, 2)
        return self.head(self.conv(x))


class PixelCNN(nn.Module):
    """The thesis's CNN on H x W x 3 uint8 pixels, followed by an MLP."""

    def __init__(self, obs_shape: tuple[int, ...], hidden: list[int]) -> None:
        super().__init__()
        h, w, c = obs_shape
        self.conv = nn.Sequential(
            layer_init(nn.Conv2d(c, 32, 8, stride=4)), nn.ReLU(),
            layer_init(nn.Conv2d(32, 64, 4, stride=2)), nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.conv(torch.zeros(1, c, h, w)).shape[1]
        self.head = mlp(n, hidden)
        self.out_dim = hidden[-1] if hidden else n

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.float().permute(0, 3, 1, 2) / 255.0
        return self.head(self.conv(x))


class UniverseConv(nn.Module):
    """Four 3x3 stride-2 convolutions of 32 filters with ELUs, flattened: the head of
    OpenAI's universe-starter-agent A3C, which Pathak et al. (2017) use for the policy and
    ICM's features on 42 x 42 ViZDoom frames (288 features there)."""

    def __init__(self, obs_shape: tuple[int, ...]) -> None:
        super().__init__()
        h, w, c = obs_shape
        layers: list[nn.Module] = []
        for i in range(4):
            layers += [layer_init(nn.Conv2d(c if i == 0 else 32, 32, 3, stride=2, padding=1)), nn.ELU()]
        self.conv = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            self.out_dim = int(self.conv(torch.zeros(1, c, h, w)).shape[1])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.conv(obs.float().permute(0, 3, 1, 2) / 255.0)


class UniverseCNN(nn.Module):
    """:class:`UniverseConv` followed by an MLP (none with ``hidden=[]``, as in the A3C-LSTM
    agents, where the LSTM follows the convolutions directly)."""

    def __init__(self, obs_shape: tuple[int, ...], hidden: list[int]) -> None:
        super().__init__()
        self.conv = UniverseConv(obs_shape)
        self.head = mlp(self.conv.out_dim, hidden)
        self.out_dim = hidden[-1] if hidden else self.conv.out_dim

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.conv(obs))


ENCODERS = ("mlp", "grid_cnn", "pixel_cnn", "universe")


def default_encoder(obs_shape: tuple[int, ...], pixels: bool) -> str:
    """Pixels get the pixel CNN, symbolic grids (of any size) the grid CNN, flat inputs an MLP.
    Whether an observation is pixels is the environment's to say, not its shape's: a 19 x 19
    symbolic grid is not an image."""
    if pixels:
        return "pixel_cnn"
    if len(obs_shape) == 3:
        return "grid_cnn"
    return "mlp"


def build_encoder(
    name: str, obs_shape: tuple[int, ...], hidden: list[int], pixels: bool
) -> nn.Module:
    if name == "auto":
        name = default_encoder(obs_shape, pixels)
    if name == "mlp":
        return FlatEncoder(obs_shape, hidden)
    if name == "grid_cnn":
        if len(obs_shape) != 3 or min(obs_shape[:2]) < 4:
            raise ValueError(f"grid_cnn needs an H x W x C observation with H, W >= 4, got {obs_shape}")
        return GridCNN(obs_shape, hidden)
    if name == "pixel_cnn":
        if len(obs_shape) != 3 or min(obs_shape[:2]) < 16:
            raise ValueError(
                f"pixel_cnn needs H x W x C pixels with H, W >= 16, got {obs_shape}; "
                "use minigrid.obs=rgb, or model.encoder=grid_cnn for symbolic views"
            )
        return PixelCNN(obs_shape, hidden)
    if name == "universe":
        if len(obs_shape) != 3 or min(obs_shape[:2]) < 16:
            raise ValueError(f"universe needs H x W x C pixels with H, W >= 16, got {obs_shape}")
        return UniverseCNN(obs_shape, hidden)
    raise ValueError(f"unknown encoder {name!r}; choices: auto, {', '.join(ENCODERS)}")
