"""The one reflector over the configuration dataclasses: every flag of
:class:`~guidedrl.config.TrainConfig` (nested sections flattened without a prefix) with
its section, type, default and help text. The CLI builds argparse flags from it and
study files check their keys against it, so neither walks the dataclasses on its own.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import types
import typing
from dataclasses import dataclass
from functools import cache
from typing import Any

from guidedrl.config.train import TrainConfig, section_classes


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Docstrings written under dataclass fields (the string literal after each field)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


@dataclass(frozen=True)
class Flag:
    """One configurable field."""

    name: str  # the field's name; the flag is --name-with-dashes
    section: str | None  # "sac", "td3", "guided", or None for a TrainConfig field
    owner: type  # the dataclass that declares it
    type: Any  # the type hint, with ``| None`` removed
    optional: bool  # the hint allowed None (the default then depends on other fields)
    default: Any
    help: str

    @property
    def dest(self) -> str:
        """``section.name`` or ``name``: where a parsed value goes."""
        return f"{self.section}.{self.name}" if self.section else self.name

    def coerce(self, value: Any) -> Any:
        """``value`` as this flag's type, from a parsed file (TOML: bool, int, float,
        str, list); ValueError with the reason for a value of another type."""
        tp = self.type
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if tp is bool:
            if not isinstance(value, bool):
                raise ValueError(f"expected true or false, got {value!r}")
            return value
        if tp is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"expected an integer, got {value!r}")
            return value
        if tp is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"expected a number, got {value!r}")
            return float(value)
        if tp is str:
            if not isinstance(value, str):
                raise ValueError(f"expected a string, got {value!r}")
            return value
        if origin is typing.Literal:
            if value not in args:
                raise ValueError(f"expected one of {', '.join(map(str, args))}, got {value!r}")
            return value
        if origin is tuple:
            if not isinstance(value, list) or any(
                isinstance(v, bool) or not isinstance(v, int) for v in value
            ):
                raise ValueError(f"expected a list of integers, got {value!r}")
            return tuple(value)
        raise TypeError(f"no mapping from a file value for type {tp}")  # a programming error


def _unwrap(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args:
        return next(a for a in args if a is not type(None)), True
    return tp, False


def _flags_of(cls: type, section: str | None) -> list[Flag]:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp, optional = _unwrap(hints[f.name])
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out.append(Flag(f.name, section, cls, tp, optional, default, docs.get(f.name, "")))
    return out


@cache
def sections() -> dict[str, type]:
    """``{field name: section class}`` for the nested sections of TrainConfig."""
    return section_classes()


@cache
def flags() -> dict[str, Flag]:
    """Every flag by field name, TrainConfig's own fields first, then each section's."""
    out: dict[str, Flag] = {}
    subs = sections()
    for flag in _flags_of(TrainConfig, None):
        if flag.name not in subs:
            out[flag.name] = flag
    for name, cls in subs.items():
        for flag in _flags_of(cls, name):
            out[flag.name] = flag
    return out
