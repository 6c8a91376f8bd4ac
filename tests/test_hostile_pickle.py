"""The restricted unpickler is memory-safe and bounded: forged or byte-swapped numpy state is refused, what a pickle
builds is charged against a budget, a VAL episode is checked against its limit before decoding; the conversion goes on."""

import json
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hostile_inputs import (
    forged_pointer_pickle,
    hostile_pickles,
    list_copy_pickle,
    repeated_frame_npy,
    swapped_object_pickle,
    write_crashing_npy,
    write_object_npy,
)

from dataset_builders.safe_pickle import load_npy_restricted
from dataset_builders.samples import make_berkeley_sample

TESTS_DIR = Path(__file__).parent
REPO = TESTS_DIR.parent


def run_python(code: str, timeout: int = 240, **kwargs) -> subprocess.CompletedProcess:
    """Run Python in a fresh process: a crash (SIGSEGV) shows up as a return code instead of killing pytest."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env, **kwargs
    )


def test_forged_object_pointer_is_refused_in_a_process_that_survives(tmp_path):
    path = write_object_npy(tmp_path / "forged.npy", forged_pointer_pickle())
    code = (
        "from dataset_builders.safe_pickle import load_npy_restricted, UnsafePickleError\n"
        f"try:\n    array = load_npy_restricted({str(path)!r})\n    print('loaded', repr(array[0]))\n"
        "except UnsafePickleError as error:\n    print('refused:', error)\n"
    )
    result = run_python(code)
    assert result.returncode == 0, f"the process died (return code {result.returncode}): {result.stderr[-2000:]}"
    assert result.stdout.startswith("refused:") and "flags" in result.stdout


def test_plain_data_checks_refuse_each_hostile_pickle(tmp_path):
    # One subprocess loads them all, so a regression shows up as a failed test instead of a crashed run.
    paths = {name: str(write_object_npy(tmp_path / f"{name}.npy", data)) for name, data in hostile_pickles().items()}
    code = (
        "import sys\nfrom dataset_builders.safe_pickle import load_npy_restricted, UnsafePickleError\n"
        f"for name, path in {paths!r}.items():\n"
        "    try:\n        load_npy_restricted(path)\n        print(name, 'loaded', flush=True)\n"
        "    except UnsafePickleError as error:\n        print(name, 'refused', flush=True)\n"
        "    except Exception as error:\n        print(name, type(error).__name__, flush=True)\n"
    )
    result = run_python(code)
    outcomes = dict(line.split(" ", 1) for line in result.stdout.splitlines())
    assert result.returncode == 0, f"the process died (return code {result.returncode}) after {outcomes}"
    assert outcomes == {name: "refused" for name in paths}


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_plain_data_of_every_protocol_still_loads(tmp_path, protocol):
    record = {
        "floats": np.arange(6.0).reshape(2, 3),
        "fortran": np.asfortranarray(np.arange(6).reshape(2, 3)),
        "big_endian": np.arange(3, dtype=">i4"),
        "image": np.full((4, 5, 3), 7, np.uint8),
        "empty": np.zeros(0, np.float32),
        "strings": np.array(["ab", "c"]),
        "bytes_array": np.array([b"xy"]),
        "scalar": np.float32(2.5),
        "flag": np.bool_(True),
        "nested": np.array([np.arange(2), "x"], dtype=object),
        "text": "x",
        "raw": b"y",
        "no_bytes": b"",
        "set": {1, 2},
        "frozen": frozenset([3]),
        "complex": 1 + 2j,
        "bytearray": bytearray(b"zz"),
        "none": None,
        "list": [1, 2.0, [3]],
    }
    array = np.empty(1, dtype=object)
    array[0] = record
    with open(tmp_path / "plain.npy", "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, np.lib.format.header_data_from_array_1_0(array))
        pickle.dump(array, handle, protocol=protocol)
    loaded = load_npy_restricted(tmp_path / "plain.npy")[0]
    assert loaded.keys() == record.keys()
    for key, value in record.items():
        if isinstance(value, np.ndarray):
            assert loaded[key].shape == value.shape and loaded[key].dtype.kind == value.dtype.kind, key
            assert [str(x) for x in loaded[key].ravel()] == [str(x) for x in value.ravel()], key
        else:
            assert type(loaded[key]) is type(value) and loaded[key] == value, key


@pytest.mark.parametrize("workers, hostile", [(1, "forged"), (2, "forged"), (1, "swapped")])
def test_convert_skips_the_forged_file_and_converts_the_rest(tmp_path, workers, hostile):
    src = make_berkeley_sample(tmp_path / "src", variant="small", num_files=2, num_steps=3)
    pickles = {"forged": forged_pointer_pickle, "swapped": swapped_object_pickle}
    write_object_npy(src / "forged.npy", pickles[hostile]())
    out = tmp_path / "out"
    argv = [
        "convert",
        "berkeley",
        str(src),
        str(out),
        "--size",
        "32",
        "--image-format",
        "png",
        "--no-progress",
        "--workers",
        str(workers),
    ]
    result = run_python(f"import sys\nfrom affordhub.cli import main\nsys.exit(main({argv!r}))")
    assert result.returncode == 0, f"return code {result.returncode}: {result.stderr[-2000:]}"
    report = json.loads((out / "meta" / "conversion_report.json").read_text())
    assert report["episodes_written"] == 2
    (skipped,) = report["skipped"]
    assert skipped["path"].endswith("forged.npy") and "refusing" in skipped["reason"]
    assert "Traceback" not in result.stderr


def test_copies_of_a_memod_list_are_refused_before_they_grow(tmp_path):
    import resource

    from dataset_builders.safe_pickle import UnsafePickleError

    path = write_object_npy(tmp_path / "copies.npy", list_copy_pickle())  # 1 MB that would build 25 GB
    assert path.stat().st_size < 2**21
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(UnsafePickleError, match=r"builds more than 68 MiB \(at list\(\)\)"):
        load_npy_restricted(path)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, f"peak memory grew by {grown_mb:.0f} MB before the pickle was refused"


def test_a_budget_below_what_the_arrays_hold_is_refused_and_the_default_fits_numpys_own_pickles(tmp_path):
    from dataset_builders.safe_pickle import UnsafePickleError

    array = np.empty(1, dtype=object)
    array[0] = {"frames": [np.full((48, 48, 3), k, np.uint8) for k in range(50)]}  # 50 x 6912 bytes
    np.save(tmp_path / "plain.npy", array, allow_pickle=True)
    assert len(load_npy_restricted(tmp_path / "plain.npy")[0]["frames"]) == 50
    with pytest.raises(UnsafePickleError, match="builds more than"):
        load_npy_restricted(tmp_path / "plain.npy", max_bytes=100_000)


def test_an_npy_header_announcing_more_data_than_the_file_holds_is_refused_before_allocating(tmp_path):
    path = tmp_path / "huge.npy"
    with open(path, "wb") as handle:
        np.lib.format.write_array_header_1_0(handle, {"descr": "<f8", "fortran_order": False, "shape": (2**31,)})
        handle.write(b"\0" * 64)
    with pytest.raises(ValueError, match=r"announces 17179869184 bytes of data, the file holds 64"):
        load_npy_restricted(path)


@pytest.mark.parametrize("references, shape", [(20_000, (480, 640, 3)), (20_000, (6912,))])
def test_one_frame_referenced_many_times_is_checked_against_the_episode_limit_before_decoding(
    tmp_path, references, shape
):
    import resource

    from dataset_builders.base import DecodeLimits, SourceError
    from dataset_builders.berkeley import BerkeleyValSource

    src = tmp_path / "src"
    src.mkdir()
    repeated_frame_npy(src / "repeated.npy", references, shape)
    assert (src / "repeated.npy").stat().st_size < 2**21
    source = BerkeleyValSource(src)
    source.limits = DecodeLimits(max_episode_mb=100)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    side = "640x480" if len(shape) == 3 else "48x48"
    assert references * math.prod(shape) > 100 * 2**20
    with pytest.raises(SourceError, match=rf"trajectory 0\): {references} frames of {side} need .* limit of 100 MiB"):
        list(source.read_item("repeated.npy"))
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 400, f"peak memory grew by {grown_mb:.0f} MB"


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])  # about 100 s each
def test_a_reader_that_kills_the_process_is_skipped_by_name_on_resume_and_the_other_files_convert(tmp_path, workers):
    src = make_berkeley_sample(tmp_path / "src", variant="small", num_files=2, num_steps=3)
    write_crashing_npy(src / "crash.npy")  # with --workers 1, in the one part that holds the good files too
    out = tmp_path / "out"
    argv = ["convert", "berkeley", str(src), str(out), "--size", "32", "--image-format", "png", "--no-progress"]
    argv += ["--workers", str(workers), "--trust-pickle"]
    first = run_python(f"import sys\nfrom affordhub.cli import main\nsys.exit(main({argv!r}))")
    assert first.returncode != 0 and not (out / "meta" / "conversion_report.json").exists()
    resumed = run_python(f"import sys\nfrom affordhub.cli import main\nsys.exit(main({[*argv, '--resume']!r}))")
    assert resumed.returncode == 0, f"return code {resumed.returncode}: {resumed.stderr[-2000:]}"
    report = json.loads((out / "meta" / "conversion_report.json").read_text())
    assert report["episodes_written"] == 2
    (skipped,) = report["skipped"]
    assert skipped["path"] == "crash.npy" and "crashed while reading it" in skipped["reason"]
    assert "Traceback" not in resumed.stderr
