"""Load `.npy` files that hold pickled object arrays without executing arbitrary code.

`np.save` of a list of dicts writes an npy header followed by a pickle of an object ndarray.
`np.load(allow_pickle=True)` would run whatever that pickle asks for; `load_npy_restricted`
rebuilds only plain data (numpy arrays/scalars/dtypes, dict, list, tuple, set, numbers, strings)
and refuses every other global with `UnsafePickleError`.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from affordhub.errors import AffordhubError

# (module, name) pairs a data-only numpy pickle needs. NumPy 1.x pickles say `numpy.core`,
# NumPy 2.x pickles say `numpy._core`; both resolve to the same functions.
_NUMPY_GLOBALS = {
    ("multiarray", "_reconstruct"): np._core.multiarray._reconstruct,
    ("multiarray", "scalar"): np._core.multiarray.scalar,
    ("numeric", "_frombuffer"): np._core.numeric._frombuffer,
}
_SAFE_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("builtins", "dict"): dict,
    ("builtins", "list"): list,
    ("builtins", "tuple"): tuple,
    ("builtins", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "complex"): complex,
    ("builtins", "bytearray"): bytearray,
    ("collections", "OrderedDict"): dict,
}


class UnsafePickleError(AffordhubError, pickle.UnpicklingError):
    """The pickle asked for a global outside the plain-data allow-list."""


def _codecs_encode(text: str, encoding: str = "utf-8") -> bytes:
    """`_codecs.encode` as protocol-2 pickles use it to rebuild bytes, limited to text codecs."""
    if encoding not in ("latin1", "latin-1", "utf-8", "utf8"):
        raise UnsafePickleError(f"refusing _codecs.encode with encoding {encoding!r}")
    return text.encode(encoding)


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler whose `find_class` only returns allow-listed plain-data constructors."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("_codecs", "encode"):
            return _codecs_encode
        if (module, name) in _SAFE_GLOBALS:
            return _SAFE_GLOBALS[(module, name)]
        for prefix in ("numpy.core.", "numpy._core."):
            if module.startswith(prefix) and (module[len(prefix) :], name) in _NUMPY_GLOBALS:
                return _NUMPY_GLOBALS[(module[len(prefix) :], name)]
        raise UnsafePickleError(f"refusing to load {module}.{name}: only plain data (numpy arrays, dicts, lists, numbers, strings) is allowed")


def load_npy_restricted(path: str | Path) -> np.ndarray:
    """Read an `.npy` file; object arrays are rebuilt with `RestrictedUnpickler`.

    Raises UnsafePickleError for a pickle that references anything but plain data, and
    ValueError / pickle.UnpicklingError / EOFError for corrupt or truncated files.
    """
    with open(path, "rb") as handle:
        version = np.lib.format.read_magic(handle)
        shape, fortran_order, dtype = np.lib.format._read_array_header(handle, version)
        if not dtype.hasobject:
            handle.seek(0)
            return np.load(handle, allow_pickle=False)
        array = RestrictedUnpickler(io.BufferedReader(handle), encoding="latin1").load()
    if not isinstance(array, np.ndarray):
        raise ValueError(f"pickle holds a {type(array).__name__}, not the array the header announces")
    return array
