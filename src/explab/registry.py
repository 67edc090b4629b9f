"""Registries of components (suites, learners, intrinsic methods) and the one "did you mean"
message every lookup shares.

A registry is a live ``dict`` of name -> class: registering a component from outside the
package (``METHODS["count"] = Count``, or the :meth:`Registry.register` decorator) makes it
known at once to config validation, the CLI and checkpoints. A component class may carry a
``config_class`` (a dataclass): that becomes its config section, typed and saved in
``config.yaml`` like the built-in ones.

Built-in components register themselves when their modules are imported;
:func:`load_components` imports them all, then every ``explab.plugins`` entry point and the
modules a config names in ``imports``, so a run that used a plugin resumes with it.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.abc
import importlib.util
import re
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym

from explab.errors import ConfigError

T = TypeVar("T")


def did_you_mean(what: str, name: str, choices: Iterable[str], fix: str = "", n: int = 1,
                 show_choices: bool = True) -> str:
    """``unknown <what> 'name'. Did you mean 'x'? Choices: a, b, c.`` plus a fix, if given:
    the one shape of every "unknown name" error (config keys, components, ids, presets)."""
    choices = list(choices)
    close = difflib.get_close_matches(name, choices, n=n)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    text = f"unknown {what} '{name}'.{hint}"
    if show_choices:
        text += f" Choices: {', '.join(choices) or '(none)'}."
    return f"{text} {fix}" if fix else text


class Registry(dict[str, Any]):
    """Name -> component class, looked up with one clear error."""

    def __init__(self, what: str, key: str | None = None) -> None:
        super().__init__()
        self.what = what  # "intrinsic method", "learner", "suite"
        self.key = key  # the config key that names one, for error messages

    def register(self, name: str | None = None) -> Callable[[T], T]:
        """Class decorator: ``@METHODS.register()`` uses the class's ``name`` attribute."""

        def deco(cls: T) -> T:
            self[name or cls.name] = cls
            return cls

        return deco

    def get_or_raise(self, name: str, fix: str = "") -> Any:
        load_components()
        if name not in self:
            prefix = f"config key '{self.key}': " if self.key else ""
            fix = fix or "Register it (see docs/architecture.md), or load its module with --import MODULE"
            raise ConfigError(prefix + did_you_mean(self.what, name, self, fix))
        return self[name]

    def sections(self) -> dict[str, type]:
        """The config sections of the registered components that have one."""
        return {n: c.config_class for n, c in self.items() if getattr(c, "config_class", None)}


#: Where modules that moved now live, old dotted name -> new (the suite packages, issue 43).
#: Runs made before a move name the old modules: pickled env states inside checkpoints (a
#: class by its module, which :mod:`explab.core.safe_pickle` maps through this before its
#: checks) and a config's ``imports``. Importing an old name gives the new module, without a
#: warning, so user code written against the old paths keeps working.
MOVED_MODULES: dict[str, str] = {
    "explab.envs.vizdoom": "explab.envs.doom",
    "explab.envs.gym_suite": "explab.envs.gym",
    "explab.envs.arm_model": "explab.envs.arm.model",
    "explab.envs.lab3d_maps": "explab.envs.lab3d.maps",
    "explab.envs.atlas": "explab.envs.minigrid.atlas",
    "explab.envs.envpool_backend": "explab.envs.minigrid.envpool_backend",
    "explab.envs.fast_obs": "explab.envs.minigrid.fast_obs",
    "explab.envs.features": "explab.envs.minigrid.features",
    "explab.envs.grid_layout": "explab.envs.minigrid.grid_layout",
    "explab.envs.thesis_grids": "explab.envs.minigrid.thesis_grids",
}


def current_module(name: str) -> str:
    """``name``, or where it moved (:data:`MOVED_MODULES`; a submodule of a moved module too)."""
    for old, new in MOVED_MODULES.items():
        if name == old or name.startswith(old + "."):
            return new + name[len(old):]
    return name


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old module name (:data:`MOVED_MODULES`) as the module it moved to: the same
    module object under both names, so its classes keep their new ``__module__``."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if current_module(fullname) == fullname:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: Any) -> Any:
        return importlib.import_module(current_module(spec.name))

    def exec_module(self, module: Any) -> None:
        pass  # already run under its new name


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())


SUITES = Registry("suite")
LEARNERS = Registry("algorithm", key="algo")
METHODS = Registry("intrinsic method", key="intrinsic.method")

_BUILTINS = ("explab.envs", "explab.agents", "explab.intrinsic")
_loaded = False


def load_components(imports: Iterable[str] = ()) -> list[str]:
    """Import the built-in components, the ``explab.plugins`` entry points (once), and
    ``imports``: modules that register components of a user's own. Returns ``imports`` as a
    config should save them (:func:`import_module`), without repeats."""
    global _loaded
    if not _loaded:
        _loaded = True
        for module in _BUILTINS:
            importlib.import_module(module)
        from importlib.metadata import entry_points

        for ep in entry_points(group="explab.plugins"):
            ep.load()
    saved: list[str] = []
    for module in imports:
        saved += [m for m in import_module(module) if m not in saved]
    return saved


def import_module(module: str) -> list[str]:
    """Import a dotted module name, or the path of a ``.py`` file (a package's
    ``__init__.py`` imports the package); once: a file already imported, under its path or
    its name, is not run again (Gymnasium would warn of ids registered twice).

    The working directory is put on ``sys.path`` first, as ``python -m`` would, so a module
    beside the user's script loads. Returns what finds the module again from any directory,
    for a resume: a file's absolute path; for a module found in the working directory, its
    file's (with the dotted name after it when it is a submodule); any other name as is."""
    if "" not in sys.path and str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    try:
        if module.endswith(".py"):
            path = Path(module).expanduser().resolve()
            _import_file(path)
            return [str(path)]
        module = current_module(module)
        importlib.import_module(module)
    except ImportError as err:
        raise ConfigError(
            f"cannot import module '{module}' ({err}). Check the name, and that its folder is "
            "on PYTHONPATH (run from the folder that holds it)"
        ) from None
    top = module.split(".")[0]
    file = getattr(sys.modules.get(top), "__file__", None)
    if file is None:
        return [module]
    path = Path(file).resolve()
    home = path.parent.parent if path.name == "__init__.py" else path.parent
    if home != Path.cwd().resolve():
        return [module]
    return [str(path)] if module == top else [str(path), module]


def _import_file(path: Path) -> None:
    """Run a ``.py`` file as a module (named after it, or after its package's folder), unless
    a module imported from that file already exists."""
    for mod in list(sys.modules.values()):
        file = getattr(mod, "__file__", None)
        if file and file.endswith(path.name) and Path(file).resolve() == path:
            return
    if not path.is_file():
        raise ImportError(f"no file '{path}'")
    package = path.name == "__init__.py"
    name = path.parent.name if package else path.stem
    spec = importlib.util.spec_from_file_location(
        name, path, submodule_search_locations=[str(path.parent)] if package else None)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load '{path}'")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise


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
    load_components()
    return word.split(":", 1)[0] in SUITES or bool(_GYM_ID.fullmatch(word)) or word in gym.registry
