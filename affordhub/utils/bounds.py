"""Checked ranges of the numbers that size memory or work: config fields (a checkpoint's config.json is input)
and the arguments of goal sampling (a study request or a CLI flag is input).

Each check raises one line naming the field or argument, the allowed range and the value it got.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

from affordhub.errors import AffordhubError

# Sampling divides logits by the temperature: below this, float32 logits overflow to inf and the softmax to NaN.
MIN_TEMPERATURE = 1e-3
MAX_TEMPERATURE = 100.0
MAX_NUM_SAMPLES = 1024  # goals per image of one call: each is a full autoregressive decode


class SamplingError(AffordhubError, ValueError):
    """A goal-sampling argument outside what a sampler can use (non-finite, too small or too large)."""


def _is_integer(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_int_fields(config: object, ranges: Mapping[str, tuple[int, int]]) -> None:
    """Raise ValueError naming the first field of `config` that is not an integer in its closed range."""
    for name, (low, high) in ranges.items():
        value = getattr(config, name)
        if type(value) is not int or not low <= value <= high:
            raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")


def check_float_fields(
    config: object, ranges: Mapping[str, tuple[float, float]], optional: tuple[str, ...] = ()
) -> None:
    """Raise ValueError naming the first field of `config` that is not a finite number in its closed range
    (the fields named in `optional` may also be None)."""
    for name, (low, high) in ranges.items():
        value = getattr(config, name)
        if value is None and name in optional:
            continue
        if type(value) not in (int, float) or not math.isfinite(value) or not low <= value <= high:
            allowed = f"[{low:g}, {high:g}]" + (" or null" if name in optional else "")
            raise ValueError(f"{name} must be a number in {allowed}, got {value!r}")


def check_sampling_arguments(
    num_samples: int,
    temperature: float,
    top_k: int | None = None,
    top_p: float | None = None,
    copy_bias: float = 0.0,
) -> None:
    """Raise `SamplingError` unless the arguments of a `sample_goals` call are in range.

    `temperature` is 0 (greedy) or a finite number in [MIN_TEMPERATURE, MAX_TEMPERATURE]; `num_samples` an
    integer in [1, MAX_NUM_SAMPLES]; `top_k` None or an integer >= 1; `top_p` None or in (0, 1]; `copy_bias` finite.
    """
    if not _is_integer(num_samples) or not 1 <= num_samples <= MAX_NUM_SAMPLES:
        raise SamplingError(f"num_samples must be an integer in [1, {MAX_NUM_SAMPLES}], got {num_samples!r}")
    if not _is_number(temperature) or not (temperature == 0 or MIN_TEMPERATURE <= temperature <= MAX_TEMPERATURE):
        raise SamplingError(
            f"temperature must be 0 (greedy) or a number in [{MIN_TEMPERATURE:g}, {MAX_TEMPERATURE:g}], got {temperature!r}"
        )
    if top_k is not None and (not _is_integer(top_k) or top_k < 1):
        raise SamplingError(f"top_k must be an integer >= 1 (or none), got {top_k!r}")
    if top_p is not None and (not _is_number(top_p) or not 0 < top_p <= 1):
        raise SamplingError(f"top_p must be a number in (0, 1] (or none), got {top_p!r}")
    if not _is_number(copy_bias) or not math.isfinite(copy_bias):
        raise SamplingError(f"copy_bias must be a finite number, got {copy_bias!r}")
