"""argparse options from a dataclass of arguments, its field docstrings as help texts.

The training, pruning and export scripts each declare their options once, CleanRL style, as
a dataclass whose fields carry a docstring. :func:`add_dataclass_arguments` turns each
field ``some_name: T = default`` into ``--some-name`` with that docstring as help, so the
help text and the default live in one place.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")

_SCALARS: dict[str, Callable[[str], Any]] = {"int": int, "float": float, "str": str}


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass (the string literal right after each field)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, following in itertools.pairwise(body):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
            ):
                docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def _optional(convert: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        return None if text.lower() == "none" else convert(text)

    parse.__name__ = getattr(convert, "__name__", "value")
    return parse


def add_dataclass_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type,
    *,
    skip: Iterable[str] = (),
    choices: Mapping[str, Iterable[Any]] | None = None,
    required: Iterable[str] = (),
) -> None:
    """Add ``--field-name`` for every field of dataclass ``cls`` not in ``skip``.

    ``bool`` fields become ``--name / --no-name``; ``X | None`` fields also accept "none".
    Help texts are the field docstrings, followed by the default unless the docstring states
    it (``(default: ...)``); a field in ``required`` must be given.
    """
    docs = field_docs(cls)
    choices = choices or {}
    skipped, needed = set(skip), set(required)
    for item in dataclasses.fields(cls):
        if item.name in skipped:
            continue
        annotation = str(item.type).replace(" ", "")
        optional = annotation.endswith("|None")
        base = annotation.removesuffix("|None")
        default = item.default if item.default is not dataclasses.MISSING else None
        help_text = _help_text(docs.get(item.name, ""), item.name in needed)
        flag = "--" + item.name.replace("_", "-")
        if base == "bool":
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=help_text
            )
            continue
        if base not in _SCALARS:
            raise TypeError(f"field {cls.__name__}.{item.name} has unsupported type {item.type!r}")
        convert = _SCALARS[base]
        parser.add_argument(
            flag,
            type=_optional(convert) if optional else convert,
            default=default,
            required=item.name in needed,
            choices=list(choices[item.name]) if item.name in choices else None,
            help=help_text,
            metavar=None if item.name in choices else base.upper(),
        )


def _help_text(doc: str, required: bool) -> str:
    """argparse help of a field documented ``doc``: the default appended unless ``doc``
    states it or the option is required."""
    text = doc.replace("%", "%%")
    if required:
        return f"{text} (required)"
    if "(default" in doc:
        return text
    return text + " (default: %(default)s)"


def dataclass_from_namespace(cls: type[T], namespace: argparse.Namespace) -> T:
    """Build ``cls`` from the attributes of ``namespace`` that name its fields."""
    values = {
        f.name: getattr(namespace, f.name)
        for f in dataclasses.fields(cls)
        if hasattr(namespace, f.name)
    }
    return cls(**values)
