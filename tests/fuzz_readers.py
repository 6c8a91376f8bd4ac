"""Seeded mutation fuzzing of every source reader (no tests here: `test_fuzz_readers.py` runs it in a subprocess).

Each case copies a valid sample (VAL `.npy`, CoStar `.h5f`, SSv2 webm + annotations), mutates it (truncation,
byte flips, overwritten or zeroed runs, header edits, JSON values of the wrong type) and reads it with the
source. The promise checked is only the builders' contract: the reader yields episodes the writer accepts, or
raises `SourceError` naming the file; anything else is a bug. Memory is capped for the whole run.

    python tests/fuzz_readers.py WORKDIR SEED CASES_PER_READER   # prints one line per case, then "done"
"""

from __future__ import annotations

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


if __name__ == "__main__":
    fuzz(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
