"""Load `.npy` files that hold pickled object arrays without executing code or trusting raw memory.

`np.save` of a list of dicts writes an npy header followed by a pickle of an object ndarray.
`np.load(allow_pickle=True)` would run whatever that pickle asks for; `load_npy_restricted`
rebuilds only plain data (numpy arrays/scalars/dtypes, dict, list, tuple, set, numbers, strings)
and refuses everything else with `UnsafePickleError`.

Allow-listing names is not enough on its own: numpy's own `dtype.__setstate__` and
`ndarray.__setstate__` trust their state, so a pickle made only of allow-listed names can give an
object dtype flags that make `ndarray.__setstate__` take 8 raw bytes as a `PyObject*` (a forged
pointer: a crash, or worse). So the unpickler here also checks every step that builds numpy data:
- `numpy.dtype(...)` only for simple type strings (bool, integers, floats, complex, bytes, str,
  void, object), always as a fresh copy, and a dtype's BUILD state must be exactly the state numpy
  itself pickles for that dtype in one of its byte orders ('<' or '>' only where the type has one:
  multi-byte numbers and str; an object dtype byte-swapped to '>O' would crash numpy);
- an object array is only filled from a list of Python objects (never from raw bytes), any other
  array only from a byte string of exactly the announced size;
- `_reconstruct` only makes the empty placeholder numpy pickles start from (no allocation from a
  declared shape), and `numpy.ndarray` itself can never be called;
- NEWOBJ / OBJ / INST opcodes (instances of arbitrary classes) are refused;
- what the pickle builds is bounded: every constructor call (`list(L)` copies L, a memo'd byte string
  can fill many arrays) is charged its result's size against a budget proportional to the file, so a
  small file cannot grow into gigabytes without reading them.
"""

from __future__ import annotations

import _compat_pickle
import math
import os
import pickle
import re
import struct
import sys
import tokenize
from pathlib import Path
from typing import Any

import numpy as np

from affordhub.errors import AffordhubError


class UnsafePickleError(AffordhubError, pickle.UnpicklingError):
    """The pickle asked for something outside plain data (a global, a raw object buffer, forged dtype state)."""


# Type strings `numpy.dtype` may be rebuilt from: what numpy pickles plain dtypes as ('f8', 'O8', 'S10', 'b1', ...).
_SIMPLE_DTYPE = re.compile(r"[biufcSUVO][0-9]{0,10}")


def _plain_dtype(obj: Any, align: bool = False, copy: bool = True) -> np.dtype:
    """`numpy.dtype` as pickles call it, for simple (non-structured, non-datetime) type strings only.

    Always a fresh copy (numpy's pickles ask for one): a BUILD on numpy's shared builtin dtype would change it for
    the whole process.
    """
    if not isinstance(obj, str) or not _SIMPLE_DTYPE.fullmatch(obj):
        raise UnsafePickleError(
            f"refusing numpy.dtype({obj!r}): only simple numeric, string and object dtypes are allowed"
        )
    return np.dtype(obj, align=bool(align), copy=True)


def _empty_array(subtype: Any, shape: Any, typecode: Any) -> np.ndarray:
    """`numpy._core.multiarray._reconstruct`: the empty ndarray a pickle then fills with BUILD."""
    if subtype is not np.ndarray:
        raise UnsafePickleError(f"refusing _reconstruct of {subtype!r}: only numpy.ndarray")
    if not isinstance(shape, tuple) or any(not isinstance(n, int) for n in shape) or math.prod(shape) != 0:
        raise UnsafePickleError(f"refusing _reconstruct with shape {shape!r}: numpy pickles start from an empty array")
    return np.ndarray.__new__(np.ndarray, shape, np.uint8)


def _scalar(dtype: Any, data: Any = None) -> Any:
    """`numpy._core.multiarray.scalar`: a numpy scalar from its exact bytes (object scalars: the object itself)."""
    if not isinstance(dtype, np.dtype):
        raise UnsafePickleError("refusing numpy scalar without a dtype")
    if dtype == np.dtype(object):
        return data
    if dtype.hasobject or not isinstance(data, bytes | str) or len(data) != dtype.itemsize:
        raise UnsafePickleError(f"refusing numpy scalar of {dtype} from {type(data).__name__}")
    return np._core.multiarray.scalar(dtype, data)


def _frombuffer(buffer: Any, dtype: Any, shape: Any, order: Any) -> np.ndarray:
    """`numpy._core.numeric._frombuffer` (protocol 5 pickles), for non-object dtypes of matching size only."""
    if not isinstance(dtype, np.dtype) or dtype.hasobject:
        raise UnsafePickleError("refusing an object array rebuilt from a raw buffer")
    if (
        not isinstance(buffer, bytes | bytearray)
        or not isinstance(shape, tuple)
        or len(buffer) != math.prod(shape) * dtype.itemsize
    ):
        raise UnsafePickleError("refusing _frombuffer whose buffer does not match its shape")
    return np._core.numeric._frombuffer(buffer, dtype, shape, order)


def _bytes(data: Any = b"") -> bytes:
    """`bytes` from bytes only (`bytes(10**12)` would allocate a terabyte)."""
    if not isinstance(data, bytes | bytearray):
        raise UnsafePickleError(f"refusing bytes({type(data).__name__})")
    return bytes(data)


def _bytearray(data: Any = b"") -> bytearray:
    """`bytearray` from bytes only, like `_bytes`."""
    return bytearray(_bytes(data))


def _codecs_encode(text: str, encoding: str = "utf-8") -> bytes:
    """`_codecs.encode` as protocol-2 pickles use it to rebuild bytes, limited to text codecs."""
    if not isinstance(text, str) or encoding not in ("latin1", "latin-1", "utf-8", "utf8"):
        raise UnsafePickleError(f"refusing _codecs.encode with encoding {encoding!r}")
    return text.encode(encoding)


# (module, name) pairs a data-only numpy pickle needs. NumPy 1.x pickles say `numpy.core`,
# NumPy 2.x pickles say `numpy._core`; both resolve to the same checked replacements.
_NUMPY_GLOBALS = {
    ("multiarray", "_reconstruct"): _empty_array,
    ("multiarray", "scalar"): _scalar,
    ("numeric", "_frombuffer"): _frombuffer,
}
_SAFE_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,  # only as `_reconstruct`'s argument: calling it is refused
    ("numpy", "dtype"): _plain_dtype,
    ("builtins", "dict"): dict,
    ("builtins", "list"): list,
    ("builtins", "tuple"): tuple,
    ("builtins", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "complex"): complex,
    ("builtins", "bytes"): _bytes,
    ("builtins", "bytearray"): _bytearray,
    ("collections", "OrderedDict"): dict,
    ("_codecs", "encode"): _codecs_encode,
}
_CALLABLE = {id(value) for value in (*_NUMPY_GLOBALS.values(), *_SAFE_GLOBALS.values()) if value is not np.ndarray}


def _plain_dtype_state(dtype: np.dtype, state: Any) -> tuple:
    """The BUILD state of a simple dtype, if `state` is exactly what numpy pickles for it in some byte order.

    Only multi-byte numbers and str have a byte order ('<' or '>', '=' for the native one); everything else
    (objects, bytes, void, bool, single bytes) is '|'. Anything else is refused, whatever its flags say.
    """
    if not isinstance(state, tuple) or len(state) not in (8, 9) or state[0] not in (3, 4):
        raise UnsafePickleError("refusing numpy.dtype state of an unknown layout")
    byte_order = state[1]
    if byte_order == "=":
        byte_order = "<" if sys.byteorder == "little" else ">"
    swappable = dtype.kind in "iufcU" and dtype.itemsize > 1
    if byte_order not in (("<", ">") if swappable else ("|",)):
        raise UnsafePickleError(f"refusing numpy.dtype state with byte order {state[1]!r} for {dtype.str[1:]}")
    plain = dtype.newbyteorder(byte_order) if swappable else dtype
    canonical = plain.__reduce__()[2]
    if tuple(state[:8]) != canonical or (len(state) == 9 and state[8] is not None):
        raise UnsafePickleError(
            f"refusing numpy.dtype state {state!r}: not the plain {plain.str} dtype numpy pickles as {canonical!r} "
            "(flags, size, alignment, fields, sub-array or metadata changed)"
        )
    return canonical


def _build_array(array: np.ndarray, state: Any, charge) -> None:
    """Fill the empty array from `_reconstruct` with checked BUILD state (version, shape, dtype, fortran, data);
    `charge(nbytes, what)` counts the copy it makes against the pickle's budget before it is made."""
    if not isinstance(state, tuple) or len(state) != 5:
        raise UnsafePickleError("refusing ndarray state of an unknown layout")
    version, shape, dtype, fortran_order, data = state
    if array.size != 0 or version != 1 or not isinstance(dtype, np.dtype) or not isinstance(fortran_order, bool):
        raise UnsafePickleError("refusing ndarray state of an unknown layout")
    if not isinstance(shape, tuple) or any(not isinstance(n, int) or n < 0 for n in shape):
        raise UnsafePickleError(f"refusing ndarray shape {shape!r}")
    count = math.prod(shape)
    if dtype.hasobject:
        if dtype != np.dtype(object) or not isinstance(data, list):
            raise UnsafePickleError("refusing an object array that is not rebuilt from a list of objects")
        if len(data) != count:
            raise UnsafePickleError(f"object array of shape {shape} holds {len(data)} objects")
    elif not isinstance(data, bytes | bytearray | str) or len(data) != count * dtype.itemsize:
        raise UnsafePickleError(
            f"ndarray data of {len(data) if hasattr(data, '__len__') else '?'} bytes for {shape} {dtype}"
        )
    charge(count * dtype.itemsize, f"a {shape} {dtype} array")
    array.__setstate__(state)


class RestrictedUnpickler(pickle._Unpickler):
    """The pure-Python unpickler with an allow-list of plain-data constructors and checked numpy state.

    The pure-Python implementation is used because its opcode table can be overridden: REDUCE may only
    call the allow-listed constructors, BUILD only fills numpy dtypes and arrays (checked), and the
    opcodes that instantiate classes are refused.
    """

    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(self, file, *, max_bytes: int, **kwargs):
        super().__init__(file, **kwargs)
        self.max_bytes = max_bytes
        self.built_bytes = 0

    def charge(self, nbytes: int, what: str) -> None:
        """Count `nbytes` that building `what` takes; UnsafePickleError past `max_bytes` in all."""
        self.built_bytes += nbytes
        if self.built_bytes > self.max_bytes:
            raise UnsafePickleError(
                f"refusing a pickle that builds more than {self.max_bytes / 2**20:.0f} MiB "
                f"(at {what}): a file this size holds less data"
            )

    def find_class(self, module: str, name: str) -> Any:
        if self.proto < 3 and (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif self.proto < 3 and module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        if (module, name) in _SAFE_GLOBALS:
            return _SAFE_GLOBALS[(module, name)]
        for prefix in ("numpy.core.", "numpy._core."):
            if module.startswith(prefix) and (module[len(prefix) :], name) in _NUMPY_GLOBALS:
                return _NUMPY_GLOBALS[(module[len(prefix) :], name)]
        raise UnsafePickleError(
            f"refusing to load {module}.{name}: only plain data (numpy arrays, dicts, lists, numbers, strings) is allowed"
        )

    def load_reduce(self) -> None:
        args = self.stack.pop()
        func = self.stack[-1]
        if id(func) not in _CALLABLE or not isinstance(args, tuple):
            raise UnsafePickleError(f"refusing to call {getattr(func, '__name__', type(func).__name__)}")
        result = func(*args)
        # Copies (list(L), bytes(b), ...) are what grows without reads: each is charged what it holds.
        size = len(args[0]) if func is _frombuffer and args and hasattr(args[0], "__len__") else sys.getsizeof(result)
        self.charge(size, f"{getattr(func, '__name__', 'a call')}()")
        self.stack[-1] = result

    dispatch[pickle.REDUCE[0]] = load_reduce

    def load_build(self) -> None:
        state = self.stack.pop()
        target = self.stack[-1]
        if isinstance(target, np.dtype):
            target.__setstate__(_plain_dtype_state(target, state))
        elif type(target) is np.ndarray:
            _build_array(target, state, self.charge)
        else:
            raise UnsafePickleError(f"refusing to set the state of a {type(target).__name__}")

    dispatch[pickle.BUILD[0]] = load_build

    def _refuse_instance(self) -> None:
        raise UnsafePickleError("refusing to instantiate a class (NEWOBJ/OBJ/INST): only plain data is allowed")

    for _opcode in (pickle.NEWOBJ, pickle.NEWOBJ_EX, pickle.OBJ, pickle.INST):
        dispatch[_opcode[0]] = _refuse_instance
    del _opcode


class _BoundedReader:
    """The file interface the unpickler uses, refusing reads longer than what is left of the file.

    A corrupt or hostile length field (BINBYTES8 says 2**60 bytes) would otherwise make `read(n)` allocate n bytes.
    """

    def __init__(self, handle):
        self._handle = handle
        self._left = os.fstat(handle.fileno()).st_size - handle.tell()

    def _take(self, n: int) -> None:
        if n > self._left:
            raise pickle.UnpicklingError(f"the pickle asks for {n} bytes, only {self._left} are left in the file")

    def read(self, n: int = -1) -> bytes:
        self._take(max(n, 0))
        data = self._handle.read(n)
        self._left -= len(data)
        return data

    def readinto(self, buffer) -> int:
        self._take(len(buffer))
        count = self._handle.readinto(buffer)
        self._left -= count
        return count

    def readline(self) -> bytes:
        data = self._handle.readline()
        self._left -= len(data)
        return data


# What an object array's pickle may build, as a multiple of its file's size plus a constant: numpy's own pickles
# build about twice their size (each byte string is read, then copied into its array).
BUILD_FACTOR = 4
BUILD_SLACK_BYTES = 64 * 2**20


def load_npy_restricted(path: str | Path, max_bytes: int | None = None) -> np.ndarray:
    """Read an `.npy` file; object arrays are rebuilt with `RestrictedUnpickler`.

    `max_bytes` bounds what the pickle may build (default: `BUILD_FACTOR` times the file's size plus
    `BUILD_SLACK_BYTES`). Raises UnsafePickleError for a pickle that asks for anything but plain data or
    builds more, and ValueError / pickle.UnpicklingError / EOFError for corrupt or truncated files.
    """
    with open(path, "rb") as handle:
        if max_bytes is None:
            max_bytes = BUILD_FACTOR * os.fstat(handle.fileno()).st_size + BUILD_SLACK_BYTES
        try:
            version = np.lib.format.read_magic(handle)
            shape, fortran_order, dtype = np.lib.format._read_array_header(handle, version)
        except (SyntaxError, tokenize.TokenError, TypeError, KeyError) as error:  # the header is a Python literal
            raise ValueError(f"corrupt .npy header ({type(error).__name__}: {error})") from None
        if not dtype.hasobject:
            # The header is input too: an array larger than the rest of the file would be allocated before the
            # short read is noticed.
            announced = math.prod(shape) * dtype.itemsize
            left = os.fstat(handle.fileno()).st_size - handle.tell()
            if announced > left:
                raise ValueError(f"the .npy header announces {announced} bytes of data, the file holds {left}")
            handle.seek(0)
            return np.load(handle, allow_pickle=False)
        try:
            array = RestrictedUnpickler(_BoundedReader(handle), max_bytes=max_bytes, encoding="latin1").load()
        except (UnsafePickleError, EOFError):
            raise
        except (
            KeyError,
            IndexError,
            TypeError,
            AttributeError,
            struct.error,
            UnicodeDecodeError,
            OverflowError,
            RecursionError,
        ) as error:
            # the pure-Python unpickler's reaction to unknown opcodes or mangled arguments
            raise pickle.UnpicklingError(f"corrupt pickle ({type(error).__name__}: {error})") from None
    if not isinstance(array, np.ndarray):
        raise ValueError(f"pickle holds a {type(array).__name__}, not the array the header announces")
    return array
