"""Micro-benchmarks behind the levers table in docs/performance.md, each A against B in one run.

    python benchmarks/speed/levers.py [--compile]

- categorical sampling: ``torch.distributions.Categorical`` against log-softmax + multinomial;
- the GridCNN forward + backward: NCHW convolutions, channels-last, and the same 2x2
  convolutions as shifted slices + matmul;
- RND compute + update per sample with [256, 256] and [64, 64] layers (``update_proportion``
  0.25);
- GAE over a 128 x 8 rollout: the recursion as a torch loop against explab's (the deltas in one
  vectorised pass, the recursion on numpy rows);
- a PPO minibatch step (forward, loss, backward, grad clip, Adam) at 256 with torch's
  foreach Adam against its fused CPU Adam (explab), for the MLP and the GridCNN policy;
- with ``--compile``: ``torch.compile`` of the policy's training forward against eager
  (compiling takes about 30 s here).

All on one torch thread, in microseconds: the median of 7 alternating rounds per lever (A B,
B A, ...), since the machine's speed drifts; compare within a run.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical

from explab.agents.policy import ActorCritic
from explab.config import ModelConfig
from explab.core.advantage import gae
from explab.core.rollout import Transitions
from explab.intrinsic.rnd import RND, RNDConfig


class Bench:
    """A and B of each lever timed in alternating rounds (A B, B A, ...), the median per
    variant: the machine's speed drifts within minutes, and back-to-back blocks would catch
    the drift as a difference."""

    def __init__(self, rounds: int = 7) -> None:
        self.rounds = rounds
        self.groups: dict[str, list[tuple[str, Callable[[], object], int, float, int]]] = {}

    def add(self, what: str, variant: str, fn: Callable[[], object], n: int, per: float = 1.0,
            warmup: int = 5) -> None:
        """``fn`` timed ``n`` calls at a time, reported in µs per call divided by ``per``."""
        self.groups.setdefault(what, []).append((variant, fn, n, per, warmup))

    def run(self) -> list[tuple[str, str, float]]:
        rows = []
        for what, variants in self.groups.items():
            for _, fn, _, _, warmup in variants:
                for _ in range(warmup):
                    fn()
            samples: list[list[float]] = [[] for _ in variants]
            for r in range(self.rounds):
                order = range(len(variants)) if r % 2 == 0 else reversed(range(len(variants)))
                for i in order:
                    _, fn, n, per, _ = variants[i]
                    t0 = time.perf_counter()
                    for _ in range(n):
                        fn()
                    samples[i].append((time.perf_counter() - t0) / n * 1e6 / per)
            rows += [(what, v[0], float(np.median(x))) for v, x in zip(variants, samples)]
        return rows


class Conv2x2AsMatmul(nn.Module):
    """A 2x2, stride-1 convolution on NHWC input as four shifted slices and one matmul."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.lin = nn.Linear(4 * cin, cout)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        patches = [h[:, :-1, :-1], h[:, :-1, 1:], h[:, 1:, :-1], h[:, 1:, 1:]]
        return self.lin(torch.cat(patches, dim=-1))


def gae_torch_loop(rewards: torch.Tensor, values: torch.Tensor, last_value: torch.Tensor,
                   terminated: torch.Tensor, truncated: torch.Tensor, final_values: torch.Tensor,
                   gamma: float, lam: float) -> torch.Tensor:
    """The same advantages, every step's arithmetic as torch ops on [N] rows (explab's first
    version)."""
    done = torch.clamp(terminated + truncated, max=1.0)
    adv, next_adv = torch.zeros_like(values), torch.zeros_like(last_value)
    for t in reversed(range(rewards.shape[0])):
        next_v = last_value if t == rewards.shape[0] - 1 else values[t + 1]
        bootstrap = (1.0 - done[t]) * next_v + truncated[t] * (1.0 - terminated[t]) * final_values[t]
        delta = rewards[t] + gamma * bootstrap - values[t]
        next_adv = delta + gamma * lam * (1.0 - done[t]) * next_adv
        adv[t] = next_adv
    return adv


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--compile", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    bench = Bench()

    logits = torch.randn(8, 7)

    def with_distribution() -> None:
        d = Categorical(logits=logits)
        d.log_prob(d.sample())

    def by_hand() -> None:
        lsm = torch.log_softmax(logits, -1)
        a = torch.multinomial(lsm.exp(), 1)
        lsm.gather(-1, a)

    bench.add("sample + log-prob, 8 actions", "torch.distributions", with_distribution, 2000)
    bench.add("sample + log-prob, 8 actions", "by hand (explab)", by_hand, 2000)

    B = 256
    x = torch.randn(B, 3, 7, 7)
    convs = nn.Sequential(nn.Conv2d(3, 16, 2), nn.ReLU(), nn.Conv2d(16, 32, 2), nn.ReLU(),
                          nn.Conv2d(32, 64, 2), nn.ReLU(), nn.Flatten())
    as_matmul = nn.Sequential(Conv2x2AsMatmul(3, 16), nn.ReLU(), Conv2x2AsMatmul(16, 32), nn.ReLU(),
                              Conv2x2AsMatmul(32, 64), nn.ReLU(), nn.Flatten())
    x_cl = x.contiguous(memory_format=torch.channels_last)
    convs_cl = nn.Sequential(*[m for m in convs]).to(memory_format=torch.channels_last)
    x_hwc = x.permute(0, 2, 3, 1).contiguous()
    for name, model, inp in (("conv2d NCHW (explab)", convs, x), ("conv2d channels-last", convs_cl, x_cl),
                             ("slices + matmul", as_matmul, x_hwc)):
        bench.add("GridCNN convs fwd+bwd, per sample at 256", name,
                  lambda m=model, i=inp: m(i).sum().backward(), 40, per=B)

    obs_space = gym.spaces.Box(0, 255, (7, 7, 3), np.uint8)
    act_space = gym.spaces.Discrete(7)
    grids = torch.randint(0, 10, (128, 8, 7, 7, 3), dtype=torch.uint8)
    batch = Transitions.from_next_obs(grids, grids)
    for hidden in ([256, 256], [64, 64]):
        # update_proportion 0.25, as the numbers in docs/performance.md were measured (unset,
        # it is now min(1, 32 / num_envs): all of each minibatch at 8 envs).
        rnd = RND(obs_space, act_space, 8, RNDConfig(hidden=hidden, update_proportion=0.25))
        bench.add("RND compute + update, per sample", f"hidden {hidden}",
                  lambda r=rnd: r.score(batch), 5, per=len(batch), warmup=1)

    T, N = 128, 8
    r, v, lv, fv = torch.randn(T, N), torch.randn(T, N), torch.randn(N), torch.randn(T, N)
    term, trunc = (torch.rand(T, N) < 0.05).float(), (torch.rand(T, N) < 0.03).float()
    ref = gae_torch_loop(r, v, lv, term, trunc, fv, 0.99, 0.95)
    assert torch.equal(ref, gae(r, v, lv, term, trunc, fv, 0.99, 0.95)[0])  # the same bits
    bench.add("GAE, 128 x 8 rollout", "torch loop",
              lambda: gae_torch_loop(r, v, lv, term, trunc, fv, 0.99, 0.95), 50)
    bench.add("GAE, 128 x 8 rollout", "vectorised deltas + numpy recursion (explab)",
              lambda: gae(r, v, lv, term, trunc, fv, 0.99, 0.95), 50)

    obs = torch.randint(0, 10, (1, B, 7, 7, 3), dtype=torch.uint8)
    actions = torch.randint(0, 7, (1, B))
    starts = torch.zeros(1, B)
    for encoder in ("mlp", "grid_cnn"):
        for fused in (False, True):
            torch.manual_seed(0)
            pol = ActorCritic(obs_space, act_space, ModelConfig(encoder=encoder), pixels=False)
            opt = torch.optim.Adam(pol.parameters(), lr=1e-4, eps=1e-5, fused=fused or None)

            def step(pol: ActorCritic = pol, opt: torch.optim.Optimizer = opt) -> None:
                logp, ent, v_ext, v_int = pol.evaluate(obs, actions, starts, None)
                loss = -logp.mean() - 0.01 * ent.mean() + v_ext.pow(2).mean() + v_int.pow(2).mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(pol.parameters(), 0.5)
                opt.step()

            bench.add(f"PPO minibatch step at 256, {encoder}, per call",
                      "fused Adam (explab)" if fused else "foreach Adam", step, 100 if encoder == "mlp" else 15,
                      warmup=20)

    if args.compile:
        policy = ActorCritic(obs_space, act_space, ModelConfig(encoder="grid_cnn"), pixels=False)

        def train_step(fn: Callable) -> None:
            logp, ent, v_ext, v_int = fn(obs, actions, starts, None)
            (logp.mean() + ent.mean() + v_ext.mean() + v_int.mean()).backward()

        bench.add("policy fwd+bwd, per sample at 256", "eager (explab)",
                  lambda: train_step(policy.evaluate), 40, per=B)
        compiled = torch.compile(policy.evaluate)
        t0 = time.perf_counter()
        train_step(compiled)
        print(f"torch.compile took {time.perf_counter() - t0:.1f} s")
        bench.add("policy fwd+bwd, per sample at 256", "torch.compile",
                  lambda: train_step(compiled), 40, per=B)

    print("| what | variant | µs |")
    print("|---|---|---:|")
    for what, variant, us in bench.run():
        print(f"| {what} | {variant} | {us:.1f} |")


if __name__ == "__main__":
    main()
