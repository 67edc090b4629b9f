"""The suite protocol: everything the trainer needs to know about a family of environments.

``env.id`` is ``suite:EnvId``, or a bare id Gymnasium knows (:func:`split_env_id`). A suite
owns its config section, its ids, how its vectorised envs are made (same-step autoreset,
the true last observation in ``info["final_obs"]``),
whether observations are pixels, whether envs can be snapshotted for exact resume, what
counts as success (``info["is_success"]`` at an episode's end) and its exploration probe.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym

from explab.envs.vector import ObsVectorWrapper, vectorize  # noqa: F401  (their old place)
from explab.errors import ConfigError
from explab.registry import SUITES, did_you_mean

if TYPE_CHECKING:
    from explab.config import Config
    from explab.envs.probe import Probe


#: the one rule for env ids, as errors state it (README.md, "Using it", says the same)
ENV_ID_RULE = ("suite:EnvId (minigrid:MiniGrid-DoorKey-5x5-v0, gym:CartPole-v1, vizdoom:MyWayHome-Sparse), "
               "or an id Gymnasium knows without the prefix (CartPole-v1; MiniGrid- and BabyAI- ids "
               "are minigrid's)")
#: the shape of a Gymnasium id: [namespace/]Name-vN
_GYM_ID = re.compile(r"(?:[\w.-]+/)?[\w.:-]+-v\d+")


def split_env_id(env_id: str) -> tuple[str, str]:
    """``"minigrid:MiniGrid-Empty-5x5-v0"`` -> ``("minigrid", "MiniGrid-Empty-5x5-v0")``. A
    bare id is read as Gymnasium reads it: a MiniGrid or BabyAI one is minigrid's, any other
    that Gymnasium's registry holds is gym's (``CartPole-v1`` -> ``("gym", "CartPole-v1")``)."""
    from explab.registry import load_components

    load_components()
    if ":" in env_id:
        suite, name = env_id.split(":", 1)
    elif env_id.startswith(("MiniGrid-", "BabyAI-")):
        suite, name = "minigrid", env_id
    elif env_id in gym.registry:
        suite, name = "gym", env_id
    else:
        owners = [f"'{n}:{env_id}'" for n, cls in SUITES.items() if env_id in cls().ids()]
        hint = f" Did you mean {' or '.join(owners)}?" if owners else ""
        raise ConfigError(
            f"config key 'env.id': '{env_id}' has no suite prefix, and Gymnasium knows no such id.{hint} "
            f"Write it as {ENV_ID_RULE}; suites: {', '.join(SUITES)} (`explab list envs`)"
        )
    if suite not in SUITES:
        raise ConfigError("config key 'env.id': " + did_you_mean("suite", suite, SUITES))
    return suite, name


def looks_like_env_id(word: str) -> bool:
    """Whether ``word`` (given where a preset was expected) reads as an env id: a suite's
    prefix, a Gymnasium id's ``Name-vN`` shape, or an id Gymnasium knows."""
    from explab.registry import load_components

    load_components()
    return word.split(":", 1)[0] in SUITES or bool(_GYM_ID.fullmatch(word)) or word in gym.registry


class Suite(ABC):
    """One family of environments. Subclasses register with ``@SUITES.register()``."""

    name: ClassVar[str]
    config_class: ClassVar[type | None] = None
    description: ClassVar[str] = ""
    #: where the classes in a saved env state may come from (explab.core.safe_pickle)
    state_modules: ClassVar[tuple[str, ...]] = ("gymnasium", "numpy", "explab.envs")

    @abstractmethod
    def ids(self, cfg: Config | None = None) -> list[str]:
        """The ids this suite can make (without the prefix)."""

    def check(self, cfg: Config) -> None:
        """Raise a ConfigError for an id or setting this suite cannot run."""
        name = split_env_id(cfg.env.id)[1]
        ids = self.ids(cfg)
        if name not in ids:
            raise ConfigError("config key 'env.id': " + did_you_mean(
                f"environment{self.where(cfg)}", cfg.env.id, [f"{self.name}:{i}" for i in ids],
                "Run `explab list envs` for all ids; an env a module of yours registers needs "
                "--import MODULE (or imports=[MODULE]).", n=3, show_choices=False))
        reason = self.unavailable(name)
        if reason is not None:
            raise ConfigError(f"config key 'env.id': {cfg.env.id} cannot be trained: {reason}")

    def unavailable(self, name: str) -> str | None:
        """Why an id that :meth:`ids` lists cannot be trained here (and the fix), or None:
        `explab list` marks such ids and a run on one stops with this one line."""
        return None

    def where(self, cfg: Config) -> str:
        """Words placing an id (a backend, say) in an unknown-id message."""
        return ""

    def pixels(self, cfg: Config) -> bool:
        """Whether observations are images: encoders and bonus models treat them so."""
        return False

    def snapshot(self, cfg: Config) -> bool:
        """Whether ``envs.get_attr("state")`` saves the envs for a bit-exact resume."""
        return False

    @abstractmethod
    def make_vector_env(self, cfg: Config, num_envs: int, mode: str | None = None) -> gym.vector.VectorEnv:
        """``num_envs`` envs with same-step autoreset; ``mode`` overrides env.vectorization."""

    @abstractmethod
    def make_env(self, cfg: Config, render_mode: str | None = None) -> gym.Env:
        """One env as the vectorised ones are built, for rendering a trained policy."""

    def probe(self, cfg: Config, envs: gym.vector.VectorEnv) -> Probe | None:
        """What maps a step to a cell of the exploration maps; None: no maps for this env."""
        return None

    def list_notes(self) -> list[str]:
        """Lines that `explab list envs` prints, in brackets, after this suite's ids."""
        return []

    def overlap_unsupported(self, cfg: Config) -> str | None:
        """The setting (``key=value``) that keeps this suite's envs out of worker processes,
        where ``overlap=true`` needs every env, or None: ``validate`` names it in its error."""
        return None

    def warm_start_mismatch(self, theirs: dict[str, Any], ours: dict[str, Any]) -> str | None:
        """Why a run of this suite cannot take the weights of a run whose resolved config
        (as a dict) is ``theirs``, beyond what the weights' shapes show (a fixed network
        between the env and the agent, say), or None: ``init_from`` names it in its error."""
        return None


def get_suite(cfg: Config) -> Suite:
    return SUITES.get_or_raise(cfg.suite)()
