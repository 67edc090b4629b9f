"""bf16 autocast against fp32 on the learner's pass alone (issue 42's table, reproduced):

    python benchmarks/speed/bf16_kernels.py [--reps 7] [--threads 1]

The universe conv stack + LSTM 256 + a head, forward, backward and an RMSprop step on 320
frames (one A2C update of 16 envs x 20 steps), at 42x42x1 and 84x84x3; and acting, forward
only on 16 frames. Each case alternates fp32 and bf16 ``--reps`` times and keeps the minimum
of each, so a busy core slows both alike.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import torch
from torch import nn

from explab.core.precision import bf16_supported, fp32_out
from explab.nets.encoders import UniverseConv
from explab.nets.recurrent import LSTMCore


class Net(nn.Module):
    def __init__(self, shape: tuple[int, int, int]) -> None:
        super().__init__()
        self.enc = UniverseConv(shape)
        self.core = LSTMCore(self.enc.out_dim, 256)
        self.head = nn.Linear(256, 5)

    def forward(self, obs: torch.Tensor, T: int) -> torch.Tensor:
        feat = self.enc(obs).view(T, -1, self.enc.out_dim)
        B = feat.shape[1]
        out, _ = self.core(feat, torch.zeros(T, B), self.core.initial_state(B))
        return fp32_out(self.head, out)


def time_case(shape: tuple[int, int, int], T: int, B: int, learn: bool, reps: int) -> tuple[float, float]:
    torch.manual_seed(0)
    net = Net(shape)
    opt = torch.optim.RMSprop(net.parameters(), lr=7e-4, alpha=0.99, eps=1e-5)
    obs = torch.randint(0, 255, (T * B, *shape), dtype=torch.uint8)

    def once(bf16: bool) -> float:
        ctx = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
        t = time.perf_counter()
        if learn:
            with ctx:
                out = net(obs, T)
            loss = out.float().pow(2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        else:
            with torch.inference_mode(), ctx:
                net(obs, T)
        return time.perf_counter() - t

    once(False), once(True)  # warm oneDNN's kernels for both
    fp32, bf16 = [], []
    for _ in range(reps):
        fp32.append(once(False))
        bf16.append(once(True))
    return min(fp32) * 1e3, min(bf16) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"bf16 units: {bf16_supported('cpu')}; torch {torch.__version__}, {args.threads} thread(s), "
          f"min of {args.reps} alternating runs")
    print("| pass | frames | fp32 ms | bf16 ms | speed-up |\n|---|---|---:|---:|---:|")
    for shape in ((42, 42, 1), (84, 84, 3)):
        for learn, T, B in ((True, 20, 16), (False, 1, 16)):
            f, b = time_case(shape, T, B, learn, args.reps)
            what = "learn, 320 frames" if learn else "act, 16 frames"
            print(f"| {what} | {'x'.join(map(str, shape))} | {f:.1f} | {b:.1f} | {f / b:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
