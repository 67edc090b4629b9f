"""The thesis's fixed, untrained CNN as observation preprocessing (``minigrid.features``).

Seed 001 (§3.4.2, Appendix A.1.1) passes every RGB observation through a CNN that is never
trained -- conv 32 channels, kernel 8, stride 4, ReLU; conv 64 channels, kernel 4, stride 2,
ReLU; flatten -- and gives the agents only the flat output. :class:`FrozenFeatures` does that
to a whole vector env's batch in one ``no_grad`` forward pass per step, final observations
included, so learners and bonus models see flat float32 features and build MLPs.

The weights are PyTorch's default conv initialisation drawn from a ``torch.Generator`` seeded
by ``minigrid.features_seed`` (unset: the run's ``seed``), never from the global RNG: the
training envs, the evaluator's envs and a resumed run all build the same network, and
building one does not shift the run's random stream.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import VectorEnv
from torch import nn

from explab.envs.vector import ObsVectorWrapper


class ThesisCNN(nn.Module):
    """Appendix A.1.1's two conv layers and a flatten, ``[N, H, W, 3]`` uint8 -> ``[N, F]``."""

    def __init__(self, shape: tuple[int, int, int], seed: int) -> None:
        super().__init__()
        h, w, c = shape
        if min(h, w) < 8:
            raise ValueError(f"the thesis CNN needs pixels of at least 8 x 8, got {shape}")
        # skip_init builds the layers without drawing from the global RNG; the weights come
        # from our own generator below, with nn.Conv2d's default (reset_parameters) scheme.
        self.net = nn.Sequential(
            nn.utils.skip_init(nn.Conv2d, c, 32, 8, stride=4), nn.ReLU(),
            nn.utils.skip_init(nn.Conv2d, 32, 64, 4, stride=2), nn.ReLU(),
            nn.Flatten(),
        )
        gen = torch.Generator().manual_seed(int(seed))
        with torch.no_grad():
            for conv in (self.net[0], self.net[2]):
                nn.init.kaiming_uniform_(conv.weight, a=math.sqrt(5), generator=gen)
                fan_in = conv.weight[0].numel()
                bound = 1.0 / math.sqrt(fan_in)
                nn.init.uniform_(conv.bias, -bound, bound, generator=gen)
        self.requires_grad_(False)
        self.eval()
        h1, w1 = (h - 8) // 4 + 1, (w - 8) // 4 + 1
        self.out_dim = 64 * ((h1 - 4) // 2 + 1) * ((w1 - 4) // 2 + 1)

    @torch.no_grad()
    def forward(self, pixels: np.ndarray | torch.Tensor) -> torch.Tensor:
        x = torch.as_tensor(pixels).permute(0, 3, 1, 2)
        # One memory layout whatever the input's strides: the convs then take one code path,
        # so an observation's features do not depend on the batch it came in.
        x = x.to(torch.float32, memory_format=torch.contiguous_format).div_(255.0)
        return self.net(x)

    def features(self, pixels: np.ndarray) -> np.ndarray:
        """A numpy batch in, a float32 numpy batch out: what the env wrappers hand on."""
        return self(np.ascontiguousarray(pixels)).numpy()


def feature_space(net: ThesisCNN) -> gym.spaces.Box:
    # ReLU outputs: non-negative, unbounded above.
    return gym.spaces.Box(0.0, np.inf, (net.out_dim,), np.float32)


def _pixel_shape(space: gym.Space) -> tuple[int, int, int]:
    if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 3 and space.shape[2] == 3
            and space.dtype == np.uint8):
        raise ValueError(f"the thesis CNN reads uint8 [H, W, 3] pixels, got {space}")
    return tuple(space.shape)  # type: ignore[return-value]


class FrozenFeatures(ObsVectorWrapper):
    """A pixel vector env seen through the frozen :class:`ThesisCNN`: observations and the
    same-step autoreset ``info["final_obs"]`` become ``[F]`` float32 features, in one batched
    forward pass per step. ``call``, ``get_attr`` and ``set_attr`` reach the sub-environments
    unchanged (the probe's ``layout``, the envs' ``state`` for exact resume)."""

    def __init__(self, env: VectorEnv, seed: int) -> None:
        super().__init__(env)
        self.net = ThesisCNN(_pixel_shape(env.single_observation_space), seed)
        self.single_observation_space = feature_space(self.net)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, env.num_envs
        )

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.net.features(obs), info

    def step(self, actions: Any):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        if "final_obs" not in info:
            return self.net.features(obs), reward, terminated, truncated, info
        final = info["final_obs"]
        mask = info.get("_final_obs")
        mask = np.array([f is not None for f in final]) if mask is None else np.asarray(mask, bool)
        idx = np.flatnonzero(mask)
        n = len(obs)
        # The step's observations and its final ones go through the network together.
        batch = np.concatenate([obs, np.stack([np.asarray(final[i]) for i in idx])]) if len(idx) else obs
        out = self.net.features(batch)
        new = np.full(len(final), None, dtype=object)
        for k, i in enumerate(idx):
            new[i] = out[n + k]
        info = {**info, "final_obs": new}
        return out[:n], reward, terminated, truncated, info


class FrozenFeaturesObs(gym.ObservationWrapper):
    """One env seen through the same network, for watching a trained policy
    (``Suite.make_env``): it must see what the vector envs gave it in training."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        super().__init__(env)
        self.net = ThesisCNN(_pixel_shape(env.observation_space), seed)
        self.observation_space = feature_space(self.net)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.net.features(np.asarray(observation)[None])[0]


def features_seed(cfg: Any) -> int:
    """The seed of a run's feature network: ``minigrid.features_seed``, else ``seed``."""
    seed = cfg.minigrid.features_seed
    return int(cfg.seed if seed is None else seed)
