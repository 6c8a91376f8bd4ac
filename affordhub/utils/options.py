"""Typed options: a dataclass declares them once; its fields become command-line arguments.

    @dataclass(frozen=True)
    class SplitOptions:
        split: str = option("train", "annotation split to convert", choices=("train", "test"))

    add_arguments(parser, SplitOptions)           # --split {train,test}
    options = from_arguments(SplitOptions, args)  # SplitOptions(split=...)

A field's type picks the argument's: `bool` -> a `store_true` flag (default False), `int` / `float` / `str`
(or `X | None`) -> a typed value; a field without a default is a required argument.

Every number that sizes memory or work has bounds: `option(..., low=1, high=10**6)` (or `number(int, 1, 10**6)`
as the `type=` of a hand-written argparse argument) refuses a value outside [low, high] while the command line
is parsed, and a float must be finite (`nan`, `inf` are refused), so no command starts with an absurd
size. Code that builds an options dataclass directly checks it with `check_bounds`.

Named presets: `add_arguments(parser, Options, preset="--recipe")` makes every argument default to "not given",
and `from_arguments(Options, args, base=PRESETS[args.recipe])` lays the given ones over the preset.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Callable
from typing import Any

from affordhub.errors import AffordhubError


class OptionError(AffordhubError, ValueError):
    """An option value outside its bounds (or not a finite number)."""


def option(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    choices: tuple | None = None,
    metavar: str | None = None,
    low: float | None = None,
    high: float | None = None,
    aliases: tuple[str, ...] = (),
) -> Any:
    """A dataclass field with its command-line help (and choices, for numbers the bounds [low, high], and further
    flag names such as `--ensemble`)."""
    metadata = {"help": help, "choices": choices, "metavar": metavar, "low": low, "high": high, "aliases": aliases}
    return dataclasses.field(default=default, metadata=metadata)


def bounds_problem(value: Any, low: float | None, high: float | None) -> str | None:
    """Why the number `value` is not a finite number in [low, high] (None: it is)."""
    if isinstance(value, float) and not math.isfinite(value):
        return f"must be a finite number, got {value}"
    if (low is not None and value < low) or (high is not None and value > high):
        return f"must be in [{'-inf' if low is None else low}, {'inf' if high is None else high}], got {value}"
    return None


def number(kind: type, low: float | None = None, high: float | None = None) -> Callable[[str], Any]:
    """An argparse `type=` that parses `kind` (int or float) and refuses non-finite values or ones outside [low, high]."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        problem = bounds_problem(value, low, high)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def field_bounds(options_class: type, name: str) -> tuple[float | None, float | None]:
    """(low, high) that the field `name` of the options dataclass `options_class` declares."""
    (field,) = [f for f in dataclasses.fields(options_class) if f.name == name]
    return field.metadata.get("low"), field.metadata.get("high")


def bounds_problems(options: Any) -> list[str]:
    """`--field must be ...` for each numeric field of the options dataclass instance `options` out of its bounds."""
    problems = []
    for field in dataclasses.fields(options):
        value = getattr(options, field.name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        problem = bounds_problem(value, field.metadata.get("low"), field.metadata.get("high"))
        if problem:
            problems.append(f"--{field.name.replace('_', '-')} {problem}")
    return problems


def check_bounds(options: Any) -> None:
    """Raise OptionError when a numeric field of the options dataclass instance `options` is out of its bounds."""
    problems = bounds_problems(options)
    if problems:
        raise OptionError("; ".join(problems))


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
            low, high = field.metadata.get("low"), field.metadata.get("high")
            kwargs["type"] = number(kind, low, high) if kind in (int, float) else kind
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
    """The `options_class` instance of arguments parsed with `add_arguments` (its bounds checked); with `base` (a
    preset, for arguments added with `preset=`), `base` with the arguments that were given."""
    values = {field.name: getattr(args, field.name) for field in dataclasses.fields(options_class)}
    if base is None:
        options = options_class(**values)
    else:
        options = dataclasses.replace(base, **{name: value for name, value in values.items() if value is not None})
    check_bounds(options)
    return options
