"""``lab3d:``: DeepMind Lab's Explore Goal Locations and Stairway to Melon, rebuilt on ViZDoom.

DeepMind Lab cannot be installed here (dmlab-gym needs Python >= 3.13 and a Bazel build), so
both levels are redrawn as UDMF maps written from Python (:mod:`explab.envs.lab3d.maps`) and
played by ViZDoom with first-person frames, each action repeated ``frame_skip`` = 4 tics.
No other project's map file is used: the WADs are made at run time.

* ``ExploreGoalLocations-Small`` (``-Large``): labmaze, DeepMind Lab's own generator, draws
  an 11 x 11 maze with up to 4 rooms of 3-5 cells and 4 goal cells a room (17 x 17, 9 rooms
  of 3, 5 goal cells a room asked, of which labmaze fits 4 beside a room's 5 spawns) at every
  episode, 100 map units a cell under a sky, a second wall texture on 10 % of the wall faces
  (DeepMind Lab's decals), every spawn facing angle 0.
  The goal is one of the rooms' goal cells (a lamp on a lit floor), drawn once per episode;
  it stays put. Touching it gives +10 and puts the player on a random spawn cell of the same
  maze, facing angle 0. 1,350 agent steps an episode (DeepMind Lab's 90 s at 60 frames/s and
  action repeat 4; the paper's limit); the large maze 1,800 (120 s). Success: the goal
  reached at least once; ``ep_goals`` counts the times.
* ``StairwayToMelon``: DeepMind Lab's map, from its ``.map`` coordinates (see
  :func:`~explab.envs.lab3d.maps.stairway_layout`): a ring corridor 64 units wide; the spawn
  faces the inner block's wall. West: the lemon (-1, an armour bonus, which no way past
  misses), then 15 steps of 16 units up to a platform with the melon (+20, green armour).
  East: 14 apples (+1 each, health bonuses) along the ring to the platform's face, a dead
  end. ``ep_apples`` counts the apples eaten. The melon ends the episode, a success, and an
  episode is 525 agent steps: these two are the paper's settings, not DeepMind Lab's, whose
  level script (``levels/stairway_to_melon.lua``) runs 60 s and restarts the map at the melon.
  ``fruit``: ``all``, the level; ``lemon_melon`` and ``melon``, the rungs of issue 44's ladder
  (the apples taken away, then the lemon too), to find what keeps a learner from the melon.

DeepMind Lab's movement (``lab3d.action_set``). ``dmlab``, the default: EC's
``DEFAULT_ACTION_SET`` (forward, back, strafe left, strafe right, look left, look right,
look left + forward, look right + forward, fire, a no-op here), played with ViZDoom's delta
buttons at DeepMind Lab's rates. It runs 60 frames/s, each 16 ms of engine time
(``engine/code/deepmind/dmlab_connect.c``): a look of 20 "pixels" a frame turns
20 x 0.11 x 60 / 1000 degrees/ms x 16 ms = 2.112 degrees a frame, 8.45 an agent step; Quake
III's pmove (``engine/code/game/bg_pmove.c``: 320 units/s, accelerate 10, friction 6) moves
5.12 units a frame at speed, 20.48 an agent step, and reaches it in about 7 frames. Doom has
inertia of its own (0.906 of the velocity kept each tic, about 30 tics to full speed), so
each step works out, from the player's velocity, the one thrust that brings it where Quake's
pmove would over as many frames (:func:`dmlab_buttons`): measured from rest, 7.1, 15.9, 19.8,
then 20.3-20.6 units a step (Quake's 7.2, 16.1, 20.4, 20.48). Doom's slide along a wall keeps
less of a push into it than Quake's (17 against 23 units a step, running into one at 48
degrees), and Doom drops a player down each step it walks off, without control in the air,
where Quake steps down on the ground: neither is made up for, and random play climbs the
stairway's stairs less often than Quake's pmove does on the same map (``tests/envs/test_lab3d.py``,
``benchmarks/diagnoses/lab3d_pmove_sim.py``). ``turn4``: no-op, forward,
look left, look right, moved the same way. ``doom4``: those four with ViZDoom's own buttons
(32.7 units a step at speed, 14 degrees a turn), what the archived runs used. The engine
ignores input on the first 7 tics of an episode, which are played before its first frame,
so that an episode's first action acts in full (a turn's first two actions turned 0 and 2.2
degrees before).

Frames (``lab3d.obs``): ``gray42``, 42 x 42 gray (the ``vizdoom:`` suite's), the default;
``rgb84``, 84 x 84 RGB as the paper's (EC's frames, "no conversion to grayscale"), both
area-filtered from the 160 x 120 render. ``lab3d.layout=v1`` plays explab's first drawings
(a U corridor and a straight stair; 128-unit maze cells, a dark ceiling, random facing, the
large maze 2,025 steps with 4 goals a room), which the archived runs used.

"The next random goal". The paper writes that the agent "is spawned into another random
location to search for the next random goal". DeepMind Lab's level script
(``factories/explore/goal_locations_factory.lua``) picks the goal once, in ``start``, and on
each restart only draws a new spawn (``restart``, among the ``P`` cells): the goal stays
where it was, and an agent that remembers the way scores more each time. The paper ran that script, so this follows it.

How a map is played. ViZDoom 1.3's engine builds a map's nodes when it loads one, so a WAD of
``<name>``/``TEXTMAP``/``ENDMAP`` lumps is enough, and switching maps (``set_doom_map`` then
``new_episode``) costs about 3 ms. So each env writes a WAD of ``lab3d.mazes_per_engine``
fresh mazes (drawn from its own generator), starts its engine on it (about 0.25 s), deletes
the file (the engine keeps it open) and plays one maze per episode, then starts again with
new ones. The stairway's one map is cached under ``~/.cache/explab/vizdoom``, written
atomically. Rewards are read each step in Python: the goal by the player's distance to it
(touching the lamp, whose box and the player's are 16 units each side), the fruit from the
health and armour the pickups give. The respawn is the console's ``warp x y`` (``sv_cheats``),
applied on the first tic of the next action, so the step that reaches the goal still shows it;
on the ``dmlab`` layout that tic also turns the player to angle 0 (one extra tic a goal).

A game cannot be saved with the checkpoint, as for MyWayHome: a resumed run starts fresh
episodes (and fresh mazes).
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from explab.core.stopping import shielded
from explab.envs.doom.engine import INSTALL, _new_engine, _tell_reaper, require_vizdoom
from explab.envs.doom.env import ACTIONS, BoxFilter, VizDoomEnv
from explab.envs.doom.wad import cache_dir
from explab.envs.lab3d import maps as M
from explab.envs.vector import pin_to_core
from explab.errors import ConfigError


@dataclass(frozen=True)
class Task:
    """One ``lab3d:`` id: a maze's labmaze settings (None: the stairway), its goal cells a
    room and its time limit."""

    steps: int
    maze: tuple[int, int, int, int] | None = None  # size, rooms, room_min, room_max
    goals_per_room: int = 4


#: DeepMind Lab's (``levels/contributed/dmlab30/explore_goal_locations_{small,large}.lua``:
#: 90 s and 120 s, the large maze with ``objectCount = 5``) and the paper's 525 steps
TASKS: dict[str, Task] = {
    "ExploreGoalLocations-Small": Task(1350, (11, 4, 3, 5)),
    "ExploreGoalLocations-Large": Task(1800, (17, 9, 3, 3), 5),
    "StairwayToMelon": Task(525),
}
#: ``lab3d.layout=v1``'s: the large maze as explab first ran it
TASKS_V1: dict[str, Task] = {**TASKS, "ExploreGoalLocations-Large": Task(2025, (17, 9, 3, 3), 4)}


def task_spec(task: str, layout: str = "dmlab") -> Task:
    return (TASKS_V1 if layout == "v1" else TASKS)[task]


GOAL_REWARD = 10.0
APPLE_REWARD, LEMON_REWARD, MELON_REWARD = 1.0, -1.0, 20.0
#: the goal counts as reached when the player's centre is this close to the lamp's along
#: both axes: the two 16-unit boxes touch at 32, and a blocked move can stop a tic short
GOAL_REACH = 42.0
START_HEALTH = 100


def require_labmaze() -> Any:
    try:
        import labmaze
    except ImportError:
        raise ConfigError(
            f"config key 'env.id': the lab3d: suite needs the labmaze package, which is not "
            f"installed. Install it with `{INSTALL}`"
        ) from None
    return labmaze


# DeepMind Lab's movement (see the module docstring): Quake III's pmove on the ground
# (``engine/code/game/bg_pmove.c``) at 16 ms a frame, a look of 20 "pixels" 2.112 degrees a frame
Q3_FRAME, Q3_SPEED, Q3_ACCELERATE, Q3_FRICTION, Q3_STOPSPEED = 0.016, 320.0, 10.0, 6.0, 100.0
DMLAB_FRAME_TURN = 20 * 0.11 * 60 / 1000 * 16
#: Doom keeps this much of a player's velocity after each tic's move (ORIG_FRICTION)
DOOM_FRICTION = 0xE800 / 0x10000
#: a delta move button's value is 32 times the thrust it adds to the velocity each tic
DOOM_THRUST = 32.0
#: the first tics of an episode, on which the engine ignores every button (measured)
START_TICS = 7
ACTION_SETS = ("dmlab", "turn4", "doom4")
OBS = ("gray42", "rgb84")
#: the buttons every game has: ViZDoom's own (doom4), then the delta buttons (the others)
_BUTTONS = ("MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "MOVE_FORWARD_BACKWARD_DELTA",
            "MOVE_LEFT_RIGHT_DELTA", "TURN_LEFT_RIGHT_DELTA")
#: each set's actions as (forward, strafe right, look right), each -1, 0 or 1 of DeepMind Lab's
#: rate; dmlab's are EC's DEFAULT_ACTION_SET in its order (fire, the last: a no-op here)
MOVES: dict[str, tuple[tuple[int, int, int], ...]] = {
    "dmlab": ((1, 0, 0), (-1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1), (1, 0, -1),
              (1, 0, 1), (0, 0, 0)),
    "turn4": ((0, 0, 0), (1, 0, 0), (0, 0, -1), (0, 0, 1)),
}
#: doom4: ViZDoom's own buttons (the vizdoom: suite's actions), in :data:`_BUTTONS`' order
DOOM4 = tuple([*a, 0.0, 0.0, 0.0] for a in ACTIONS)


def q3_velocity(vx: float, vy: float, wishes: list[tuple[float, float] | None]) -> tuple[float, float]:
    """Quake III's ground velocity (units/s) after one frame per entry of ``wishes`` (a unit
    wish direction, or None): PM_Friction, then PM_Accelerate, as ``bg_pmove.c`` does them."""
    step = Q3_ACCELERATE * Q3_FRAME * Q3_SPEED
    for wish in wishes:
        speed = math.hypot(vx, vy)
        if speed < 1.0:
            vx = vy = 0.0
        else:
            keep = max(speed - max(speed, Q3_STOPSPEED) * Q3_FRICTION * Q3_FRAME, 0.0) / speed
            vx, vy = vx * keep, vy * keep
        if wish is not None:
            room = Q3_SPEED - (vx * wish[0] + vy * wish[1])
            if room > 0:
                vx, vy = vx + min(step, room) * wish[0], vy + min(step, room) * wish[1]
    return vx, vy


def dmlab_buttons(move: tuple[int, int, int], angle: float, vx: float, vy: float,
                  tics: int) -> list[float]:
    """The delta-button values that play ``move`` for ``tics`` tics as DeepMind Lab moves: the
    turn at its rate a tic, and the one thrust that brings Doom's velocity (``vx``, ``vy``:
    units a tic, after the last tic's friction; ``angle`` in degrees) to where Quake III's
    pmove would bring it over as many 16 ms frames. Doom adds the thrust each tic before it
    moves and keeps :data:`DOOM_FRICTION` of the velocity after."""
    forward, right, turn = move
    f = DOOM_FRICTION
    per_s = 1.0 / Q3_FRAME
    theta = [math.radians(angle - turn * DMLAB_FRAME_TURN * k) for k in range(1, tics + 1)]
    wishes: list[tuple[float, float] | None] = [None] * tics
    if forward or right:
        norm = math.hypot(forward, right)
        wishes = [((forward * math.cos(t) + right * math.sin(t)) / norm,
                   (forward * math.sin(t) - right * math.cos(t)) / norm) for t in theta]
    tx, ty = q3_velocity(vx / f * per_s, vy / f * per_s, wishes)  # Quake's, from Doom's last move
    gain = sum(f ** j for j in range(1, tics + 1))
    ax = (tx * Q3_FRAME * f - f ** tics * vx) / gain
    ay = (ty * Q3_FRAME * f - f ** tics * vy) / gain
    mid = theta[(tics - 1) // 2] if tics % 2 else 0.5 * (theta[tics // 2 - 1] + theta[tics // 2])
    c, s = math.cos(mid), math.sin(mid)
    # the engine truncates a move delta to an integer (a turn's it keeps): rounded to the
    # nearest instead, no bias slows the player (measured: random play spread 10 % less
    # truncated), and the next step corrects the rest from the velocity it reads
    return [0.0, 0.0, 0.0, float(round(DOOM_THRUST * (ax * c + ay * s))),
            float(round(DOOM_THRUST * (ax * s - ay * c))), turn * DMLAB_FRAME_TURN]


# ------------------------------------------------------------------------------- the WADs


def stairway_wad(layout: str = "dmlab", fruit: str = "all") -> Path:
    """The stairway's WAD, cached under a name holding its text's hash, written atomically
    (workers that make it at once cannot read half a file)."""
    from explab.core.atomic import atomic_write

    data = M.wad_bytes({"MAP01": M.udmf_text(stairway(layout, fruit).grid)})
    path = cache_dir() / f"lab3d-stairway-{hashlib.sha256(data).hexdigest()[:16]}.wad"
    if not path.is_file():
        atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))
    return path


def _map_name(k: int) -> str:
    return f"LAB{k:05d}"


# -------------------------------------------------------------------------------- the env


class Lab3DEnv(VizDoomEnv):
    """One ``lab3d:`` game (see the module docstring). Frames, the game's life cycle (made
    in the process that steps it, closed with its engine) and ``render`` are MyWayHome's;
    maps, rewards and episode ends are the task's. ``info["position"]`` after every reset
    and step; at an episode's end ``is_success`` and ``ep_goals`` or ``ep_apples``."""

    def __init__(self, task: str = "ExploreGoalLocations-Small", frame_skip: int = 4,
                 obs_size: int | None = None, frame_stack: int = 1, max_episode_steps: int | None = None,
                 resolution: str = "160x120", render_mode: str | None = None,
                 cheats: bool = False, core: int | None = None, mazes_per_engine: int = 64,
                 action_set: str = "dmlab", obs: str = "gray42", layout: str = "dmlab",
                 fruit: str = "all") -> None:
        if task not in TASKS:
            raise ConfigError(f"unknown lab3d task '{task}'; choose {', '.join(TASKS)}")
        for key, value, choices in (("action_set", action_set, ACTION_SETS), ("obs", obs, OBS),
                                    ("layout", layout, M.LAYOUTS), ("fruit", fruit, M.FRUITS)):
            if value not in choices:
                raise ConfigError(f"config key 'lab3d.{key}': '{value}' is not one of "
                                  f"{', '.join(choices)}; set lab3d.{key}={choices[0]}")
        self.task = task_spec(task, layout)
        self.layout_name, self.action_set, self.obs_kind = layout, action_set, obs
        self.fruit = fruit
        self._moves = MOVES.get(action_set)  # None: doom4
        self._actions = DOOM4 if self._moves is None else self._moves
        obs_size = (84 if obs == "rgb84" else 42) if obs_size is None else obs_size
        steps = self.task.steps if max_episode_steps is None else max_episode_steps
        super().__init__(frame_skip=frame_skip, obs_size=obs_size, frame_stack=frame_stack,
                         max_episode_steps=steps, resolution=resolution,
                         render_mode=render_mode, cheats=cheats or self.task.maze is not None,
                         core=core)
        self._channels = 3 if obs == "rgb84" else 1
        shape = (obs_size, obs_size, self._channels * frame_stack)
        self.observation_space = gym.spaces.Box(0, 255, shape, np.uint8)
        self.action_space = gym.spaces.Discrete(len(self._actions))
        self._frames = np.zeros(shape, dtype=np.uint8)
        self._respawn = False  # a goal was reached: turn to angle 0 on the next action's tic
        self.variant = task
        self.mazes_per_engine = mazes_per_engine
        self._layouts: list[M.Layout] = []  # the mazes in the running engine's WAD
        self._next = 0  # the next of them to play
        self.layout: M.Layout | None = None  # this episode's
        self._goals = 0
        self._apples = 0
        self._lemon = False

    # -------------------------------------------------------------------------- game
    def _make_game(self) -> Any:
        vzd = require_vizdoom()
        if self.core is not None:
            pin_to_core(self.core)
        game = vzd.DoomGame()
        if self.task.maze is None:
            wad, first, tmp = stairway_wad(self.layout_name, self.fruit), "MAP01", None
        else:
            if not self._layouts:
                self._draw_mazes()
            tmp = self._maze_wad()
            wad, first = tmp, _map_name(0)
        game.set_doom_scenario_path(str(wad))
        game.set_doom_map(first)
        game.set_screen_resolution(getattr(vzd.ScreenResolution, f"RES_{self.resolution.upper()}"))
        rgb = self.render_mode or self.obs_kind == "rgb84"
        game.set_screen_format(vzd.ScreenFormat.RGB24 if rgb else vzd.ScreenFormat.GRAY8)
        for setting in ("hud", "weapon", "crosshair", "messages", "screen_flashes"):
            getattr(game, f"set_render_{setting}")(False)  # DeepMind Lab shows none of them
        game.set_living_reward(0.0)
        game.set_episode_timeout(0)  # the time limit is counted here, in agent steps
        game.set_available_buttons([getattr(vzd.Button, b) for b in _BUTTONS])
        game.set_available_game_variables([vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y,
                                           vzd.GameVariable.POSITION_Z, vzd.GameVariable.HEALTH,
                                           vzd.GameVariable.ARMOR, vzd.GameVariable.ANGLE,
                                           vzd.GameVariable.VELOCITY_X, vzd.GameVariable.VELOCITY_Y])
        game.set_window_visible(False)
        game.set_sound_enabled(False)
        game.set_mode(vzd.Mode.PLAYER)
        game.set_doom_config_path(str(cache_dir() / "_vizdoom.ini"))  # see VizDoomEnv
        if self.cheats:
            game.add_game_args("+sv_cheats 1")  # warp: the respawn, and tests
        try:
            with shielded():  # the engine ignores group signals (see VizDoomEnv._make_game)
                game.init()
        finally:
            if tmp is not None:
                os.unlink(tmp)  # the engine holds it open; nothing is left behind
        self._engine = _new_engine()
        _tell_reaper(f"+{self._engine}" if self._engine else "")
        self._vars = (vzd.GameVariable.POSITION_X, vzd.GameVariable.POSITION_Y)
        self._angle_var = vzd.GameVariable.ANGLE
        self._fruit_vars = (vzd.GameVariable.HEALTH, vzd.GameVariable.ARMOR)
        return game

    def _draw_mazes(self) -> None:
        """The next ``mazes_per_engine`` mazes, each from a labmaze seed, its goal and start
        drawn from this env's generator (so one reset seed fixes every maze after it)."""
        size, rooms, low, high = self.task.maze
        rng = self.np_random
        self._layouts = [M.maze_layout(size, rooms, low, high, int(rng.integers(2**31 - 1)), rng,
                                       self.task.goals_per_room, self.layout_name)
                         for _ in range(self.mazes_per_engine)]
        self._next = 0

    def _maze_wad(self) -> str:
        """The current mazes as a WAD in a private temporary file (deleted once loaded)."""
        data = M.wad_bytes({_map_name(k): M.udmf_text(lay.grid) for k, lay in enumerate(self._layouts)})
        fd, path = tempfile.mkstemp(prefix="explab-lab3d-", suffix=".wad")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return path

    # --------------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        gym.Env.reset(self, seed=seed)
        if self.task.maze is not None and (seed is not None or self._next >= len(self._layouts)):
            self._draw_mazes()  # fresh mazes from the (re)seeded generator, in a fresh engine
            if self.game is not None:
                self.close()
        game = self._ensure_game()
        if self.task.maze is None:
            self.layout = stairway(self.layout_name, self.fruit)
        else:
            self.layout = self._layouts[self._next]
            game.set_doom_map(_map_name(self._next))
            self._next += 1
        self._goals, self._apples, self._lemon, self._respawn = 0, 0, False, False
        return self._start_episode(game)

    def _start_episode(self, game: Any) -> tuple[np.ndarray, dict]:
        """A new episode, its first :data:`START_TICS` tics (on which the engine ignores
        input) played before its first frame, which fills the stack."""
        game.set_seed(int(self.np_random.integers(2**31 - 1)))
        game.new_episode()
        game.make_action([0.0] * len(_BUTTONS), START_TICS)
        self._steps = 0
        self._return = 0.0
        self._observe()
        self._frames[...] = np.tile(self._frames[..., -self._channels:], (1, 1, self.frame_stack))
        return self._frames.copy(), {"position": self._position.copy()}

    def _observe(self) -> None:
        state = self.game.get_state()
        buffer = state.screen_buffer
        if self._channels == 3:  # RGB24 [h, w, 3], each channel area-filtered
            self._rgb = buffer
            if self._resize is None:
                self._resize = BoxFilter(buffer.shape[0], buffer.shape[1], self.obs_size)
            frame = np.stack([self._resize(buffer[..., c]) for c in range(3)], axis=-1)
        else:
            frame = self._frame(buffer)[..., None]
        c = self._channels
        if self.frame_stack > 1:
            self._frames[..., :-c] = self._frames[..., c:]
        self._frames[..., -c:] = frame
        self._position = np.asarray(state.game_variables[:2], dtype=np.float64)
        self._motion = tuple(float(v) for v in state.game_variables[5:8])  # angle, velocity

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.game is None:
            raise RuntimeError("reset() the env before stepping it")
        if self._respawn:  # the warp lands on this tic; turn to angle 0 with it
            angle = self.game.get_game_variable(self._angle_var)
            self.game.make_action([0.0] * 5 + [(angle + 180.0) % 360.0 - 180.0], 1)
            self._respawn = False
            self._motion = (0.0, *self._motion[1:])
        if self._moves is None:
            buttons = DOOM4[int(action)]
        else:
            buttons = dmlab_buttons(self._moves[int(action)], *self._motion, self.frame_skip)
        self.game.make_action(buttons, self.frame_skip)
        self._steps += 1
        self._observe()  # no map exit and no engine timeout: the game never ends by itself
        reward, terminated = self._explore() if self.task.maze is not None else self._stairway()
        self._return += reward
        truncated = not terminated and self._steps >= self.max_episode_steps
        info: dict[str, Any] = {"position": self._position.copy()}
        if terminated or truncated:
            if self.task.maze is not None:
                info.update(is_success=self._goals > 0, ep_goals=float(self._goals))
            else:
                info.update(is_success=terminated, ep_apples=float(self._apples))
        return self._frames.copy(), reward, terminated, truncated, info

    def _explore(self) -> tuple[float, bool]:
        """+10 on touching the goal, and a warp to one of the maze's spawns, drawn at random."""
        if np.abs(self._position - np.asarray(self.layout.goal)).max() > GOAL_REACH:
            return 0.0, False
        self._goals += 1
        x, y = self.layout.spawns[int(self.np_random.integers(len(self.layout.spawns)))]
        self.game.send_game_command(f"warp {x:.1f} {y:.1f}")
        self._respawn = self.layout_name != "v1"  # DeepMind Lab's spawns face angle 0
        return GOAL_REWARD, False

    def _stairway(self) -> tuple[float, bool]:
        """Apples from the health they add (one each), the lemon and the melon from the
        armour (an armour bonus: 1; the green armour: 100), the melon ending the episode."""
        health, armor = (self.game.get_game_variable(v) for v in self._fruit_vars)
        apples = round(health) - START_HEALTH
        reward = APPLE_REWARD * (apples - self._apples)
        self._apples = apples
        if 1 <= armor < 100 and not self._lemon:  # the melon alone jumps from 0 to 100
            self._lemon = True
            reward += LEMON_REWARD
        melon = armor >= 100
        return reward + MELON_REWARD * melon, bool(melon)


@lru_cache(maxsize=8)
def stairway(layout: str = "dmlab", fruit: str = "all") -> M.Layout:
    return M.stairway_layout(layout, fruit)
