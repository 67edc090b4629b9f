"""``vizdoom:``: ViZDoom's MyWayHome maze in three difficulties, as in Pathak et al. (2017).

The maze and its goal (a GreenArmor whose pickup runs ``Exit_Normal``) come from the WAD that
the ``vizdoom`` package bundles; no WAD ships with explab. Its ENTER script puts the player
on a random MapSpot (TIDs 10-26) facing a random way: that is ``MyWayHome-Dense``. The sparse
variants start every episode on one far spot with one facing; they are made by patching two
map variables and the angle of that script in the compiled ACS (``BEHAVIOR``), checked byte
for byte against the bundled original first, and cached (:mod:`explab.envs.doom.wad`).

Observations are ``obs_size`` x ``obs_size`` grayscale frames (HWC, ``frame_stack``
channels), area-filtered down from a small native render; actions are no-op, forward, turn
left, turn right, each repeated ``frame_skip`` tics. The reward is 1 at the armour and 0
otherwise. A game lives in the process that first resets it (never forked) and cannot be
saved, so a resumed run starts fresh episodes.

``vizdoom`` is imported only when a game or its files are needed, so explab imports without
it; choosing a ``vizdoom:`` id then raises one ConfigError naming the extra to install.
"""

from __future__ import annotations

import math
import os
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from explab.core.stopping import shielded
from explab.envs.doom.engine import _new_engine, _tell_reaper, require_vizdoom
from explab.envs.doom.wad import VARIANTS, cache_dir, variant_wad
from explab.envs.vector import pin_to_core
from explab.errors import ConfigError

ACTIONS: tuple[list[float], ...] = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
RESOLUTIONS = ("160x120", "320x240", "640x480")


# ----------------------------------------------------------------------------- the frames


def box_weights(n_in: int, n_out: int) -> np.ndarray:
    """``[n_out, n_in]``: row i averages input pixels over ``[i, i + 1) * n_in / n_out``,
    each weighted by how much of it that interval covers (an area filter)."""
    width = n_in / n_out
    edges = np.arange(n_out + 1) * width
    px = np.arange(n_in)[None, :]
    overlap = np.minimum(edges[1:, None], px + 1) - np.maximum(edges[:-1, None], px)
    return (np.clip(overlap, 0.0, None) / width).astype(np.float32)


class BoxFilter:
    """``[h, w]`` frames area-filtered to ``[n, n]`` as two matrix products. The weights
    repeat every ``h / gcd(h, n)`` rows (``w / gcd(w, n)`` columns), so each product runs
    over one period with the periods side by side: the same result as the dense
    ``[n, h] @ frame @ [w, n]`` in a quarter of the multiply-adds (and, between two engine
    tics, half the time)."""

    def __init__(self, h: int, w: int, n: int) -> None:
        self.h, self.w, self.n = h, w, n
        self.gr, self.gc = math.gcd(h, n), math.gcd(w, n)
        self.rows = box_weights(h // self.gr, n // self.gr)  # one period: [n / gr, h / gr]
        self.cols = np.ascontiguousarray(box_weights(w // self.gc, n // self.gc).T)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        h, w, n, gr, gc = self.h, self.w, self.n, self.gr, self.gc
        x = frame.reshape(gr, h // gr, w).transpose(1, 0, 2).reshape(h // gr, gr * w)
        y = self.rows @ x.astype(np.float32)  # [n / gr, gr * w]: every period's rows at once
        y = y.reshape(n // gr, gr, w).transpose(1, 0, 2).reshape(n * gc, w // gc)
        return ((y @ self.cols).reshape(n, n) + 0.5).astype(np.uint8)


# -------------------------------------------------------------------------------- the env


class VizDoomEnv(gym.Env):
    """One MyWayHome game. It is created on the first reset in the process that steps it
    (a game cannot be forked or pickled) and re-created if the env finds itself in another
    process. ``info["position"]`` is the player's (x, y) after every reset and step, the
    last one included (read from the game after it has ended, since no state is left)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 35}

    def __init__(self, variant: str = "MyWayHome-Dense", frame_skip: int = 4, obs_size: int = 42,
                 frame_stack: int = 1, max_episode_steps: int = 525, resolution: str = "160x120",
                 render_mode: str | None = None, cheats: bool = False, core: int | None = None) -> None:
        if variant not in VARIANTS:
            raise ConfigError(f"unknown MyWayHome variant '{variant}'; choose {', '.join(VARIANTS)}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode '{render_mode}': ViZDoom envs render rgb_array only")
        self.variant = variant
        self.frame_skip = frame_skip
        self.obs_size = obs_size
        self.frame_stack = frame_stack
        self.max_episode_steps = max_episode_steps
        self.resolution = resolution
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(35 / frame_skip))}  # real time
        self.cheats = cheats  # sv_cheats, for tests that warp the player
        self.core = core  # pin_to_core(core) before the game starts (vizdoom.pin_cores)
        self.observation_space = gym.spaces.Box(0, 255, (obs_size, obs_size, frame_stack), np.uint8)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.game: Any = None
        self._pid: int | None = None
        self._frames = np.zeros((obs_size, obs_size, frame_stack), dtype=np.uint8)
        self._rgb: np.ndarray | None = None
        self._position = np.zeros(2)
        self._steps = 0
        self._return = 0.0
        self._vars: Any = None
        self._resize: BoxFilter | None = None  # made once the render's size is known
        self._engine: int | None = None  # the game's engine process

    # -------------------------------------------------------------------------- game
    def _make_game(self) -> Any:
        vzd = require_vizdoom()
        if self.core is not None:
            pin_to_core(self.core)
        game = vzd.DoomGame()
        game.load_config(os.path.join(vzd.scenarios_path, "my_way_home.cfg"))
        game.set_doom_scenario_path(str(variant_wad(self.variant)))
        game.set_doom_map("map01")
        game.set_screen_resolution(getattr(vzd.ScreenResolution, f"RES_{self.resolution.upper()}"))
        # Colour only when frames are recorded: GRAY8 is what the engine computes from RGB
        # (floor(0.21 R + 0.72 G + 0.07 B)), so both give the agent the same pixels.
        game.set_screen_format(vzd.ScreenFormat.RGB24 if self.render_mode else vzd.ScreenFormat.GRAY8)
        game.set_render_hud(False)
        game.set_living_reward(0.0)  # the cfg's -0.0001: the reward is the armour alone
        game.set_episode_timeout(0)  # the time limit is counted here, in agent steps
        game.set_available_buttons([vzd.Button.MOVE_FORWARD, vzd.Button.TURN_LEFT, vzd.Button.TURN_RIGHT])
        game.set_available_game_variables([vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y])
        game.set_window_visible(False)
        game.set_sound_enabled(False)
        game.set_mode(vzd.Mode.PLAYER)
        # The engine rewrites its settings file as it exits (after close() returns): one
        # shared file in the cache, not one in the working directory. Every setting that
        # matters comes from here, so a file that another game is rewriting does no harm.
        game.set_doom_config_path(str(cache_dir() / "_vizdoom.ini"))
        if self.cheats:
            game.add_game_args("+sv_cheats 1")
        # The engine (a process of its own) inherits a blocked mask for Ctrl-C, SIGTERM and
        # SIGHUP: a signal to the process group would kill it mid-update (it has no use for
        # them), and this process, which gets it too, closes it once its run has saved.
        with shielded():
            game.init()
        self._engine = _new_engine()
        _tell_reaper(f"+{self._engine}" if self._engine else "")
        self._vars = (vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y)
        return game

    def _ensure_game(self) -> Any:
        if self.game is None or self._pid != os.getpid():
            self.game = None  # a forked copy of another process's game is never touched
            self.game = self._make_game()
            self._pid = os.getpid()
        return self.game

    def _frame(self, buffer: np.ndarray) -> np.ndarray:
        if buffer.ndim == 3:  # RGB24, converted as the engine's GRAY8 is, bit for bit
            self._rgb = buffer
            r, g, b = (buffer[..., i].astype(np.float64) for i in range(3))
            buffer = np.floor(0.21 * r + 0.72 * g + 0.07 * b).astype(np.uint8)  # in this order
        if self._resize is None:
            self._resize = BoxFilter(*buffer.shape, self.obs_size)
        return self._resize(buffer)

    def _observe(self) -> None:
        state = self.game.get_state()
        frame = self._frame(state.screen_buffer)
        if self.frame_stack > 1:
            self._frames[..., :-1] = self._frames[..., 1:]
        self._frames[..., -1] = frame
        self._position = np.asarray(state.game_variables[:2], dtype=np.float64)

    # --------------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return self._start_episode(self._ensure_game())

    def _start_episode(self, game: Any) -> tuple[np.ndarray, dict]:
        """A new episode of ``game``, seeded from the env's generator (so one reset seed fixes
        the whole run of episodes), its first frame filling the stack."""
        game.set_seed(int(self.np_random.integers(2**31 - 1)))
        game.new_episode()
        self._steps = 0
        self._return = 0.0
        self._observe()
        self._frames[...] = self._frames[..., -1:]
        return self._frames.copy(), {"position": self._position.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.game is None:
            raise RuntimeError("reset() the env before stepping it")
        reward = float(self.game.make_action(ACTIONS[int(action)], self.frame_skip))
        self._steps += 1
        self._return += reward
        terminated = bool(self.game.is_episode_finished())  # the armour's Exit_Normal
        if terminated:
            # No state after the end: the position is read from the game itself and the
            # observation is the last frame seen (a terminal one, never bootstrapped from).
            self._position = np.asarray([self.game.get_game_variable(v) for v in self._vars])
        else:
            self._observe()
        truncated = not terminated and self._steps >= self.max_episode_steps
        info: dict[str, Any] = {"position": self._position.copy()}
        if terminated or truncated:
            info["is_success"] = bool(terminated and self._return > 0)
        return self._frames.copy(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return None if self._rgb is None else self._rgb.copy()

    def close(self) -> None:
        if self.game is not None and self._pid == os.getpid():
            self.game.close()
            if self._engine:
                _tell_reaper(f"-{self._engine}")
        self.game = None
