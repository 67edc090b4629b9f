"""Typed run configuration.

Configs are nested dataclasses so that every key has a type and a default. They are built from a
preset, an optional YAML file and ``key=value`` overrides; every unknown key, wrong type or
unknown choice raises one :class:`ConfigError` that names the key and what it accepts.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import inspect
import io
import math
import textwrap
import tokenize
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Union, get_args, get_origin

import yaml

from explab.errors import ConfigError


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
        from explab.envs.suite import split_env_id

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
        if self.separate_critic or self.freeze_actor_layers:
            from explab.registry import LEARNERS

            if not getattr(LEARNERS.get_or_raise(cfg.algo), "actor_critic", False):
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
        for name, cls in _section_classes(type(self)).items():
            self.sections.setdefault(name, cls())

    def __getattr__(self, name: str) -> Any:
        extra = self.__dict__.get("sections")
        if extra is not None and name in extra:
            return extra[name]
        raise AttributeError(
            f"'{type(self).__name__}' has no section '{name}'. Is its component registered?"
        )


def _registered_sections(registry: str) -> dict[str, type]:
    from explab import registry as reg

    reg.load_components()
    return getattr(reg, registry).sections()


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
        from explab.envs.suite import split_env_id

        return split_env_id(self.env.id)[0]

    def to_dict(self) -> dict[str, Any]:
        return _to_dict(self)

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
            from explab.registry import load_components

            modules = _coerce(list[str], data["imports"], "imports")
            data = {**data, "imports": load_components(modules)}
        return _build(cls, data, prefix="")


def _to_dict(obj: Any) -> Any:
    """Nested plain dicts, registered sections flattened in beside the fixed fields."""
    if not dataclasses.is_dataclass(obj):
        return copy.deepcopy(obj)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name == "sections" and isinstance(obj, _Sectioned):
            out.update({k: _to_dict(v) for k, v in value.items()})
        else:
            out[f.name] = _to_dict(value)
    return out


def _type_name(tp: Any) -> str:
    if tp is type(None):
        return "None"
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if origin is list:
        return f"list[{_type_name(get_args(tp)[0])}]"
    return getattr(tp, "__name__", str(tp))


class _Raw(str):
    """An override's text as typed. It stays text where the key is a string (``name=no``,
    ``name=2024-05-01``) and is read as YAML everywhere else (``model.hidden=[32, 32]``)."""


def _parse_raw(value: _Raw) -> Any:
    try:
        return yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        return str(value)


def _coerce(tp: Any, value: Any, key: str) -> Any:
    """Convert ``value`` to ``tp`` or raise a ConfigError naming ``key`` and the expected type."""
    origin = get_origin(tp)
    if isinstance(value, _Raw):
        args = get_args(tp) if origin in (Union, types.UnionType) else (tp,)
        if str in args:
            if type(None) in args and value.strip().lower() in ("none", "null"):
                return None
            return str(value)
        value = _parse_raw(value)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        is_none = value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        if is_none and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, key)
            except ConfigError:
                continue
        raise ConfigError(f"config key '{key}': {value!r} is not a {_type_name(tp)}")
    if origin is Literal:
        choices = get_args(tp)
        if value in choices:
            return value
        raise ConfigError(
            f"config key '{key}': {value!r} is not one of {', '.join(map(repr, choices))}"
        )
    if origin is list:
        (inner,) = get_args(tp)
        if isinstance(value, str):
            value = yaml.safe_load(value)
        if isinstance(value, (int, float, str)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key '{key}': {value!r} is not a {_type_name(tp)}")
        return [_coerce(inner, v, key) for v in value]
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"config key '{key}': {value!r} is not a bool (use true or false)")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"config key '{key}': {value!r} is not an int")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                as_float = float(value.replace("_", ""))
            except ValueError:
                as_float = None
            if as_float is not None and as_float.is_integer():
                return int(as_float)
        raise ConfigError(f"config key '{key}': {value!r} is not an int")
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"config key '{key}': {value!r} is not a float")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"config key '{key}': {value!r} is not a float")
    if tp is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"config key '{key}': {value!r} is not a string")
    raise ConfigError(f"config key '{key}': unsupported type {tp!r}")  # pragma: no cover


def _section_classes(cls: type) -> dict[str, type]:
    if not issubclass(cls, _Sectioned):
        return {}
    out: dict[str, type] = {}
    for registry in cls._registry.split("+"):
        out.update(_registered_sections(registry))
    return out


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"config key '{prefix.rstrip('.') or '<root>'}' must be a mapping")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "sections"}
    sections = _section_classes(cls)
    valid = [*fields, *sections]
    unknown = [k for k in data if k not in fields and k not in sections]
    if unknown:
        from explab.registry import did_you_mean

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
            kwargs[name] = _coerce(tp, value, f"{prefix}{name}")
    if sections:
        kwargs["sections"] = {
            name: _build(sec, data.get(name, {}), prefix=f"{prefix}{name}.")
            for name, sec in sections.items()
        }
    return cls(**kwargs)


@dataclass(frozen=True)
class KeyDoc:
    """One config key as `explab config --keys` lists it."""

    key: str
    type: str
    default: Any
    doc: str


_TOOL_COMMENTS = ("noqa", "type:", "pragma", "fmt:")


def field_comments(cls: type) -> dict[str, str]:
    """Each field's meaning: the comment lines right above it in the class's source (and a
    comment on its own line), so the source stays the one place a key is explained."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):  # a subclass's comment wins
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
            comments = {tok.start[0]: tok.string.lstrip("#").strip()
                        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
                        if tok.type == tokenize.COMMENT}
            body = ast.parse(source).body[0]
        except (OSError, TypeError, SyntaxError, tokenize.TokenError):
            continue  # no source (a class made at run time): no meanings
        lines = source.splitlines()
        for node in getattr(body, "body", []):
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
                continue
            n, above = node.lineno - 1, []
            while n >= 1 and lines[n - 1].lstrip().startswith("#"):
                above.insert(0, comments.get(n, ""))
                n -= 1
            above.append(comments.get(node.lineno, ""))
            text = " ".join(c for c in above if c and not c.startswith(_TOOL_COMMENTS))
            if text:
                out[node.target.id] = text
    return out


def key_docs(cls: type | None = None, prefix: str = "") -> list[KeyDoc]:
    """Every key of ``cls`` (default: the whole :class:`Config`, registered sections
    included) with its type, default and meaning, in the order a config.yaml holds them."""
    cls = cls or Config
    hints = typing.get_type_hints(cls)
    notes = field_comments(cls)
    out: list[KeyDoc] = []
    nested: list[tuple[str, type]] = []
    for f in dataclasses.fields(cls):
        tp = hints.get(f.name)
        if f.name == "sections":
            continue
        if dataclasses.is_dataclass(tp):
            nested.append((f.name, tp))
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        out.append(KeyDoc(prefix + f.name, _type_name(tp), default, notes.get(f.name, "")))
    for name, sub in [*nested, *_section_classes(cls).items()]:
        out += key_docs(sub, f"{prefix}{name}.")
    return out


def _show(value: Any) -> str:
    """A value as an override would write it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def describe_keys(section: str | None = None) -> str:
    """``key: type = default`` and its meaning, for every key or those under ``section``
    (``ppo``, ``intrinsic.rnd``, ``top`` for the top level, or one key)."""
    docs = key_docs()
    if section:
        section = section.rstrip(".")
        if section == "top":
            docs = [d for d in docs if "." not in d.key]
        else:
            docs = [d for d in docs if d.key == section or d.key.startswith(section + ".")]
        if not docs:
            from explab.registry import did_you_mean

            names = ["top", *dict.fromkeys(d.key.rsplit(".", 1)[0] for d in key_docs() if "." in d.key)]
            raise ConfigError(did_you_mean("config section", section, names,
                                           "A component of your own needs --import MODULE"))
    lines: list[str] = []
    for d in docs:
        lines.append(f"{d.key}: {d.type} = {_show(d.default)}")
        if d.doc:
            lines += [f"    {line}" for line in textwrap.wrap(d.doc, 92)]
    return "\n".join(lines)


def _deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_overrides(overrides: list[str]) -> dict[str, Any]:
    """Turn ``["ppo.lr=1e-3", "env.num_envs=16"]`` into a nested dict of raw values."""
    nested: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key=value, e.g. ppo.lr=3e-4")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(f"override '{item}' has an empty key part")
        value = _Raw(raw)
        node = nested
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override '{item}' conflicts with an earlier override")
        node[parts[-1]] = value
    return nested


def load_yaml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file '{path}' does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"config file '{path}' is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file '{path}' must hold a mapping of keys at the top level")
    return data


Number = float | int


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    def num(x: float) -> str:
        return str(x) if isinstance(x, int) else f"{x:g}"

    if high is None:
        if low == 0 and low_open:
            return "be positive (> 0)"
        return f"be {'>' if low_open else '>='} {num(low)}"  # type: ignore[arg-type]
    if low is None:
        return f"be {'<' if high_open else '<='} {num(high)}"
    return f"lie in {'(' if low_open else '['}{num(low)}, {num(high)}{')' if high_open else ']'}"


def check_range(values: dict[str, Number | list[Number] | None], low: float | None = None,
                high: float | None = None, *, low_open: bool = False, high_open: bool = False,
                hint: str = "", kind: str = "config key") -> None:
    """One line naming the first key outside ``low``..``high`` and the range it must lie in,
    so that every section (a component of your own included) reports bad values alike, before
    a library deep inside raises. Bounds are inclusive unless ``low_open``/``high_open``;
    ``None`` (unset) passes, NaN never does; a list value is checked element by element
    (layer sizes). ``hint`` is appended: what the bounds mean, or the fix. ``kind`` names what
    the keys are (the CLI's ``option`` for its own arguments)."""
    for key, value in values.items():
        if value is None:
            continue
        for v in value if isinstance(value, list) else [value]:
            ok = not math.isnan(v)
            if low is not None:
                ok = ok and (v > low if low_open else v >= low)
            if high is not None:
                ok = ok and (v < high if high_open else v <= high)
            if not ok:
                what = f"every entry of {kind} '{key}'" if isinstance(value, list) else f"{kind} '{key}'"
                raise ConfigError(f"{what} must {_range_text(low, high, low_open, high_open)}, got "
                                  f"{value}{f' ({hint})' if hint else ''}")


def check_positive(values: dict[str, Number | list[Number] | None]) -> None:
    """One line per key that must be positive; ``None`` means unset and passes."""
    check_range(values, 0, low_open=True)


def check_unit(values: dict[str, Number | None], hint: str = "") -> None:
    """Discounts, lambdas, fractions and loss weights: each must lie in [0, 1]."""
    check_range(values, 0, 1, hint=hint)


def validate(cfg: Config) -> Config:
    """Checks across keys that the types alone cannot express. The common ones are here; the
    suite, the learner and the intrinsic method check their own sections (each section
    dataclass may define ``check(cfg)``), and fill in the defaults that depend on others."""
    from explab.registry import LEARNERS, METHODS, SUITES

    cfg.check()
    cfg.env.check(cfg)
    cfg.eval.check(cfg)
    check_device(cfg.device)
    suite = SUITES.get_or_raise(cfg.suite)
    learner = LEARNERS.get_or_raise(cfg.algo)
    method = None if cfg.intrinsic.method == "none" else METHODS.get_or_raise(cfg.intrinsic.method)
    if cfg.normalize_reward and not getattr(learner, "actor_critic", False):
        raise ConfigError(
            f"config key 'normalize_reward' is for on-policy learners (ppo, a2c); algo={cfg.algo} "
            "learns from replayed rewards. Set normalize_reward=false"
        )
    if cfg.overlap and not getattr(learner, "actor_critic", False):
        raise ConfigError(
            f"config key 'overlap' is for on-policy actor-critic learners (ppo, a2c); algo={cfg.algo} "
            "has no rollout to collect while it learns. Set overlap=false"
        )
    # the suite says which of its settings keeps its envs out of worker processes
    blocker = suite().overlap_unsupported(cfg) if cfg.overlap else None
    if cfg.overlap and (cfg.env.vectorization != "worker" or blocker is not None):
        raise ConfigError(
            "config key 'overlap' needs every env in a worker process, which the collector and the "
            "learner both reach: set env.vectorization=worker, or overlap=false (got "
            + (f"{blocker})" if cfg.env.vectorization == "worker"
               else f"env.vectorization={cfg.env.vectorization})")
        )
    ic = cfg.intrinsic
    if ic.ext_coef is None:
        ic.ext_coef = 1.0 if method is None else 2.0
    if ic.int_coef is None:
        ic.int_coef = 0.0 if method is None else 1.0
    for component, section in ((suite, cfg.suite), (learner, cfg.algo)):
        if getattr(component, "config_class", None) is not None:
            _check_section(getattr(cfg, section), cfg)
    cfg.model.check(cfg)
    suite().check(cfg)
    if ic.warmup_steps is None:
        ic.warmup_steps = 50 * int(getattr(getattr(cfg, cfg.algo, None), "num_steps", 128))
    ic.check(cfg)
    if method is not None and getattr(method, "config_class", None) is not None:
        _check_section(getattr(ic, ic.method), cfg)
    return cfg


def _check_section(section: Any, cfg: Config) -> None:
    check = getattr(section, "check", None)
    if check is not None:
        check(cfg)


def check_device(device: str) -> None:
    import torch

    kind = device.split(":", 1)[0]
    if kind not in ("cpu", "cuda"):
        raise ConfigError(f"config key 'device': '{device}' is not a device. Use cpu, cuda or cuda:N")
    if kind == "cuda" and not torch.cuda.is_available():
        raise ConfigError(
            f"config key 'device': {device} was asked for, but torch sees no CUDA GPU here "
            f"(torch {torch.__version__}). Use device=cpu, or a machine and torch build with CUDA"
        )


#: Keys a resume may change: they leave what is computed alone (total_steps extends the run;
#: every vectorization steps the same envs to the same observations, tests/test_workers.py),
#: except overlap, whose policy lag a sweep turns off where it runs a run per core.
RESUME_KEYS = ("progress", "tensorboard", "torch_threads", "total_steps", "env.vectorization",
               "env.num_workers", "log_every_steps", "overlap")


def flatten(node: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted keys (``ppo.lr``), the way overrides name them."""
    out: dict[str, Any] = {}
    for k, v in node.items():
        out.update(flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def resume_overrides(saved: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A saved config with the overrides a resume accepts; one line naming any other."""
    given = parse_overrides(overrides)
    refused = [k for k in flatten(given) if k not in RESUME_KEYS]
    if refused:
        raise ConfigError(
            f"--resume cannot change {', '.join(repr(k) for k in refused)}: it would change what the "
            f"run computes. A resume accepts {', '.join(RESUME_KEYS)}; for anything else start a new "
            "run (another name= or seed=)"
        )
    return _deep_merge(saved, given)


def build_config(
    preset: dict[str, Any] | None = None,
    file: str | Path | None = None,
    overrides: list[str] | None = None,
    imports: list[str] | None = None,
) -> Config:
    """Preset, then YAML file, then overrides; each later source wins. ``imports`` (the
    CLI's ``--import``) add to the ``imports`` these name."""
    data: dict[str, Any] = dict(preset or {})
    if file is not None:
        data = _deep_merge(data, load_yaml(file))
    if overrides:
        data = _deep_merge(data, parse_overrides(overrides))
    if imports:
        named = _coerce(list[str], data.get("imports") or [], "imports")
        data["imports"] = [*named, *imports]
    return validate(Config.from_dict(data))


def config_yaml(cfg: Config) -> str:
    """The config as a run's ``config.yaml`` holds it (what `explab config` prints)."""
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)


def save_config(cfg: Config, path: str | Path) -> None:
    from explab.core.atomic import atomic_write_text

    atomic_write_text(path, config_yaml(cfg))
