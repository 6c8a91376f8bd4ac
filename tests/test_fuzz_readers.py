"""Fuzzing every reader keeps the builders' promise (episodes or a named skip, never a crash, hang or blow-up): seeded
mutations of real samples, and property-based (hypothesis) pickles, npy headers, HDF5 layouts and annotation JSON."""

import os
import subprocess
import sys
from pathlib import Path

TESTS_DIR = Path(__file__).parent
CASES_PER_READER = 30  # about 20 s on the 2-core development machine; fixed seed, so the same cases every run


def test_mutated_samples_are_read_or_skipped_by_name(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(TESTS_DIR.parent), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    # A subprocess: a crash (SIGSEGV) or the memory cap fails this test instead of the test run; the timeout catches hangs.
    result = subprocess.run(
        [sys.executable, str(TESTS_DIR / "fuzz_readers.py"), str(tmp_path), "10", str(CASES_PER_READER)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    lines = result.stdout.splitlines()
    assert result.returncode == 0, (
        f"the fuzzing process died (return code {result.returncode}) after {lines[-3:]}: {result.stderr[-2000:]}"
    )
    assert lines[-1] == "done" and len(lines) == 3 * CASES_PER_READER + 1
    bugs = [line for line in lines if "BUG" in line]
    assert not bugs, "\n".join(bugs)
    assert (
        sum(": ok" in line for line in lines) > 0 and sum("skip" in line for line in lines) > 0
    )  # both outcomes exercised


PROPERTY_EXAMPLES = 30  # per property; derandomized, so the same examples every run (about 15 s in all)


def test_generated_pickles_headers_layouts_and_annotations_end_in_episodes_or_a_named_skip(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(TESTS_DIR.parent), str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    # A subprocess under a memory cap: a crash, a blow-up or a hang fails this test, not the test run.
    result = subprocess.run(
        [sys.executable, str(TESTS_DIR / "fuzz_readers.py"), "properties", str(tmp_path), str(PROPERTY_EXAMPLES)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert result.returncode == 0, f"return code {result.returncode}: {(result.stdout + result.stderr)[-4000:]}"
    names = ("pickles", "npy_headers", "hdf5_layouts", "annotation_json")
    assert result.stdout.splitlines() == [f"{name}: held for {PROPERTY_EXAMPLES} examples" for name in names] + ["done"]
