"""Reading safetensors weights into a module without trusting them: names, shapes and dtypes from the header
first (nothing loaded), then finite values. Nothing is ever unpickled.

A tensor must be stored with a dtype of the kind the module's own tensor has: a floating-point parameter takes
float16, bfloat16, float32 or float64 (never complex, float8, integers or bools), an integer buffer an integer
dtype, a bool buffer bool. Every refusal is one line naming the file and the tensor.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from safetensors import SafetensorError, safe_open

from affordhub.errors import AffordhubError

# safetensors header dtypes -> the kind of torch tensor they may fill.
_STORED_KIND = {
    **dict.fromkeys(("F16", "BF16", "F32", "F64"), "floating-point"),
    **dict.fromkeys(("I8", "I16", "I32", "I64", "U8"), "integer"),
    "BOOL": "bool",
}


class WeightsError(AffordhubError, ValueError):
    """A weights file that is unreadable or does not fit the module; the message names the file."""


def _kind(dtype: torch.dtype) -> str:
    if dtype == torch.bool:
        return "bool"
    if dtype.is_floating_point:
        return "floating-point"
    return "complex" if dtype.is_complex else "integer"


def _header(path: str, error: type[Exception]) -> dict[str, tuple[tuple[int, ...], str]]:
    """Name -> (shape, safetensors dtype) of every tensor in `path`, read from its header only."""
    try:
        with safe_open(path, framework="pt", device="cpu") as f:
            slices = {name: f.get_slice(name) for name in f.keys()}  # noqa: SIM118 (safe_open is not iterable)
            return {name: (tuple(part.get_shape()), part.get_dtype()) for name, part in slices.items()}
    except (SafetensorError, OSError, ValueError) as e:
        raise error(f"{path}: not a readable safetensors file ({e})") from e


def check_weights_header(
    path: str,
    expected: Mapping[str, torch.Tensor],
    strict: bool = True,
    error: type[Exception] = WeightsError,
    model: str = "the model",
) -> None:
    """Raise `error` unless the tensors of `path` have the names, shapes and dtype kinds of `expected`.

    `expected` may live on the meta device (nothing is allocated); `strict=False` tolerates missing and
    unexpected names, never a wrong shape or dtype. `model` names what `expected` describes, for the message.
    """
    stored = _header(path, error)
    missing = sorted(set(expected) - set(stored))
    unexpected = sorted(set(stored) - set(expected))
    if strict and (missing or unexpected):
        raise error(
            f"{path}: tensors do not match {model}"
            + (f"; missing: {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}" if missing else "")
            + (
                f"; unexpected: {', '.join(unexpected[:5])}{' ...' if len(unexpected) > 5 else ''}"
                if unexpected
                else ""
            )
        )
    for name, (shape, dtype) in stored.items():
        if name not in expected:
            continue
        if shape != tuple(expected[name].shape):
            raise error(f"{path}: tensor {name} has shape {shape}, the model expects {tuple(expected[name].shape)}")
        wanted = _kind(expected[name].dtype)
        if _STORED_KIND.get(dtype) != wanted:
            raise error(
                f"{path}: tensor {name} is stored as {dtype}, the model expects a {wanted} tensor "
                f"({str(expected[name].dtype).removeprefix('torch.')})"
            )


def read_weights(
    path: str,
    expected: Mapping[str, torch.Tensor],
    strict: bool = True,
    error: type[Exception] = WeightsError,
    model: str = "the model",
) -> dict[str, torch.Tensor]:
    """The tensors of `path` that `expected` names, checked by `check_weights_header` and then for NaN or
    infinite values; ready for `module.load_state_dict(tensors, strict=strict)`."""
    check_weights_header(path, expected, strict, error, model)
    try:
        with safe_open(path, framework="pt", device="cpu") as f:
            tensors = {name: f.get_tensor(name) for name in f.keys() if name in expected}  # noqa: SIM118
    except (SafetensorError, OSError, ValueError) as e:
        raise error(f"{path}: not a readable safetensors file ({e})") from e
    for name, tensor in tensors.items():
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise error(f"{path}: tensor {name} has NaN or infinite values")
    return tensors


def load_weights(
    module: torch.nn.Module, path: str, strict: bool = True, error: type[Exception] = WeightsError
) -> None:
    """Load the safetensors file `path` into `module` after `read_weights`'s checks."""
    module.load_state_dict(read_weights(path, module.state_dict(), strict, error), strict=strict)
