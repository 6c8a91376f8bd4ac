"""Canonical digests of the files a command writes (no tests here): equal exactly when the content is equal.

Whole-folder byte hashes are not stable between two identical runs (parquet writer metadata, timestamps and
durations in the reports, the output path in the text), so each file is hashed by what it holds:

- `.parquet`: the schema (names and types) and every value, read back with pyarrow;
- `.json` / `.jsonl`: the data, keys sorted, with the keys in `VOLATILE_KEYS` (times and durations) left out;
- `.safetensors`: every tensor's name, dtype, shape and bytes, and the header's metadata;
- `.mp4`: every decoded frame (RGB bytes) and its timestamp, with PyAV;
- anything else: its bytes.

In every text value the output folder (and the folder it lies in) is written `<OUT>` / `<PARENT>`, so two runs
into `a/out` and `b/out` compare equal.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

# Keys whose values are wall-clock times or durations of the run, not its content.
VOLATILE_KEYS = frozenset({"elapsed_s", "finished_at", "eval_s", "eval_ep_s"})


def folder_digests(out: Path, volatile_keys: frozenset[str] = VOLATILE_KEYS) -> dict[str, str]:
    """Relative path -> canonical sha256 of every file under `out`."""
    out = Path(out)
    replacements = [(str(out.resolve()), "<OUT>"), (str(out), "<OUT>"), (str(out.resolve().parent), "<PARENT>")]
    return {
        path.relative_to(out).as_posix(): file_digest(path, replacements, volatile_keys)
        for path in sorted(out.rglob("*"))
        if path.is_file()
    }


def file_digest(path: Path, replacements: list[tuple[str, str]], volatile_keys: frozenset[str]) -> str:
    """Canonical sha256 of one file (see the module docstring for what each kind contributes)."""
    digest = hashlib.sha256()
    suffix = path.suffix
    if suffix == ".parquet":
        _parquet(path, digest, replacements)
    elif suffix == ".json":
        digest.update(_canonical_json(json.loads(path.read_text()), replacements, volatile_keys))
    elif suffix == ".jsonl":
        for line in path.read_text().splitlines():
            digest.update(_canonical_json(json.loads(line), replacements, volatile_keys) + b"\n")
    elif suffix == ".safetensors":
        _safetensors(path, digest)
    elif suffix == ".mp4":
        _video(path, digest)
    elif suffix in (".md", ".txt", ".csv", ".yaml"):
        digest.update(_replace(path.read_text(), replacements).encode())
    else:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _replace(text: str, replacements: list[tuple[str, str]]) -> str:
    for old, new in replacements:
        text = text.replace(old, new)
    return text


def _strip(value: Any, replacements: list[tuple[str, str]], volatile_keys: frozenset[str]) -> Any:
    if isinstance(value, dict):
        return {k: _strip(v, replacements, volatile_keys) for k, v in value.items() if k not in volatile_keys}
    if isinstance(value, list):
        return [_strip(v, replacements, volatile_keys) for v in value]
    if isinstance(value, str):
        return _replace(value, replacements)
    return value


def _canonical_json(data: Any, replacements: list[tuple[str, str]], volatile_keys: frozenset[str]) -> bytes:
    return json.dumps(_strip(data, replacements, volatile_keys), sort_keys=True).encode()


def _parquet(path: Path, digest, replacements: list[tuple[str, str]]) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    for field in table.schema:
        digest.update(f"{field.name}:{field.type}\n".encode())
    for row in table.to_pylist():
        digest.update(repr(_strip(row, replacements, frozenset())).encode())


def _safetensors(path: Path, digest) -> None:
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        digest.update(json.dumps(f.metadata() or {}, sort_keys=True).encode())
        for name in sorted(f.keys()):  # noqa: SIM118 (safe_open is not iterable)
            tensor = f.get_tensor(name).contiguous()
            digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)}\n".encode())
            digest.update(tensor.view(-1).view(dtype=__import__("torch").uint8).numpy().tobytes())


def _video(path: Path, digest) -> None:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        digest.update(f"{stream.average_rate}:{stream.width}x{stream.height}\n".encode())
        for frame in container.decode(stream):
            digest.update(f"{frame.pts}\n".encode())
            digest.update(frame.to_ndarray(format="rgb24").tobytes())
