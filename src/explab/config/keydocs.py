"""Every config key's type, default and meaning (``explab config --keys``), the meaning read
from the comment above its field in the source, so the source stays the one place a key is
explained."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
import typing
from dataclasses import dataclass
from typing import Any

from explab.config.parse import type_name
from explab.config.schema import Config, section_classes
from explab.errors import ConfigError
from explab.registry import did_you_mean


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
        out.append(KeyDoc(prefix + f.name, type_name(tp), default, notes.get(f.name, "")))
    for name, sub in [*nested, *section_classes(cls).items()]:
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
            names = ["top", *dict.fromkeys(d.key.rsplit(".", 1)[0] for d in key_docs() if "." in d.key)]
            raise ConfigError(did_you_mean("config section", section, names,
                                           "A component of your own needs --import MODULE"))
    lines: list[str] = []
    for d in docs:
        lines.append(f"{d.key}: {d.type} = {_show(d.default)}")
        if d.doc:
            lines += [f"    {line}" for line in textwrap.wrap(d.doc, 92)]
    return "\n".join(lines)
