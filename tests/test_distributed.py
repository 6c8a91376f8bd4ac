"""Conversion as a datatrove pipeline: local ranks equal one process, SIGKILL + relaunch, Slurm scripts."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_builders_helpers import dataset_content
from test_builders_writer import OPTIONS, TESTS_DIR, toy

from affordhub.cli import main
from dataset_builders.conversion import REPORT_FILE, WORK_DIR, ConversionError, ConvertOptions
from dataset_builders.distributed import ExecutorOptions, SlurmSubmission, run_pipeline, shard_dir
from dataset_builders.writer import convert

REPO_ROOT = TESTS_DIR.parent


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The plain single-process conversion of the 7 toy items (clip03 broken)."""
    out = tmp_path_factory.mktemp("reference") / "toy"
    report = convert(toy(), out, ConvertOptions(**OPTIONS))
    return report, dataset_content(out)


def tree_state(root: Path) -> dict:
    """Every file under `root` with its size and modification time."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def wait_until_unlocked(lock_files, timeout: float = 60.0) -> None:
    """Wait until no process holds any of `lock_files` (SIGKILLed processes release them as they exit)."""
    import fcntl

    for path in lock_files:
        deadline = time.time() + timeout
        with open(path, "a") as handle:
            while True:
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    assert time.time() < deadline, f"{path} is still locked"
                    time.sleep(0.1)
            fcntl.flock(handle, fcntl.LOCK_UN)


def assert_same_conversion(out: Path, report, reference) -> None:
    reference_report, reference_content = reference
    assert dataset_content(out) == reference_content
    for name in (
        "source",
        "src",
        "fps",
        "items_total",
        "episodes_written",
        "frames_written",
        "skipped",
        "source_options",
    ):
        assert getattr(report, name) == getattr(reference_report, name), name
    provenance = [row["clip"] for row in reference_content["provenance"]]
    assert provenance == [0, 1, 2, 4, 5, 6]  # no episode lost or doubled
    assert not (out / WORK_DIR / "shards").exists() and (out / "README.md").is_file()


def test_local_ranks_equal_one_process_and_a_finished_pipeline_does_nothing(reference, tmp_path):
    out = tmp_path / "toy"
    report = run_pipeline(toy(), out, ConvertOptions(**OPTIONS), ExecutorOptions(tasks=2, workers=2))
    assert_same_conversion(out, report, reference)
    assert report.options["shards"] == 2 and report.out == str(out)
    logs = out / WORK_DIR / "logs"
    assert sorted(p.name for p in (logs / "convert" / "completions").iterdir()) == ["00000", "00001"]
    assert (logs / "convert" / "logs" / "task_00001.log").is_file() and (
        logs / "aggregate" / "completions" / "00000"
    ).is_file()

    before = tree_state(out)
    again = run_pipeline(toy(), out, ConvertOptions(**OPTIONS, resume=True), ExecutorOptions(tasks=2, workers=2))
    assert tree_state(out) == before and again == report

    with pytest.raises(ConversionError, match="already exists.*--resume"):
        run_pipeline(toy(), out, ConvertOptions(**OPTIONS), ExecutorOptions(tasks=2))
    with pytest.raises(ConversionError, match="has 2 tasks, not 3"):
        run_pipeline(toy(), out, ConvertOptions(**OPTIONS, resume=True), ExecutorOptions(tasks=3))
    with pytest.raises(ConversionError, match="different size"):
        run_pipeline(toy(), out, ConvertOptions(**{**OPTIONS, "size": 24}, resume=True), ExecutorOptions(tasks=2))


def test_rank_sigkilled_mid_way_then_relaunch_gives_the_same_dataset(reference, tmp_path):
    out = tmp_path / "toy"
    options = {**OPTIONS, "items_per_part": 2}
    script = (
        "import sys; from test_builders_writer import toy;"
        "from dataset_builders.distributed import ExecutorOptions, run_pipeline;"
        "from dataset_builders.conversion import ConvertOptions;"
        f"run_pipeline(toy(delay=0.4), sys.argv[1], ConvertOptions(**{options!r}), ExecutorOptions(tasks=2, workers=2))"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    # its own process group: the ranks, datatrove's pool and manager all die with it
    process = subprocess.Popen([sys.executable, "-c", script, str(out)], env=env, start_new_session=True)
    first_part = shard_dir(out, 0, 2) / WORK_DIR / "parts" / "part-00000"
    deadline = time.time() + 300
    while not first_part.exists() and process.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the pipeline ended before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    wait_until_unlocked(out.glob(f"{WORK_DIR}/shards/*/{WORK_DIR}/conversion.lock"))  # the ranks' processes are gone
    assert not (out / "meta" / "info.json").exists()  # killed mid-way: rank 0 had 1 of its 2 parts
    assert not (out / WORK_DIR / "logs" / "convert" / "completions" / "00000").exists()

    with pytest.raises(ConversionError, match="--resume"):
        run_pipeline(toy(), out, ConvertOptions(**options), ExecutorOptions(tasks=2, workers=1))
    report = run_pipeline(toy(), out, ConvertOptions(**options, resume=True), ExecutorOptions(tasks=2, workers=1))
    assert report.resumed
    assert_same_conversion(out, report, reference)


FAKE_SBATCH = r'''\
"""A stand-in for sbatch: records the call, runs every array task of the script at once, prints a job id."""
import json, os, re, subprocess, sys
from pathlib import Path

state = Path(os.environ["FAKE_SLURM_DIR"])
calls = state / "calls.jsonl"
job_id = str(100 + (len(calls.read_text().splitlines()) if calls.exists() else 0))
*options, script_path = sys.argv[1:]
script = Path(script_path).read_text()
directives = [line[len("#SBATCH "):] for line in script.splitlines() if line.startswith("#SBATCH ")]
dependency = next((o.split("=", 1)[1] for o in options + directives if o.startswith("--dependency=")), "")
status_of = json.loads((state / "status.json").read_text()) if (state / "status.json").exists() else {}
runnable = all(status_of.get(d.split(":")[1]) == 0 for d in dependency.split(",") if d.startswith("afterok:"))
first, last = map(int, re.search(r"#SBATCH --array=(\d+)-(\d+)", script).groups())
status = None
if runnable:
    offset = next((o.split("RUN_OFFSET=")[1] for o in options if "RUN_OFFSET=" in o), "0")
    status = 0
    for task in range(first, last + 1):
        env = {**os.environ, "SLURM_ARRAY_TASK_ID": str(task), "SLURM_JOB_ID": job_id, "SLURM_NODELIST": "localhost", "RUN_OFFSET": offset}
        status = max(status, subprocess.run(["bash", "-c", script], env=env).returncode)
status_of[job_id] = status
(state / "status.json").write_text(json.dumps(status_of))
with calls.open("a") as handle:
    handle.write(json.dumps({"job_id": job_id, "options": options, "script": script, "status": status}) + "\n")
print(f"Submitted batch job {job_id}")
'''

FAKE_SRUN = """\
import os, sys
args = sys.argv[1:]
while args and args[0].startswith("-"):
    args = args[2:] if args[0] == "-n" else args[1:]
os.execvp(args[0], args)
"""

FAKE_SCONTROL = 'import sys\nif sys.argv[1:3] == ["show", "hostnames"]:\n    print("localhost")\n'


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """sbatch / srun / scontrol on PATH that run the submitted array tasks on this machine, in order."""
    bin_dir, state = tmp_path / "fake-bin", tmp_path / "fake-slurm"
    bin_dir.mkdir()
    state.mkdir()
    for name, body in (("sbatch", FAKE_SBATCH), ("srun", FAKE_SRUN), ("scontrol", FAKE_SCONTROL)):
        (bin_dir / name).write_text(f"#!{sys.executable}\n" + body)
        (bin_dir / name).chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_SLURM_DIR", str(state))
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(TESTS_DIR), str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])
    )
    return state / "calls.jsonl"


def test_slurm_scripts_and_dependencies(reference, tmp_path, fake_slurm):
    out = tmp_path / "toy"
    slurm = ExecutorOptions(
        executor="slurm",
        tasks=2,
        partition="cpu",
        time="01:30:00",
        cpus_per_task=2,
        mem_per_cpu="1950M",
        job_name="toyjob",
        sbatch_args={"account": "robots"},
    )
    submission = run_pipeline(toy(), out, ConvertOptions(**OPTIONS), slurm)
    calls = [json.loads(line) for line in fake_slurm.read_text().splitlines()]
    names = [
        next(line.split("=", 1)[1] for line in call["script"].splitlines() if line.startswith("#SBATCH --job-name="))
        for call in calls
    ]
    assert names == [
        "toyjob-convert",
        "toyjob-convert",
        "toyjob-aggregate",
        "toyjob-aggregate",
    ]  # each stage + its stats merge
    ranks, ranks_stats, aggregation, _ = calls
    for line in (
        "#SBATCH --array=0-1",
        "#SBATCH --partition=cpu",
        "#SBATCH --time=01:30:00",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --mem-per-cpu=1950M",
        "#SBATCH --account=robots",
        "#SBATCH --requeue",
        f"#SBATCH --output={out.resolve() / WORK_DIR / 'logs' / 'slurm' / 'convert'}/%A_%a.out",
    ):
        assert line in ranks["script"].splitlines(), line
    assert f'export PATH="{Path(sys.executable).parent}:$PATH"' in ranks["script"]
    assert "launch_pickled_pipeline" in ranks["script"] and "--qos" not in ranks["script"]
    assert "#SBATCH --array=0-0" in aggregation["script"]
    assert f"--dependency=afterok:{ranks['job_id']}" in aggregation["options"]  # after every rank succeeded
    assert (
        f"#SBATCH --dependency=afterok:{ranks['job_id']}" in ranks_stats["script"]
        and "merge_stats" in ranks_stats["script"]
    )
    assert [call["status"] for call in calls] == [0, 0, 0, 0]
    assert submission == SlurmSubmission(out, ranks["job_id"], aggregation["job_id"], out / WORK_DIR / "logs")
    report = json.loads((out / "meta" / REPORT_FILE).read_text())
    assert_same_conversion(out, type(reference[0]).from_dict(report), reference)

    again = run_pipeline(toy(), out, ConvertOptions(**OPTIONS, resume=True), slurm)  # all done: nothing submitted
    assert again.convert_job is None and again.aggregate_job is None
    assert len(fake_slurm.read_text().splitlines()) == 4


def test_cli_executor_arguments(tmp_path, capsys):
    from dataset_builders.samples import make_berkeley_sample

    root = make_berkeley_sample(tmp_path / "val", variant="small", num_files=2, num_steps=3, broken=False)
    base = [
        "convert",
        "berkeley",
        str(root),
        str(tmp_path / "out"),
        "--size",
        "16",
        "--image-format",
        "png",
        "--no-progress",
    ]
    for extra, message in (
        (["--tasks", "2"], "--tasks needs --executor"),
        (["--executor", "slurm", "--tasks", "2"], "--executor slurm needs --partition"),
        (["--executor", "local", "--tasks", "2", "--num-shards", "2"], "exclude each other"),
        (["--executor", "slurm", "--partition", "cpu", "--push-to-hub"], "--push-to-hub runs on this machine"),
    ):
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert "error: " in err and message in err and err.count("\n") == 1 and "Traceback" not in err
    with pytest.raises(SystemExit):  # refused while parsing
        main(base + ["--executor", "local", "--tasks", "0"])
    assert "argument --tasks: must be in [1, 1000], got 0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert main(base + ["--executor", "local", "--tasks", "2", "--workers", "1"]) == 0
    assert "berkeley: 2 episodes" in capsys.readouterr().out
    assert (
        main(
            [
                "convert",
                "berkeley",
                str(root),
                str(tmp_path / "plain"),
                "--size",
                "16",
                "--image-format",
                "png",
                "--no-progress",
            ]
        )
        == 0
    )
    assert dataset_content(tmp_path / "out") == dataset_content(tmp_path / "plain")


def test_simdata_with_the_local_executor_equals_one_process(tmp_path, capsys):
    base = ["simdata", "--episodes", "2", "--seed", "3", "--size", "32", "--image-format", "png", "--no-progress"]
    assert main([base[0], str(tmp_path / "plain"), *base[1:]]) == 0
    # --workers 2: the ranks render in their own processes (this one's cached EGL renderers stay with it)
    assert (
        main([base[0], str(tmp_path / "ranks"), *base[1:], "--executor", "local", "--tasks", "2", "--workers", "2"])
        == 0
    )
    assert "with 2 local task(s)" in capsys.readouterr().out
    assert dataset_content(tmp_path / "ranks") == dataset_content(tmp_path / "plain")
