"""Typed options: a dataclass declares them once; its fields become command-line arguments.

    @dataclass(frozen=True)
    class SplitOptions:
        split: str = option("train", "annotation split to convert", choices=("train", "test"))

    add_arguments(parser, SplitOptions)           # --split {train,test}
    options = from_arguments(SplitOptions, args)  # SplitOptions(split=...)

A field's type picks the argument's: `bool` -> a `store_true` flag (default False), `int` / `float` / `str`
(or `X | None`) -> a typed value; a field without a default is a required argument.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from typing import Any


def option(
    default: Any = dataclasses.MISSING, help: str = "", *, choices: tuple | None = None, metavar: str | None = None
) -> Any:
    """A dataclass field with its command-line help (and choices)."""
    metadata = {"help": help, "choices": choices, "metavar": metavar}
    return dataclasses.field(default=default, metadata=metadata)


def _value_type(annotation: Any) -> Any:
    """`int | None` -> int; `int` -> int."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        (value,) = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        return value
    return annotation


def add_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, options_class: type) -> None:
    """Add one `--field-name` argument per field of the dataclass `options_class`."""
    hints = typing.get_type_hints(options_class)
    for field in dataclasses.fields(options_class):
        kind = _value_type(hints[field.name])
        kwargs: dict[str, Any] = {"dest": field.name, "help": field.metadata.get("help", "")}
        if kind is bool:
            if field.default is not False:
                raise TypeError(f"{options_class.__name__}.{field.name}: a bool option must default to False")
            kwargs["action"] = "store_true"
        else:
            kwargs["type"] = kind
            for key in ("choices", "metavar"):
                if field.metadata.get(key) is not None:
                    kwargs[key] = field.metadata[key]
            if field.default is dataclasses.MISSING:
                kwargs["required"] = True
            else:
                kwargs["default"] = field.default
        parser.add_argument("--" + field.name.replace("_", "-"), **kwargs)


def from_arguments(options_class: type, args: argparse.Namespace) -> Any:
    """The `options_class` instance of arguments parsed with `add_arguments`."""
    return options_class(**{field.name: getattr(args, field.name) for field in dataclasses.fields(options_class)})
