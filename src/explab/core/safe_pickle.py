"""Unpickling with an allowlist, for the env states inside checkpoints.

``pickle.loads`` calls whatever a blob names, so a crafted checkpoint could run any code on
resume. :func:`safe_loads` resolves each global a blob asks for and admits it only if it is

- a class (not a function) whose own ``__module__`` lies under one of the allowed package
  prefixes and outside :data:`DENIED_MODULES`;
- a ``staticmethod`` on such a class, written ``Class.name`` (MiniGrid pickles each env's
  ``_gen_mission`` this way);
- one of the few exact names in :data:`HARMLESS_GLOBALS` (numpy's array and RNG rebuilders,
  ``_codecs.encode`` for bytes in protocol-2 pickles, a handful of builtin containers).

Admitting every name under a module prefix would not be safe: ``numpy.testing`` has a
function that ``exec``s a string, ``gymnasium.envs.registration.load_env_creator("os:system")``
returns ``os.system`` for the next REDUCE to call, and a dotted name such as
``minigrid.envs.babyai.core.verifier`` + ``os.system`` reaches through a module's imports.
Hence classes only, checked by where they are defined, not by the name they were reached by.
"""

from __future__ import annotations

import _compat_pickle
import io
import pickle
import sys
from typing import Any

from explab.errors import CheckpointError
from explab.registry import current_module

#: Exact ``(module, name)`` globals admitted whatever the prefixes; each is harmless to call
#: with any arguments, since every callable it could be handed was itself admitted.
HARMLESS_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    {
        # numpy arrays, scalars and RNGs (numpy 2 spells ``_core``, numpy 1 ``core``)
        *((m, n) for m in ("numpy._core.multiarray", "numpy.core.multiarray") for n in ("_reconstruct", "scalar")),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random._pickle", "__randomstate_ctor"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
        # bytes in protocol-2 pickles; containers older protocols spell as calls
        ("_codecs", "encode"),
        ("builtins", "set"),
        ("builtins", "frozenset"),
        ("builtins", "bytearray"),
        ("builtins", "complex"),
        ("builtins", "slice"),
        ("builtins", "range"),
        ("builtins", "object"),
        ("copyreg", "_reconstructor"),
        ("collections", "OrderedDict"),
        ("collections", "deque"),
    }
)

#: Modules under an allowed prefix whose classes act on the outside world when built or called
#: (write files, spawn processes, run tests or scripts, open windows, touch raw memory). A class
#: defined in one, or deriving from a class defined in one, is never admitted.
DENIED_MODULES: tuple[str, ...] = (
    "numpy.testing",
    "numpy.f2py",
    "numpy.distutils",
    "numpy.ctypeslib",
    "numpy.lib._datasource",
    "numpy._core.memmap",
    "numpy.core.memmap",
    "numpy._core._internal",
    "numpy._pytesttester",
    "gymnasium.vector",
    "gymnasium.wrappers.vector",
    "gymnasium.wrappers.rendering",
    "gymnasium.utils.play",
    "gymnasium.utils.save_video",
    "gymnasium.utils.performance",
    "minigrid.manual_control",
    "minigrid.benchmark",
    "explab.envs.workers",
    "explab.envs.minigrid.envpool_backend",
)

#: Classes that numpy re-exports under ``numpy`` (their ``__module__``), so the module check
#: above does not see where they live: ``memmap`` creates or truncates the file it is given.
DENIED_CLASSES: frozenset[str] = frozenset({"numpy.memmap", "numpy.lib.npyio.DataSource"})


class UnsafePickleError(CheckpointError):
    """A pickled blob asked for a global outside the allowlist; nothing in it was run."""


def _under(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


class _AllowlistUnpickler(pickle.Unpickler):
    def __init__(self, blob: bytes, allowed: tuple[str, ...], names: frozenset[tuple[str, str]]) -> None:
        super().__init__(io.BytesIO(blob))
        self.allowed = allowed
        self.names = names

    def _refuse(self, module: str, name: str, why: str) -> UnsafePickleError:
        return UnsafePickleError(
            f"refused to unpickle global '{module}.{name}' ({why}). explab only loads pickles "
            f"of classes from {', '.join(self.allowed)}; this data may have been crafted to run "
            "code, and nothing in it was run"
        )

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 spellings (``__builtin__``, ``copy_reg``) in protocol <3 pickles, mapped as
        # the stdlib does, so the checks below see the modules that would be imported.
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        # A module of explab's that has moved since the blob was written (registry.MOVED_MODULES),
        # named where it is now, so the checks below see the module that would be imported.
        module = current_module(module)
        if (module, name) in self.names:
            return super().find_class(module, name)
        if not _under(module, self.allowed):
            raise self._refuse(module, name, "its module is not on the allowlist")
        if _under(module, DENIED_MODULES) or "__main__" in module.split("."):
            raise self._refuse(module, name, "its module has side effects")
        parts = name.split(".")
        if len(parts) > 2 or any(p.startswith("__") for p in parts):
            raise self._refuse(module, name, "only a class or Class.staticmethod is admitted")
        if module not in sys.modules:
            try:
                __import__(module)
            except ImportError as err:
                raise self._refuse(module, name, f"cannot import it: {err}") from None
        cls = getattr(sys.modules[module], parts[0], None)
        if not isinstance(cls, type):
            raise self._refuse(module, name, "not a class")
        home = getattr(cls, "__module__", "") or ""
        if not _under(home, self.allowed):
            raise self._refuse(module, name, f"the class is defined in '{home}'")
        for base in cls.__mro__:
            where = getattr(base, "__module__", "") or ""
            if _under(where, DENIED_MODULES) or f"{where}.{base.__qualname__}" in DENIED_CLASSES:
                raise self._refuse(module, name, f"it is or derives from {where}.{base.__qualname__}, which has side effects")
        if len(parts) == 1:
            return cls
        raw = next((vars(c)[parts[1]] for c in cls.__mro__ if parts[1] in vars(c)), None)
        if not isinstance(raw, staticmethod):
            raise self._refuse(module, name, "not a staticmethod of an allowed class")
        return getattr(cls, parts[1])

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError("refused a pickle with persistent ids; explab never writes them")


def safe_loads(
    blob: bytes,
    allowed: tuple[str, ...],
    names: frozenset[tuple[str, str]] = HARMLESS_GLOBALS,
) -> Any:
    """``pickle.loads(blob)`` that admits only classes from the ``allowed`` package prefixes
    (plus the exact ``names``); raises :class:`UnsafePickleError` naming anything else, and
    :class:`CheckpointError` for a blob that is damaged."""
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise CheckpointError(f"expected pickled bytes, got a {type(blob).__name__}")
    try:
        return _AllowlistUnpickler(bytes(blob), tuple(allowed), names).load()
    except UnsafePickleError:
        raise
    except Exception as err:  # noqa: BLE001  (a damaged pickle raises many types)
        raise CheckpointError(
            f"a pickled env state is corrupt or truncated ({type(err).__name__}: {err})"
        ) from None
