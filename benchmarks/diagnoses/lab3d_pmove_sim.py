"""Stairway to Melon in two dimensions with Quake III's pmove: what DeepMind Lab's own movement
gives a uniform random policy of EC's 9 actions on the map, beside what the ViZDoom port gives
(``tests/envs/test_lab3d.py``'s random-play test). Issue 44's check of the port, not a level.

The map is ``lab3d_maps``' Stairway to Melon (the ring between +-512 and +-448; the platform's
face at x = 0 blocks the north side from the ground; the steps are no obstacle: Quake steps up
18). Each frame: the turn, Quake's ground friction and acceleration (``lab3d.q3_velocity``'s,
for many episodes at once), then the move, x then y, a blocked axis stopping (Quake clips
the velocity to an axis-aligned wall). Pickups as Quake's: boxes 15 units each side.

    python benchmarks/diagnoses/lab3d_pmove_sim.py --episodes 2000 --seed 0
"""

from __future__ import annotations

import argparse

import numpy as np

from explab.envs.lab3d import env as L
from explab.envs.lab3d import maps as M

HALF = 15.0  # Quake's player box and items: 15 units each side


def free(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Where the player's box fits in the ring."""
    outer = (np.abs(x) <= 512 - HALF) & (np.abs(y) <= 512 - HALF)
    block = (np.abs(x) < 448 + HALF) & (np.abs(y) < 448 + HALF)
    return outer & ~block


def play(episodes: int, seed: int, steps: int = 525, repeat: int = 4) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    moves = np.asarray(L.MOVES["dmlab"], dtype=np.float64)
    apples = np.asarray(M.APPLES_AT)
    n = episodes
    x, y = np.full(n, M.STAIR_START[0]), np.full(n, M.STAIR_START[1])
    vx, vy, theta = np.zeros(n), np.zeros(n), np.full(n, 90.0)
    eaten, done = np.zeros((n, len(apples)), bool), np.zeros(n, bool)
    push = L.Q3_ACCELERATE * L.Q3_FRAME * L.Q3_SPEED
    for _ in range(steps):
        forward, right, turn = moves[rng.integers(len(moves), size=n)].T
        for _ in range(repeat):
            theta = theta - turn * L.DMLAB_FRAME_TURN
            t = np.radians(theta)
            wx, wy = forward * np.cos(t) + right * np.sin(t), forward * np.sin(t) - right * np.cos(t)
            speed = np.hypot(vx, vy)
            drop = np.maximum(speed, L.Q3_STOPSPEED) * L.Q3_FRICTION * L.Q3_FRAME
            keep = np.where(speed < 1.0, 0.0, np.maximum(speed - drop, 0.0) / np.maximum(speed, 1e-9))
            vx, vy = vx * keep, vy * keep
            room = L.Q3_SPEED - (vx * wx + vy * wy)
            add = np.where(((wx != 0) | (wy != 0)) & (room > 0), np.minimum(push, np.maximum(room, 0.0)), 0.0)
            vx, vy = vx + add * wx, vy + add * wy
            ground_north = (y > 448 - HALF) & (x >= HALF)  # below the platform's face
            nx = x + vx * L.Q3_FRAME
            ok = free(nx, y) & ~(ground_north & (nx < HALF))
            x, vx = np.where(ok, nx, x), np.where(ok, vx, 0.0)
            ny = y + vy * L.Q3_FRAME
            ok = free(x, ny)
            y, vy = np.where(ok, ny, y), np.where(ok, vy, 0.0)
            near = (np.abs(x[:, None] - apples[None, :, 0]) < 2 * HALF) & (np.abs(y[:, None] - apples[None, :, 1]) < 2 * HALF)
            eaten |= near & ~done[:, None]
            done |= (np.abs(x - M.MELON_AT[0]) < 2 * HALF) & (np.abs(y - M.MELON_AT[1]) < 2 * HALF)
    return {"melon": float(done.mean()), "melon_se": float(np.sqrt(done.mean() * (1 - done.mean()) / n)),
            "apples": float(eaten.sum(1).mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    r = play(args.episodes, args.seed)
    print(f"{args.episodes} episodes: the melon in {r['melon']:.3f} +- {r['melon_se']:.3f}, "
          f"{r['apples']:.2f} apples an episode")


if __name__ == "__main__":
    main()
