"""Typed options: a dataclass declares them once; its fields become command-line arguments.

    @dataclass(frozen=True)
    class SplitOptions:
        split: str = option("train", "annotation split to convert", choices=("train", "test"))

    add_arguments(parser, SplitOptions)           # --split {train,test}
    options = from_arguments(SplitOptions, args)  # SplitOptions(split=...)

A field's type picks the argument's: `bool` -> a `store_true` flag (default False), `int` / `float` / `str`
(or `X | None`) -> a typed value; a field without a default is a required argument.

Named presets: `add_arguments(parser, Options, preset="--recipe")` makes every argument default to "not given",
and `from_arguments(Options, args, base=PRESETS[args.recipe])` lays the given ones over the preset.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from typing import Any


def option(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    choices: tuple | None = None,
    metavar: str | None = None,
    aliases: tuple[str, ...] = (),
) -> Any:
    """A dataclass field with its command-line help (and choices, and further flag names such as `--ensemble`)."""
    metadata = {"help": help, "choices": choices, "metavar": metavar, "aliases": aliases}
    return dataclasses.field(default=default, metadata=metadata)


def _value_type(annotation: Any) -> Any:
    """`int | None` -> int; `int` -> int."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        (value,) = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        return value
    return annotation


def add_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    options_class: type,
    *,
    preset: str | None = None,
    required: tuple[str, ...] = (),
) -> None:
    """Add one `--field-name` argument per field of the dataclass `options_class`.

    `preset`: the flag that names a preset of these options; every argument then defaults to None (not given, the
    preset's value stays) and its help names the field's own default. `required`: fields this command line must give
    although the class has a default for them.
    """
    hints = typing.get_type_hints(options_class)
    for field in dataclasses.fields(options_class):
        kind = _value_type(hints[field.name])
        kwargs: dict[str, Any] = {"dest": field.name, "help": field.metadata.get("help", "")}
        if preset is not None and field.default is not dataclasses.MISSING:
            kwargs["help"] += f" (default: as {preset} sets it; the field's own default: {field.default})"
        if kind is bool:
            if field.default is not False:
                raise TypeError(f"{options_class.__name__}.{field.name}: a bool option must default to False")
            kwargs["action"] = "store_true"
            if preset is not None:
                kwargs["default"] = None
        else:
            kwargs["type"] = kind
            for key in ("choices", "metavar"):
                if field.metadata.get(key) is not None:
                    kwargs[key] = field.metadata[key]
            if field.default is dataclasses.MISSING or field.name in required:
                kwargs["required"] = True
            else:
                kwargs["default"] = None if preset is not None else field.default
        flags = ["--" + field.name.replace("_", "-"), *field.metadata.get("aliases", ())]
        parser.add_argument(*flags, **kwargs)


def from_arguments(options_class: type, args: argparse.Namespace, base: Any = None) -> Any:
    """The `options_class` instance of arguments parsed with `add_arguments`; with `base` (a preset, for arguments
    added with `preset=`), `base` with the arguments that were given."""
    values = {field.name: getattr(args, field.name) for field in dataclasses.fields(options_class)}
    if base is None:
        return options_class(**values)
    return dataclasses.replace(base, **{name: value for name, value in values.items() if value is not None})
