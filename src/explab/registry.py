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
import importlib.util
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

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


SUITES = Registry("suite")
LEARNERS = Registry("algorithm", key="algo")
METHODS = Registry("intrinsic method", key="intrinsic.method")

_BUILTINS = ("explab.envs", "explab.agents", "explab.intrinsic")
_loaded = False


def load_components(imports: Iterable[str] = ()) -> None:
    """Import the built-in components, the ``explab.plugins`` entry points (once), and
    ``imports``: modules that register components of a user's own."""
    global _loaded
    if not _loaded:
        _loaded = True
        for module in _BUILTINS:
            importlib.import_module(module)
        from importlib.metadata import entry_points

        for ep in entry_points(group="explab.plugins"):
            ep.load()
    for module in imports:
        import_module(module)


def import_module(module: str) -> None:
    """A dotted module name, or the path of a ``.py`` file. The working directory is put on
    ``sys.path`` first, as ``python -m`` would, so a module beside the user's script loads."""
    import sys
    from pathlib import Path

    if "" not in sys.path and str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    try:
        if module.endswith(".py"):
            path = Path(module)
            spec = importlib.util.spec_from_file_location(path.stem, path)
            if spec is None or spec.loader is None or not path.is_file():
                raise ImportError(f"no file '{module}'")
            mod = importlib.util.module_from_spec(spec)
            sys.modules[path.stem] = mod
            spec.loader.exec_module(mod)
        else:
            importlib.import_module(module)
    except ImportError as err:
        raise ConfigError(
            f"cannot import module '{module}' ({err}). Check the name, and that its folder is "
            "on PYTHONPATH (run from the folder that holds it)"
        ) from None
