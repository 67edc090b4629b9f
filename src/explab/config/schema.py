"""The config's tree: typed nested dataclasses, so that every key has a type and a default,
and the registered components' sections hung on it (``ppo.``, ``minigrid.``,
``intrinsic.rnd.``); built from nested plain data with one :class:`ConfigError` naming any
unknown key or wrong value, and written back as a run's ``config.yaml``.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import yaml

from explab import registry
from explab.config.checks import check_positive, check_range, check_unit
from explab.config.parse import coerce
from explab.core.atomic import atomic_write_text
from explab.errors import ConfigError
from explab.registry import LEARNERS, did_you_mean, load_components, split_env_id


@dataclass
class EnvConfig:
    """What every suite shares; a suite's own keys live in its section (``minigrid.``, ``gym.``)."""

    # suite:EnvId (`explab list envs`): minigrid:, gym:, vizdoom:, arm:, or a suite you register;
    # a bare id Gymnasium knows (CartPole-v1) is read as gym:CartPole-v1 (MiniGrid-: minigrid:).
    id: str = "minigrid:MiniGrid-DoorKey-5x5-v0"
    # Envs stepped side by side for training.
    num_envs: int = 8
    # "split": a block of envs in this process and one in each of num_workers worker
    # processes, stepped at the same time (explab.envs.workers); "worker": every block in a
    # worker, none here (this process's threads act and learn: overlap=true); "async":
    # Gymnasium's AsyncVectorEnv, a process per env.
    vectorization: Literal["sync", "async", "split", "worker"] = "sync"
    # Worker processes for vectorization=split or worker; None: one per usable core beyond
    # the first.
    num_workers: int | None = None
    # Steps after which an episode is cut (a truncation). Unset: the env's own limit.
    max_episode_steps: int | None = None

    def check(self, cfg: Config) -> None:
        """Counts of envs, workers and steps; ``id`` spelt one way, with its suite's prefix
        (a bare Gymnasium id gets it), so config.yaml and run names say which suite runs it."""
        check_positive({"env.num_envs": self.num_envs, "env.num_workers": self.num_workers,
                        "env.max_episode_steps": self.max_episode_steps})
        self.id = ":".join(split_env_id(self.id))


@dataclass
class ModelConfig:
    """The policy's network (``model.``): encoder, hidden layers, optional LSTM core."""

    # auto: grid_cnn for MiniGrid's symbolic grids, pixel_cnn for pixels, mlp otherwise;
    # universe: the A3C agents' 4 x 3x3 stride-2 convs with ELUs.
    encoder: Literal["auto", "mlp", "grid_cnn", "pixel_cnn", "universe"] = "auto"
    # Sizes of the MLP's hidden layers (after the convolutions, for a CNN encoder).
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    # ff: feed-forward; lstm: an LSTM over the encoder's features, reset at episode starts.
    core: Literal["ff", "lstm"] = "ff"
    # Units of the LSTM core (model.core=lstm).
    lstm_hidden: int = 128
    # Box actions: the Gaussian head's learned, state-independent log-std starts here.
    log_std_init: float = 0.0
    # The critic gets an encoder of its own (the same encoder and hidden sizes), and both
    # value heads sit on it, so that value regression cannot pull on the policy's features
    # (Spinning Up's PPO, which the thesis uses). Feed-forward only.
    separate_critic: bool = False
    # Freeze the first k Linear layers of the actor's MLP, and everything in its encoder
    # below them (convolutions), so that fine-tuning keeps what pre-training learnt there
    # (the thesis freezes the first actor layer). With a shared critic the encoder is the
    # critic's too, so the frozen layers are frozen for both.
    freeze_actor_layers: int = 0

    def check(self, cfg: Config) -> None:
        """Layer sizes, and the model keys that only make sense together, or only for an
        actor-critic."""
        check_positive({"model.hidden": self.hidden, "model.lstm_hidden": self.lstm_hidden})
        check_range({"model.freeze_actor_layers": self.freeze_actor_layers}, 0)
        if self.separate_critic and self.core == "lstm":
            raise ConfigError(
                "config key 'model.separate_critic' is for feed-forward policies; with "
                "model.core=lstm the critic would need an LSTM of its own. Use model.core=ff, "
                "or model.separate_critic=false"
            )
        if self.freeze_actor_layers > len(self.hidden):
            raise ConfigError(
                f"config key 'model.freeze_actor_layers' ({self.freeze_actor_layers}) is more than "
                f"the actor's {len(self.hidden)} hidden layers (model.hidden={self.hidden})"
            )
        if (self.separate_critic or self.freeze_actor_layers) and not getattr(
                LEARNERS.get_or_raise(cfg.algo), "actor_critic", False):
            key = "separate_critic" if self.separate_critic else "freeze_actor_layers"
            raise ConfigError(
                f"config key 'model.{key}' is for actor-critic learners (ppo, a2c); "
                f"algo={cfg.algo} has no actor or critic"
            )


class _Sectioned:
    """A config node whose sections include those of registered components.

    ``_registry`` names the registry (in :mod:`explab.registry`) whose components' config
    classes become sections of this node: every registered section is present, with its
    defaults, and reads as an attribute (``cfg.ppo.lr``, ``cfg.intrinsic.rnd.lr``)."""

    _registry: ClassVar[str]

    def __post_init__(self) -> None:
        for name, cls in section_classes(type(self)).items():
            self.sections.setdefault(name, cls())

    def __getattr__(self, name: str) -> Any:
        extra = self.__dict__.get("sections")
        if extra is not None and name in extra:
            return extra[name]
        raise AttributeError(
            f"'{type(self).__name__}' has no section '{name}'. Is its component registered?"
        )


def _registered_sections(name: str) -> dict[str, type]:
    load_components()
    return getattr(registry, name).sections()


@dataclass
class IntrinsicConfig(_Sectioned):
    """What every intrinsic method shares: the trainer mixes, discounts and warms up all of
    them the same way. A method's own keys are in its section (``intrinsic.rnd.``)."""

    _registry: ClassVar[str] = "METHODS"
    # The bonus: none, rnd, icm, sgem, ec, or one you register (`explab list intrinsic`).
    method: str = "none"
    # Divide the bonus by the running std of each environment's discounted intrinsic return.
    normalize: bool = True
    # advantage = ext_coef * A_E + int_coef * A_I (Burda et al. 2018). Unset: 2 and 1 when a
    # method is chosen (Burda et al.'s), so that a bonus counts by default; 1 and 0 without.
    ext_coef: float | None = None
    # The intrinsic stream's weight (see ext_coef).
    int_coef: float | None = None
    # Discount of the intrinsic return.
    gamma: float = 0.99
    # Whether the intrinsic return stops at episode ends. Unset: the method's own choice
    # (RND, ICM, SGEM: no, as Burda et al.; Episodic Curiosity: yes). A non-episodic bonus
    # counts a reset as a move back to the familiar start, so an agent may learn to avoid a
    # goal that ends its episode; Burda et al. 2018 compare both.
    episodic: bool | None = None
    # Random-action steps per environment that initialise the bonus model's normalisers,
    # for methods that want them. Unset: 50 rollouts' worth (Burda et al.'s 50 x 128).
    warmup_steps: int | None = None
    sections: dict[str, Any] = field(default_factory=dict, repr=False)

    def check(self, cfg: Config) -> None:
        """The shared keys' ranges (after :func:`validate` filled in the unset ones)."""
        check_range({"intrinsic.ext_coef": self.ext_coef, "intrinsic.int_coef": self.int_coef}, 0,
                    hint="a weight of the advantage mix; 0 turns the stream off")
        check_unit({"intrinsic.gamma": self.gamma}, hint="a discount")
        check_range({"intrinsic.warmup_steps": self.warmup_steps}, 0, hint="0: no warm-up")


@dataclass
class EvalConfig:
    """Periodic evaluation on envs of its own (``eval.``)."""

    # Evaluate every this many training steps, and at the end (0: only at the end).
    every_steps: int = 20_000
    # Episodes per evaluation (0: no evaluation, for a task without reward).
    episodes: int = 50
    # Envs of the evaluator, apart from the training ones.
    num_envs: int = 8
    # Greedy actions instead of samples from the policy.
    deterministic: bool = False

    def check(self, cfg: Config) -> None:
        check_range({"eval.every_steps": self.every_steps}, 0, hint="0: only at the end")
        check_range({"eval.episodes": self.episodes}, 0, hint="0: no evaluation")
        check_positive({"eval.num_envs": self.num_envs})


@dataclass
class Config(_Sectioned):
    """The run. Learners (``ppo``, ``a2c``, ``dqn``) and suites (``minigrid``, ``gym``) add
    their own sections; ``algo`` picks the learner, ``env.id``'s prefix the suite."""

    _registry: ClassVar[str] = "LEARNERS+SUITES"
    # The run's name: it is written to run_root/name/seed_<seed>. Unset: the env's and the
    # method's (cartpole-v1-ppo, minigrid-doorkey-5x5-v0-ppo-rnd), numbered (-2, -3, ...)
    # where that run exists already, so that the same command twice makes two runs.
    name: str | None = None
    # Seeds every RNG of the run (Python, numpy, torch, the envs).
    seed: int = 0
    # Environment steps to train for, all envs counted.
    total_steps: int = 100_000
    # The learner: ppo, a2c, dqn, ddpg, random, or one you register (`explab list algos`).
    algo: str = "ppo"
    # cpu, cuda or cuda:N.
    device: str = "cpu"
    # Threads torch may use (torch.set_num_threads).
    torch_threads: int = 1
    # The gradient passes' arithmetic: fp32, or bf16 (autocast on the CPU's bfloat16 units
    # or a GPU's) for the learner's and the bonus model's forward and backward passes, with
    # fp32 weights, optimiser state, losses and bonuses (explab/core/precision.py). Where the
    # device has no bf16 units the run says so in one line and computes in fp32. PPO, A2C
    # and every bonus use it; DQN and DDPG compute in fp32.
    precision: Literal["fp32", "bf16"] = "fp32"
    # Where runs are written: run_root/name/seed_<seed>.
    run_root: str = "runs"
    # A checkpoint every this many steps, and at the end (0: only at the end).
    checkpoint_every_steps: int = 50_000
    # One metrics.csv row per this many steps, summarising the updates since the last row
    # (0: a row per update). For learners with tiny segments (DDPG: one step per update),
    # whose row per update would outweigh the run. A row is also written at each checkpoint.
    log_every_steps: int = 0
    # On-policy learners: scale the extrinsic reward by the running std of each env's
    # discounted episodic return (gamma of the learner) and clip it to +-10 before the
    # advantages, as SB3's VecNormalize(norm_reward=True) does for MuJoCo. Evaluation and the
    # logged returns stay in the env's own units. A bonus left unnormalised
    # (intrinsic.normalize=false) is divided by the same std, as if the env paid it.
    normalize_reward: bool = False
    # On-policy actor-critic learners (ppo, a2c): learn on each rollout in a background
    # thread while the next one is collected with the weights from before that update (a
    # policy lag of one update, as Sample Factory's double-buffered sampling). On 2 cores the
    # envs and the learner then run at once (explab/training/overlap.py, docs/performance.md).
    overlap: bool = False
    # Checkpoints kept besides latest.pt, so that one damaged file does not end a run.
    keep_checkpoints: int = 3
    # TensorBoard events in the run's tb/.
    tensorboard: bool = True
    # A progress bar on the terminal.
    progress: bool = True
    # Modules (or .py files) that register components of your own; a resume imports them too.
    imports: list[str] = field(default_factory=list)
    # A run directory (or checkpoint .pt) whose learner and intrinsic-model weights this run
    # starts from, at step 0 with fresh optimisers, counters and envs (the RND thesis's N4 -> N6
    # generalisation). Read when the run starts, never on resume.
    init_from: str | None = None
    env: EnvConfig = field(default_factory=EnvConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    intrinsic: IntrinsicConfig = field(default_factory=IntrinsicConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    sections: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def suite(self) -> str:
        return split_env_id(self.env.id)[0]

    def to_dict(self) -> dict[str, Any]:
        return to_dict_data(self)

    def check(self) -> None:
        """The top-level keys' ranges."""
        check_range({"seed": self.seed}, 0, 2**32 - 1, hint="numpy seeds take 32 bits")
        check_positive({"total_steps": self.total_steps, "torch_threads": self.torch_threads,
                        "keep_checkpoints": self.keep_checkpoints})
        check_range({"checkpoint_every_steps": self.checkpoint_every_steps}, 0, hint="0: only at the end")
        check_range({"log_every_steps": self.log_every_steps}, 0, hint="0: a row per update")

    @classmethod
    def for_env(cls, **keys: Any) -> Config:
        """A default config for one env: ``env.`` keys and the suite's own keys by name,
        e.g. ``Config.for_env(id="minigrid:MiniGrid-Empty-5x5-v0", obs="rgb", num_envs=4)``."""
        cfg = cls()
        env_keys = {f.name for f in dataclasses.fields(EnvConfig)}
        for key, value in keys.items():
            if key in env_keys:
                setattr(cfg.env, key, value)
        section = getattr(cfg, cfg.suite)
        for key, value in keys.items():
            if key not in env_keys:
                if not hasattr(section, key):
                    raise ConfigError(f"unknown key '{key}' for env.* or {cfg.suite}.*")
                setattr(section, key, value)
        return cfg

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        """A config from nested plain data. ``imports`` is read and imported first, from a YAML
        file and an override alike, so the components it registers (a section, an env id) are
        known to the rest; it is saved as what finds them again from any directory."""
        if isinstance(data, dict) and data.get("imports"):
            modules = coerce(list[str], data["imports"], "imports")
            data = {**data, "imports": load_components(modules)}
        return _build(cls, data, prefix="")


def to_dict_data(obj: Any) -> Any:
    """Nested plain dicts, registered sections flattened in beside the fixed fields."""
    if not dataclasses.is_dataclass(obj):
        return copy.deepcopy(obj)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name == "sections" and isinstance(obj, _Sectioned):
            out.update({k: to_dict_data(v) for k, v in value.items()})
        else:
            out[f.name] = to_dict_data(value)
    return out



def section_classes(cls: type) -> dict[str, type]:
    if not issubclass(cls, _Sectioned):
        return {}
    out: dict[str, type] = {}
    for reg_name in cls._registry.split("+"):
        out.update(_registered_sections(reg_name))
    return out


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"config key '{prefix.rstrip('.') or '<root>'}' must be a mapping")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "sections"}
    sections = section_classes(cls)
    valid = [*fields, *sections]
    unknown = [k for k in data if k not in fields and k not in sections]
    if unknown:
        raise ConfigError(
            did_you_mean("config key", f"{prefix}{unknown[0]}", [f"{prefix}{k}" for k in valid],
                         "Run `explab list` for algorithms and methods; a component of your "
                         "own needs --import MODULE")
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        if name in sections:
            continue
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value, prefix=f"{prefix}{name}.")
        else:
            kwargs[name] = coerce(tp, value, f"{prefix}{name}")
    if sections:
        kwargs["sections"] = {
            name: _build(sec, data.get(name, {}), prefix=f"{prefix}{name}.")
            for name, sec in sections.items()
        }
    return cls(**kwargs)



def config_yaml(cfg: Config) -> str:
    """The config as a run's ``config.yaml`` holds it (what `explab config` prints)."""
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)


def save_config(cfg: Config, path: str | Path) -> None:
    atomic_write_text(path, config_yaml(cfg))
