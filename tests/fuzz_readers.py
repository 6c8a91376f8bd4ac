"""Seeded mutation fuzzing of every source reader (no tests here: `test_fuzz_readers.py` runs it in a subprocess).

Each case copies a valid sample (VAL `.npy`, CoStar `.h5f`, SSv2 webm + annotations), mutates it (truncation,
byte flips, overwritten or zeroed runs, header edits, JSON values of the wrong type) and reads it with the
source. The promise checked is only the builders' contract: the reader yields episodes the writer accepts, or
raises `SourceError` naming the file; anything else is a bug. Memory is capped for the whole run.

The property-based half (`properties`, hypothesis) builds inputs instead of mutating samples: pickles made of
the allow-listed names and opcodes, npy headers, HDF5 layouts (CoStar) and annotation JSON (SSv2). Every one must
end in episodes or a `SourceError`; hypothesis shrinks any other outcome to a minimal input and the run fails.

    python tests/fuzz_readers.py WORKDIR SEED CASES_PER_READER   # prints one line per case, then "done"
    python tests/fuzz_readers.py properties WORKDIR EXAMPLES     # prints one line per property, then "done"
"""

from __future__ import annotations

import io
import json
import random
import resource
import shutil
import sys
from pathlib import Path

MEMORY_CAP_BYTES = 10 * 2**30  # address space; the decode limits below keep real use far lower


def mutate_bytes(data: bytes, rng: random.Random, header_bytes: int) -> bytes:
    """One random mutation of `data`; `header_bytes` is how far the format's header reaches."""
    data = bytearray(data)
    kind = rng.choice(["truncate", "flip", "flip_header", "overwrite", "zero", "duplicate"])
    if kind == "truncate":
        return bytes(data[: rng.randrange(len(data))])
    if kind in ("flip", "flip_header"):
        reach = min(len(data), header_bytes) if kind == "flip_header" else len(data)
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(reach)] ^= 1 << rng.randrange(8)
        return bytes(data)
    start = rng.randrange(len(data))
    length = rng.randint(1, max(1, min(256, len(data) - start)))
    if kind == "overwrite":
        data[start : start + length] = bytes(rng.randrange(256) for _ in range(length))
    elif kind == "zero":
        data[start : start + length] = bytes(length)
    else:
        data[start:start] = data[start : start + length]
    return bytes(data)


JUNK_VALUES = [None, True, 0, -1, 10**30, 1.5e308, "", "../../x", "x" * 500, [], [1, "a"], {}, {"a": [None]}]


def mutate_json(value, rng: random.Random):
    """Replace one random node of a JSON document by junk of another type (or the whole document)."""
    if rng.random() < 0.1:
        return rng.choice(JUNK_VALUES)
    if isinstance(value, list) and value:
        index = rng.randrange(len(value))
        value[index] = mutate_json(value[index], rng) if rng.random() < 0.7 else rng.choice(JUNK_VALUES)
    elif isinstance(value, dict) and value:
        key = rng.choice(list(value))
        if rng.random() < 0.2:
            del value[key]
        else:
            value[key] = mutate_json(value[key], rng) if rng.random() < 0.7 else rng.choice(JUNK_VALUES)
    else:
        return rng.choice(JUNK_VALUES)
    return value


def read_all(source, items) -> str:
    """Read every item the way the writer does; 'ok' / 'skip' / 'BUG ...'."""
    from dataset_builders.base import SourceError
    from dataset_builders.parts import prepare_episode

    outcomes = []
    for item in items:
        try:
            episodes = list(source.read_item(item))
        except SourceError as error:
            outcomes.append("skip" if error.path and error.reason else f"BUG unnamed SourceError {error!r}")
            continue
        except MemoryError:
            outcomes.append("BUG MemoryError (a limit was not checked before allocating)")
            continue
        except Exception as error:  # the contract: readers raise SourceError for bad input
            outcomes.append(f"BUG {type(error).__name__}: {str(error)[:200]}")
            continue
        for episode in episodes:
            try:
                prepare_episode(episode, type(source), int(round(episode.fps)) or 1, 32)
            except ValueError:
                pass  # the writer turns this into a named skip: within the contract
            except Exception as error:
                outcomes.append(f"BUG episode {type(error).__name__}: {str(error)[:200]}")
        outcomes.append("ok")
    return ",".join(outcomes) or "ok"


def make_samples(root: Path) -> dict[str, Path]:
    from dataset_builders.samples import make_berkeley_sample, make_costar_sample, make_ssv2_sample

    return {
        "berkeley": make_berkeley_sample(root / "berkeley", variant="small", num_files=1, num_steps=3),
        "costar": make_costar_sample(
            root / "costar", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(60, 80)
        ),
        "ssv2": make_ssv2_sample(root / "ssv2", num_videos=2, num_frames=6),
    }


def fuzz(workdir: Path, seed: int, cases: int) -> None:
    from dataset_builders.base import DecodeLimits, SourceError
    from dataset_builders.berkeley import BerkeleyValSource
    from dataset_builders.costar import CostarOptions, CostarSource
    from dataset_builders.ssv2 import SSv2Source

    limits = DecodeLimits(max_frame_pixels=2048 * 2048, max_episode_mb=256)
    samples = make_samples(workdir / "samples")
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))
    rng = random.Random(seed)
    readers = {
        "berkeley": (lambda src: BerkeleyValSource(src), "*.npy", 128),
        "costar": (lambda src: CostarSource(src, CostarOptions(outcome="all")), "*.h5f", 4096),
        "ssv2": (lambda src: SSv2Source(src), "*.webm", 512),
    }
    for name, (make_source, pattern, header_bytes) in readers.items():
        for case in range(cases):
            src = workdir / f"{name}-{case}"
            shutil.copytree(samples[name], src)
            if name == "ssv2" and case % 2:  # half of the SSv2 cases mutate an annotation file instead of a video
                target = rng.choice(sorted((src / "annotations").glob("*.json")))
                what = f"{target.name} json"
                try:
                    target.write_text(json.dumps(mutate_json(json.loads(target.read_text()), rng)))
                except (TypeError, ValueError):
                    target.write_bytes(mutate_bytes(target.read_bytes(), rng, header_bytes))
            else:
                target = rng.choice(sorted(src.rglob(pattern)))
                target.write_bytes(mutate_bytes(target.read_bytes(), rng, header_bytes))
                what = target.name
            source = make_source(src)
            source.limits = limits
            try:
                outcome = read_all(source, source.list_items())
            except SourceError:
                outcome = "unusable source (one-line error)"
            except Exception as error:
                outcome = f"BUG list_items {type(error).__name__}: {str(error)[:200]}"
            print(f"{name} {case} {what}: {outcome}", flush=True)
            shutil.rmtree(src)
    print("done", flush=True)


def _read_or_skip(source, items) -> None:
    """The readers' contract: every item ends in episodes the writer accepts or a SourceError naming the file."""
    from dataset_builders.base import SourceError
    from dataset_builders.parts import prepare_episode

    for item in items:
        try:
            episodes = list(source.read_item(item))
        except SourceError as error:
            assert error.path and error.reason, f"unnamed SourceError {error!r}"
            continue
        for episode in episodes:
            try:
                prepare_episode(episode, type(source), int(round(episode.fps)) or 1, 32)
            except ValueError:
                pass  # the writer turns this into a named skip


def _pickle_fragments():
    """Opcode fragments of a pickle: the allow-listed globals, small values, containers, memo and numpy calls."""
    import pickle
    import struct

    def glob(module, name):
        return pickle.GLOBAL + f"{module}\n{name}\n".encode()

    ints = [pickle.BININT + struct.pack("<i", n) for n in (-1, 0, 1, 3, 8, 63, 2**20, 2**30)]
    texts = [
        pickle.SHORT_BINUNICODE + bytes([len(t)]) + t.encode()
        for t in ("|", "<", ">", "=", "O8", "f8", "u1", "S4", "V8", "U2", "x")
    ]
    raw = [pickle.SHORT_BINBYTES + bytes([n]) + b"A" * n for n in (0, 1, 8, 16)]
    names = [
        glob("numpy", "dtype"),
        glob("numpy", "ndarray"),
        glob("numpy._core.multiarray", "_reconstruct"),
        glob("numpy.core.multiarray", "scalar"),
        glob("numpy._core.numeric", "_frombuffer"),
        glob("builtins", "list"),
        glob("builtins", "bytes"),
        glob("builtins", "dict"),
        glob("builtins", "set"),
        glob("_codecs", "encode"),
        glob("os", "system"),
    ]
    ops = [
        pickle.MARK, pickle.TUPLE, pickle.TUPLE1, pickle.TUPLE2, pickle.TUPLE3, pickle.EMPTY_LIST, pickle.EMPTY_DICT,
        pickle.EMPTY_TUPLE, pickle.APPEND, pickle.APPENDS, pickle.SETITEM, pickle.SETITEMS, pickle.REDUCE, pickle.BUILD,
        pickle.NONE, pickle.NEWTRUE, pickle.NEWFALSE, pickle.POP, pickle.DUP, pickle.BINPUT + b"\x00",
        pickle.BINGET + b"\x00", pickle.BINPUT + b"\x01", pickle.BINGET + b"\x01", pickle.NEWOBJ, pickle.STOP,
        pickle.BINBYTES8 + struct.pack("<Q", 2**60),
    ]  # fmt: skip
    return ints + texts + raw + names + ops


def properties(workdir: Path, examples: int) -> None:
    """Run the four property-based fuzzers; each prints a line when it held for all its examples."""
    from datetime import timedelta

    import h5py
    import numpy as np
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from dataset_builders.base import DecodeLimits
    from dataset_builders.berkeley import BerkeleyValSource
    from dataset_builders.costar import CostarOptions, CostarSource
    from dataset_builders.ssv2 import SSv2Source

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))
    limits = DecodeLimits(max_frame_pixels=2048 * 2048, max_episode_mb=64)
    budget = settings(
        max_examples=examples,
        deadline=timedelta(seconds=10),
        database=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    berkeley = workdir / "berkeley"
    berkeley.mkdir(parents=True)

    def berkeley_reads(data: bytes) -> None:
        (berkeley / "x.npy").write_bytes(data)
        source = BerkeleyValSource(berkeley)
        source.limits = limits
        _read_or_skip(source, ["x.npy"])

    fragments = _pickle_fragments()

    @budget
    @given(st.lists(st.sampled_from(fragments), max_size=40), st.sampled_from([b"\x80\x02", b"\x80\x03", b"\x80\x05"]))
    def pickles(parts, proto):
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "|O", "fortran_order": False, "shape": (1,)})
        berkeley_reads(header.getvalue() + proto + b"".join(parts) + b".")

    descr = st.one_of(
        st.sampled_from(["|O", "<f8", ">i4", "|u1", "|S3", "<U2", "|V4", "|b1", "<c16"]), st.text(max_size=8)
    )
    shape = st.one_of(st.tuples(), st.lists(st.integers(-2, 2**40), max_size=3).map(tuple), st.text(max_size=4))

    @budget
    @given(
        st.one_of(
            st.fixed_dictionaries(
                {"descr": descr, "fortran_order": st.one_of(st.booleans(), st.integers()), "shape": shape}
            ).map(repr),
            st.text(max_size=80),
        ),
        st.binary(max_size=64),
        st.sampled_from([b"\x01\x00", b"\x02\x00", b"\x03\x00", b"\x09\x00"]),
    )
    def npy_headers(header, body, version):
        text = header.encode("utf-8", "surrogatepass")
        length = len(text).to_bytes(2 if version[0] == 1 else 4, "little")
        berkeley_reads(b"\x93NUMPY" + version + length + text + body)

    costar = workdir / "costar"
    costar.mkdir()
    import cv2

    jpeg = cv2.imencode(".jpg", np.zeros((12, 16, 3), np.uint8))[1].tobytes()
    dtypes = st.sampled_from(["<f4", "<i8", "|u1", "S8", "vlen-bytes", "vlen-str", "group"])
    layout = st.dictionaries(
        st.sampled_from(["image", "pose", "gripper", "label", "labels_to_name"]),
        st.tuples(dtypes, st.lists(st.integers(0, 4), max_size=3), st.booleans(), st.booleans()),
    )

    @budget
    @given(layout)
    def hdf5_layouts(datasets):
        path = costar / "x.success.h5f"
        with h5py.File(path, "w") as data:
            for key, (dtype, shape, chunked, written) in datasets.items():
                if dtype == "group":
                    data.create_group(key)
                    continue
                kind = {"vlen-bytes": h5py.vlen_dtype(bytes), "vlen-str": h5py.string_dtype()}.get(dtype, dtype)
                options = {"chunks": True, "compression": "gzip"} if chunked and all(shape) and shape else {}
                if not (written and shape and all(shape)):
                    data.create_dataset(key, tuple(shape), kind, **options)
                elif dtype in ("S8", "vlen-bytes"):  # encoded frames: JPEG bytes in a fixed-size string
                    data.create_dataset(key, data=np.full(shape, jpeg, f"S{len(jpeg)}"), **options)
                elif dtype == "vlen-str":
                    data.create_dataset(key, data=np.full(shape, "x", object), dtype=kind, **options)
                else:
                    data.create_dataset(key, data=np.ones(shape, dtype), **options)
        source = CostarSource(costar, CostarOptions(outcome="all"))
        source.limits = limits
        _read_or_skip(source, ["x.success.h5f"])

    from dataset_builders.samples import make_ssv2_sample

    ssv2 = make_ssv2_sample(workdir / "ssv2", num_videos=2, num_frames=4)
    train = ssv2 / "annotations" / "something-something-v2-train.json"
    labels = ssv2 / "annotations" / "something-something-v2-labels.json"
    original = {path: path.read_text() for path in (train, labels)}
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(),
        st.floats(),
        st.text(max_size=6),
        st.sampled_from(["1", "2", "²", "../1", "1e3"]),
    )
    values = st.recursive(
        scalars,
        lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=3), inner, max_size=3)),
        max_leaves=8,
    )
    entry = st.fixed_dictionaries(
        {}, optional={"id": values, "label": values, "template": values, "placeholders": values}
    )

    @budget
    @given(
        st.sampled_from([train, labels]),
        st.one_of(
            st.lists(st.one_of(entry, values), max_size=4),
            values,
            st.dictionaries(st.text(max_size=8), values, max_size=4),
        ),
    )
    def annotation_json(target, document):
        for path, text in original.items():
            path.write_text(text)
        target.write_text(json.dumps(document))
        source = SSv2Source(ssv2)
        source.limits = limits
        from dataset_builders.base import SourceError

        try:
            items = source.list_items()
        except SourceError as error:
            assert error.path and error.reason, f"unnamed SourceError {error!r}"
            return
        _read_or_skip(source, items)

    # The first read imports the decoders and the writer's helpers (tens of seconds on a busy machine): done here,
    # on the valid samples, so the deadline measures the readers only.
    samples = make_samples(workdir / "samples")
    for source in (
        BerkeleyValSource(samples["berkeley"]),
        CostarSource(samples["costar"], CostarOptions(outcome="all")),
        SSv2Source(samples["ssv2"]),
    ):
        _read_or_skip(source, source.list_items())
    for prop in (pickles, npy_headers, hdf5_layouts, annotation_json):
        prop()
        print(f"{prop.__name__}: held for {examples} examples", flush=True)
    print("done", flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "properties":
        properties(Path(sys.argv[2]), int(sys.argv[3]))
    else:
        fuzz(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
