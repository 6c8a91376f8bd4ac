"""Builders of hostile and malformed inputs in the exact on-disk formats (no tests here).

Each writes a file an attacker or a careless user could hand to affordhub: forged numpy pickles,
JPEGs whose header lies about their size, SSv2 annotations of the wrong shape, and so on.
"""

from __future__ import annotations

import pickle
import struct
from pathlib import Path

import numpy as np


def _global(module: str, name: str) -> bytes:
    return pickle.GLOBAL + f"{module}\n{name}\n".encode()


def _int(value: int) -> bytes:
    return pickle.BININT + struct.pack("<i", value)


def _text(value: str) -> bytes:
    data = value.encode()
    return pickle.SHORT_BINUNICODE + bytes([len(data)]) + data


def _raw(value: bytes) -> bytes:
    return pickle.SHORT_BINBYTES + bytes([len(value)]) + value


def object_dtype_op(flags: int = 63, byte_order: str = "|") -> bytes:
    """Pickle ops that push `numpy.dtype('O8')` and BUILD it with `flags` (63 is what numpy itself pickles) and
    `byte_order` ('|' is numpy's; '>' swaps the object pointers)."""
    state = (
        pickle.MARK + _int(3) + _text(byte_order) + pickle.NONE * 3 + _int(-1) + _int(-1) + _int(flags) + pickle.TUPLE
    )
    return (
        _global("numpy", "dtype")
        + _text("O8")
        + pickle.NEWFALSE
        + pickle.NEWTRUE
        + pickle.TUPLE3
        + pickle.REDUCE
        + state
        + pickle.BUILD
    )


def array_pickle(dtype_op: bytes, shape: tuple[int, ...], data_op: bytes) -> bytes:
    """A protocol-3 pickle of `_reconstruct(ndarray, (0,), b'b')` BUILT with (1, shape, dtype, False, data)."""
    shape_op = pickle.MARK + b"".join(_int(n) for n in shape) + pickle.TUPLE
    return (
        pickle.PROTO
        + b"\x03"
        + _global("numpy._core.multiarray", "_reconstruct")
        + _global("numpy", "ndarray")
        + _int(0)
        + pickle.TUPLE1
        + _raw(b"b")
        + pickle.TUPLE3
        + pickle.REDUCE
        + pickle.MARK
        + _int(1)
        + shape_op
        + dtype_op
        + pickle.NEWFALSE
        + data_op
        + pickle.TUPLE
        + pickle.BUILD
        + pickle.STOP
    )


def forged_pointer_pickle(pointer: int = 0x4141414141414141) -> bytes:
    """Only allow-listed names, but the object dtype loses NPY_LIST_PICKLE, so 8 raw bytes become a `PyObject*`."""
    return array_pickle(object_dtype_op(flags=63 & ~0x02), (1,), _raw(struct.pack("<Q", pointer)))


def swapped_object_pickle() -> bytes:
    """Only allow-listed names and numpy's own flags, but the object dtype byte-swapped to '>O': numpy then
    byte-swaps the object pointers of the list it is filled from (a crash)."""
    return array_pickle(object_dtype_op(byte_order=">"), (1,), pickle.EMPTY_LIST + _int(7) + pickle.APPEND)


def list_copy_pickle(items: int = 2**20, copies: int = 3000) -> bytes:
    """A memo'd list of `items` Nones, then `list(L)` called `copies` times: a 1 MB file that builds 25 GB."""
    build_list = pickle.EMPTY_LIST + pickle.BINPUT + b"\x00" + pickle.MARK + pickle.NONE * items + pickle.APPENDS
    list_call = _global("builtins", "list") + pickle.BINPUT + b"\x01" + pickle.POP
    copy = pickle.BINGET + b"\x01" + pickle.BINGET + b"\x00" + pickle.TUPLE1 + pickle.REDUCE + pickle.POP
    return pickle.PROTO + b"\x03" + build_list + list_call + copy * copies + pickle.STOP


def repeated_frame_npy(path: Path, references: int = 20_000, shape: tuple[int, ...] = (480, 640, 3)) -> Path:
    """A VAL file of one trajectory whose every observation is the same memo'd frame: about one frame on disk,
    `references` frames once decoded (18 GB for the raw 480x640 frames)."""
    observation = {"image_observation": np.zeros(shape, np.uint8), "state_observation": np.zeros(3, np.float32)}
    trajectory = {"observations": [observation] * references, "actions": [np.zeros(4, np.float32)] * references}
    array = np.empty(1, dtype=object)
    array[0] = trajectory
    np.save(path, array, allow_pickle=True)
    return path


def write_object_npy(path: Path, pickle_bytes: bytes, shape: tuple[int, ...] = (1,)) -> Path:
    """An `.npy` file with an object-array header followed by `pickle_bytes`, as `np.save` lays it out."""
    with open(path, "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, {"descr": "|O", "fortran_order": False, "shape": shape})
        handle.write(pickle_bytes)
    return path


def hostile_pickles() -> dict[str, bytes]:
    """Named pickles that only use allow-listed names yet must be refused (memory safety or allocation).

    The forged pointer itself is left out: loaded by a broken unpickler it would crash the test process, so
    it is only ever loaded in a subprocess.
    """
    reconstruct = _global("numpy._core.multiarray", "_reconstruct") + _global("numpy", "ndarray")
    return {
        # a genuine object dtype, but the "objects" come as raw bytes instead of a list
        "object_from_bytes": array_pickle(object_dtype_op(), (1,), _raw(b"\x41" * 8)),
        # numpy.ndarray called directly with a huge shape: 8 TB
        "ndarray_call": pickle.PROTO
        + b"\x03"
        + _global("numpy", "ndarray")
        + pickle.MARK
        + _int(2**30)
        + _int(2**13)
        + pickle.TUPLE
        + pickle.TUPLE1
        + pickle.REDUCE
        + pickle.STOP,
        # _reconstruct asked for a huge placeholder instead of numpy's (0,)
        "reconstruct_huge": pickle.PROTO
        + b"\x03"
        + reconstruct
        + pickle.MARK
        + _int(2**30)
        + _int(2**13)
        + pickle.TUPLE
        + _raw(b"b")
        + pickle.TUPLE3
        + pickle.REDUCE
        + pickle.STOP,
        # bytearray(10**12): allocation from a small integer
        "bytearray_alloc": pickle.PROTO
        + b"\x03"
        + _global("builtins", "bytearray")
        + pickle.LONG1
        + b"\x05"
        + (10**12).to_bytes(5, "little")
        + pickle.TUPLE1
        + pickle.REDUCE
        + pickle.STOP,
        # a structured dtype whose fields an attacker could make overlap an object field
        "structured_dtype": pickle.PROTO
        + b"\x03"
        + _global("numpy", "dtype")
        + _text("V16")
        + pickle.NEWFALSE
        + pickle.NEWTRUE
        + pickle.TUPLE3
        + pickle.REDUCE
        + pickle.MARK
        + _int(3)
        + _text("|")
        + pickle.NONE
        + _text("a")
        + pickle.TUPLE1
        + pickle.EMPTY_DICT
        + _int(16)
        + _int(1)
        + _int(0x10)
        + pickle.TUPLE
        + pickle.BUILD
        + pickle.STOP,
        # NEWOBJ of an allow-listed class (ndarray.__new__ with a huge shape)
        "newobj": pickle.PROTO
        + b"\x03"
        + _global("numpy", "ndarray")
        + pickle.MARK
        + _int(2**30)
        + _int(2**13)
        + pickle.TUPLE
        + pickle.TUPLE1
        + pickle.NEWOBJ
        + pickle.STOP,
        # object array whose shape claims more objects than the list holds
        "object_count_mismatch": array_pickle(object_dtype_op(), (1000,), pickle.EMPTY_LIST),
        # numpy's own object dtype state, byte-swapped
        "swapped_object_dtype": swapped_object_pickle(),
        # a byte-swapped single-byte or bytes dtype has no byte order either
        "swapped_bytes_dtype": pickle.PROTO
        + b"\x03"
        + _global("numpy", "dtype")
        + _text("S4")
        + pickle.NEWFALSE
        + pickle.NEWTRUE
        + pickle.TUPLE3
        + pickle.REDUCE
        + pickle.MARK
        + _int(3)
        + _text(">")
        + pickle.NONE * 3
        + _int(4)
        + _int(1)
        + _int(0)
        + pickle.TUPLE
        + pickle.BUILD
        + pickle.STOP,
        # numpy's shared builtin dtype asked for (copy=False), to be changed for the whole process by a BUILD
        "shared_dtype_build": pickle.PROTO
        + b"\x03"
        + _global("numpy", "dtype")
        + _text("O8")
        + pickle.NEWFALSE
        + pickle.NEWFALSE
        + pickle.TUPLE3
        + pickle.REDUCE
        + pickle.MARK
        + _int(3)
        + _text(">")
        + pickle.NONE * 3
        + _int(-1)
        + _int(-1)
        + _int(63)
        + pickle.TUPLE
        + pickle.BUILD
        + pickle.STOP,
        # growth without reads: list(L) of a memo'd million-item list, over and over
        "list_copies": list_copy_pickle(items=2**16, copies=2000),
    }


def jpeg_declaring_size(jpeg: bytes, width: int, height: int) -> bytes:
    """The same JPEG bytes with the frame header (SOF0) claiming width x height pixels."""
    position = jpeg.find(b"\xff\xc0")
    assert position > 0, "no baseline SOF0 marker"
    data = bytearray(jpeg)
    data[position + 5 : position + 7] = height.to_bytes(2, "big")
    data[position + 7 : position + 9] = width.to_bytes(2, "big")
    return bytes(data)


class _Hostile:
    """Pickles into a call of os.system: what a malicious `.npy` would contain."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


class _Abort:
    """Pickles into a call of os.abort: a reader that dies mid-file, as a crash in a decoder would."""

    def __reduce__(self):
        import os

        return (os.abort, ())


def write_crashing_npy(path: Path) -> Path:
    """Write an object `.npy` that kills the process reading it with numpy's full unpickler (`--trust-pickle`)."""
    array = np.empty(1, dtype=object)
    array[0] = _Abort()
    np.save(path, array, allow_pickle=True)
    return path


def write_hostile_npy(path: Path, marker: Path) -> Path:
    """Write an object `.npy` whose pickle runs `touch marker` when loaded with numpy's full unpickler."""
    array = np.empty(1, dtype=object)
    array[0] = _Hostile(marker)
    np.save(path, array, allow_pickle=True)
    return path


def hostile_step_entries(marker: Path) -> dict[str, dict]:
    """Saved processor-pipeline steps that would run code or read outside the policy folder if built."""
    command = ["touch", str(marker)]
    return {
        "popen": {"class": "subprocess.Popen", "config": {"args": command}},
        "os_system": {"class": "os.system", "config": {"command": f"touch {marker}"}},
        "builtins_exec": {"class": "builtins.exec", "config": {"source": f"open({str(marker)!r}, 'w')"}},
        "unregistered_name": {"registry_name": "no_such_step_anywhere", "config": {}},
        "not_a_string": {"class": ["subprocess", "Popen"], "config": {}},
        "registry_name_not_a_string": {"registry_name": {"class": "subprocess.Popen"}, "config": {}},
        "state_outside": {"registry_name": "normalizer_processor", "config": {}, "state_file": "../../x.safetensors"},
    }


def hostile_costar_variants(good: Path, outside: Path) -> dict[str, Path]:
    """Copies of the CoSTAR file `good`, each changed so h5py would read `outside` or allocate far too much.

    `outside` is a file outside SRC (an HDF5 file with a `pose` dataset of shape (T, 7), as `good`'s):
    external storage, an external link and a virtual dataset would copy its bytes into the episode; the
    others declare memory the file does not hold (2**27 variable-length strings never written, a (T, 7)
    dataset inside one huge chunk, several datasets each just under a 4 MiB limit).
    """
    import shutil

    import h5py

    with h5py.File(good, "r") as data:
        frames = len(data["image"])
    variants = {}

    def variant(name: str) -> Path:
        path = good.with_name(good.name.replace(".success.h5f", f"_{name}.success.h5f"))
        shutil.copyfile(good, path)
        variants[name] = path
        return path

    with h5py.File(variant("external_storage"), "r+") as data:
        del data["pose"]
        data.create_dataset("pose", (frames, 7), "<f4", external=[(str(outside), 0, frames * 7 * 4)])
    with h5py.File(variant("external_link"), "r+") as data:
        del data["pose"]
        data["pose"] = h5py.ExternalLink(str(outside), "/pose")
    with h5py.File(variant("virtual"), "r+") as data:
        del data["pose"]
        layout = h5py.VirtualLayout((frames, 7), "<f4")
        layout[:] = h5py.VirtualSource(str(outside), "pose", shape=(frames, 7))
        data.create_virtual_dataset("pose", layout)
    with h5py.File(variant("soft_link"), "r+") as data:
        data.move("pose", "pose_elsewhere")
        data["pose"] = h5py.SoftLink("/pose_elsewhere")
    with h5py.File(variant("vlen_never_written"), "r+") as data:
        del data["labels_to_name"]
        data.create_dataset("labels_to_name", (2**27,), h5py.string_dtype(), chunks=(2**14,))
    with h5py.File(variant("huge_chunk"), "r+") as data:
        del data["pose"]
        data.create_dataset(
            "pose", (frames, 7), "<f4", chunks=(2**14, 2**13), maxshape=(None, None), compression="gzip"
        )
    with h5py.File(variant("reference_labels"), "r+") as data:
        del data["labels_to_name"]
        data.create_dataset("labels_to_name", (2,), h5py.ref_dtype)
    with h5py.File(variant("many_just_under"), "r+") as data:  # each under 4 MiB, together over it
        for key, dtype in (("label", "<i8"), ("labels_to_name", "S64")):
            del data[key]
            count = (4 * 2**20 - 2**16) // np.dtype(dtype).itemsize
            data.create_dataset(key, (count,), dtype, chunks=(2**12,), compression="gzip")
    return variants


def plant_non_regular_items(folder: Path, suffix: str, outside_file: Path) -> dict[str, Path]:
    """Entries in `folder` named like source files (`*<suffix>`) that are not regular files inside SRC.

    A link to `outside_file` (a real source file outside SRC), a FIFO (`mkfifo SRC/x.npy`: opening it blocks),
    a link to the endless device /dev/zero, a folder, and a link to nothing.
    """
    import os

    planted = {
        kind: folder / f"{kind}{suffix}" for kind in ("outside_link", "fifo", "device_link", "folder", "dangling_link")
    }
    planted["outside_link"].symlink_to(outside_file)
    os.mkfifo(planted["fifo"])
    planted["device_link"].symlink_to("/dev/zero")
    planted["folder"].mkdir()
    planted["dangling_link"].symlink_to(folder / "nothing-here")
    return planted


def deeply_nested_json(depth: int = 100_000) -> bytes:
    """A JSON list nested `depth` deep: valid JSON that Python's parser cannot take (RecursionError)."""
    return b"[" * depth + b"]" * depth


def nonsense_annotations(count: int = 10**6) -> bytes:
    """An SSv2 split file of `count` entries that are no annotations at all (numbers, lists, id-less objects)."""
    kinds = (b"1", b"[]", b'{"label": 2}', b'{"id": [3]}', b'{"id": "../x"}')
    return b"[" + b",".join(kinds[i % len(kinds)] for i in range(count)) + b"]"
