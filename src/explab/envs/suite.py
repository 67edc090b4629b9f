"""The suite protocol: everything the trainer needs to know about a family of environments.

``env.id`` is ``suite:EnvId``, or a bare id Gymnasium knows (:func:`split_env_id`). A suite
owns its config section, its ids, how its vectorised envs are made (same-step autoreset,
the true last observation in ``info["final_obs"]``),
whether observations are pixels, whether envs can be snapshotted for exact resume, what
counts as success (``info["is_success"]`` at an episode's end) and its exploration probe.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym

from explab.envs.vector import ObsVectorWrapper, vectorize  # noqa: F401  (their old place)
from explab.errors import ConfigError

# the env-id scheme lives in the registry (it knows every suite); here for the suites that read it
from explab.registry import ENV_ID_RULE, SUITES, did_you_mean, looks_like_env_id, split_env_id  # noqa: F401

if TYPE_CHECKING:
    from explab.config import Config
    from explab.envs.probe import Probe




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
