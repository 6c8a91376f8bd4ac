"""Issue 44 (2): a CoSTAR `.h5f` that would make h5py read another file, or allocate far more than it holds, is a
named skip decided before any data is read."""

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hostile_inputs import hostile_costar_variants

from affordhub.cli import main
from dataset_builders.samples import make_costar_sample

ROOT = Path(__file__).resolve().parents[1]
SECRET = 12345.0  # the pose values of the file outside SRC: they must never reach the dataset

REASONS = {
    "external_storage": "stored in external files: refused",
    "external_link": "is a ExternalLink, not a dataset in the file: refused",
    "virtual": "is a virtual dataset (it maps other files): refused",
    "soft_link": "is a SoftLink, not a dataset in the file: refused",
    "vlen_never_written": "MiB or more in memory, above the limit of 4 MiB",
    "huge_chunk": "declares chunks of 512 MiB, above 64 MiB",
    "reference_labels": "not numbers or text",
    "many_just_under": "MiB or more in memory, above the limit of 4 MiB",
}


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    base = tmp_path_factory.mktemp("costar")
    root = make_costar_sample(
        base / "root", num_success=2, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(60, 80)
    )
    outside = make_costar_sample(
        base / "outside", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(60, 80)
    )
    (secret_file,) = (outside / "blocks_only").glob("*.h5f")
    with h5py.File(secret_file, "r+") as data:
        data["pose"][...] = SECRET
    good = sorted((root / "blocks_only").glob("*.success.h5f"))[0]
    variants = hostile_costar_variants(good, secret_file)
    out = base / "out"
    code = main(
        ["convert", "costar", str(root), str(out), "--image-format", "png", "--no-progress", "--max-episode-mb", "4"]
    )
    report = json.loads((out / "meta" / "conversion_report.json").read_text())
    return code, out, report, variants, root


def test_every_hostile_layout_is_skipped_with_its_reason(converted):
    code, _, report, variants, _ = converted
    reasons = {entry["item"].split("/")[-1]: entry["reason"] for entry in report["skipped"]}
    assert code == 0 and report["episodes_written"] == 2
    for name, path in variants.items():
        assert REASONS[name] in reasons[path.name], (name, reasons[path.name])


def test_nothing_outside_src_reaches_the_dataset(converted):
    _, out, _, _, _ = converted
    import pyarrow.parquet as pq

    for table in out.glob("data/**/*.parquet"):
        state = np.stack(pq.read_table(table, columns=["observation.state"]).column(0).to_pylist())
        assert not np.any(state == SECRET)


def test_declared_sizes_allocate_nothing(converted):
    """Reading every hostile file in a fresh interpreter (with the default 2 GiB episode limit) stays small."""
    *_, variants, root = converted
    script = (
        "import re\n"
        "from dataset_builders.base import SourceError\n"
        "from dataset_builders.costar import CostarSource\n"
        f"source = CostarSource({str(root)!r})\n"
        f"for item in {sorted(str(path.relative_to(root)) for path in variants.values())!r}:\n"
        "    try:\n"
        "        list(source.read_item(item))\n"
        "    except SourceError:\n"
        "        pass\n"
        "    else:\n"
        "        print('read', item)\n"
        # VmHWM, not ru_maxrss: the latter keeps the parent's peak across exec.
        "peak_kb = re.search(r'VmHWM:\\s*(\\d+)', open('/proc/self/status').read()).group(1)\n"
        "print('peak_mb', int(peak_kb) / 1024)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    reads = [line for line in result.stdout.splitlines() if line.startswith("read")]
    peak_mb = float(result.stdout.split("peak_mb")[-1])
    # Without the checks: 2**27 unwritten strings take 1.8 GB, one huge chunk 512 MiB, each read of its own.
    assert reads == ["read " + str(variants["many_just_under"].relative_to(root))] and peak_mb < 400, result.stdout


def test_a_good_file_under_the_total_limit_still_converts(tmp_path):
    root = make_costar_sample(
        tmp_path / "root", num_success=1, num_task_failure=0, num_error_failure=0, num_frames=3, image_size=(60, 80)
    )
    good = next((root / "blocks_only").glob("*.h5f"))
    with h5py.File(good, "r+") as data:  # chunked and compressed, as h5py writes with compression
        pose = data["pose"][()]
        del data["pose"]
        data.create_dataset("pose", data=pose, chunks=(1, 7), compression="gzip", shuffle=True, fletcher32=True)
    assert main(["convert", "costar", str(root), str(tmp_path / "out"), "--no-progress", "--image-format", "png"]) == 0
