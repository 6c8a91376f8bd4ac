"""`affordhub study create / serve / report` and the "try the model" page, without a browser.

The browser end-to-end run is tests/test_study_browser.py.
"""

import io
import json
import math
import re
import time
import warnings
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image
from study_helpers import ServerProcess, answer_in_order, free_port, make_scene_folder, make_tiny_policy

from affordhub.cli import main as cli_main
from affordhub.study.manifest import Study
from affordhub.study.report import build_report, render_markdown
from affordhub.study.server import STATIC, create_app, worker_question_order
from affordhub.study.store import AnswerStore
from affordhub.utils.images import center_crop_resize

with (
    warnings.catch_warnings()
):  # starlette 1.x asks for `httpx2` in its test client; httpx (from huggingface-hub) works
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory):
    return make_tiny_policy(tmp_path_factory.mktemp("model") / "policy")


@pytest.fixture(scope="module")
def scenes_dir(tmp_path_factory):
    folder = make_scene_folder(tmp_path_factory.mktemp("scenes"))
    (folder / "broken.png").write_text("not an image")
    return folder


def create_args(policy_dir, scenes_dir, out, *extra):
    return [
        "study",
        "create",
        "--models",
        f"ours={policy_dir}",
        "copy=copy",
        "--scenes",
        str(scenes_dir),
        "--questions",
        "6",
        "--attention-checks",
        "2",
        "--initial-seconds",
        "0",
        "--display-seconds",
        "0.05",  # with the timer slack, an answer may come at once
        "--out",
        str(out),
        *extra,
    ]


@pytest.fixture(scope="module")
def study_dir(policy_dir, scenes_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("studies") / "study"
    assert cli_main(create_args(policy_dir, scenes_dir, out)) == 0
    return out


def pixels(path):
    return np.asarray(Image.open(path).convert("RGB"))


def test_create_stores_questions_goals_and_sides(study_dir, scenes_dir, capsys):
    study = Study.open(study_dir)
    manifest = study.manifest
    assert [m["name"] for m in manifest["models"]] == ["ours", "copy"] and manifest["image_size"] == 32
    # scenes: centre-cropped and resized like the builders; the unreadable file skipped
    assert [s["origin"] for s in manifest["scenes"]] == ["scene_0.png", "scene_1.png", "scene_2.png"]
    for scene in manifest["scenes"]:
        expected = center_crop_resize(pixels(scenes_dir / scene["origin"]), 32)
        assert np.array_equal(pixels(study_dir / scene["image"]), expected)
    pairs = [q for q in study.questions if q.kind == "pair"]
    checks = [q for q in study.questions if q.kind == "attention"]
    assert len(pairs) == 6 and len(checks) == 2
    for q in pairs:
        assert {q.left_model, q.right_model} == {"ours", "copy"}
        scene = pixels(study_dir / study.scene_image(q.scene))
        copy_side = "left" if q.left_model == "copy" else "right"
        ours_side = "right" if copy_side == "left" else "left"
        # the recorded side is the truth: the copy model's goal is the scene itself, ours is not
        assert np.array_equal(pixels(study_dir / getattr(q, f"{copy_side}_image")), scene)
        assert not np.array_equal(pixels(study_dir / getattr(q, f"{ours_side}_image")), scene)
        assert q.model_on(copy_side) == "copy"
    for q in checks:
        noise_side = "left" if q.expected == "right" else "right"
        assert q.model_on(noise_side) == "noise" and q.model_on(q.expected) in {"ours", "copy"}
        assert pixels(study_dir / getattr(q, f"{noise_side}_image")).std() > 60  # uniform noise: std ~ 74
    assert AnswerStore(study.answers_path).answers() == []


def test_create_is_reproducible(study_dir, policy_dir, scenes_dir, tmp_path, capsys):
    again = tmp_path / "again"
    assert cli_main(create_args(policy_dir, scenes_dir, again)) == 0
    first, second = Study.open(study_dir), Study.open(again)
    assert [q.to_dict() for q in first.questions] == [q.to_dict() for q in second.questions]
    for q in first.questions:
        for image in (q.left_image, q.right_image):
            assert np.array_equal(pixels(study_dir / image), pixels(again / image))
    assert "skipping" in capsys.readouterr().err  # the broken scene file was named


def test_create_errors_are_one_line_and_leave_nothing(policy_dir, scenes_dir, tmp_path, capsys):
    out = tmp_path / "out"
    bad = [
        (["--models", f"ours={policy_dir}"], "at least 2 models"),
        (["--models", f"ours={policy_dir}", f"ours={policy_dir}"], "unique"),
        (["--models", f"ours={tmp_path / 'missing'}", "copy=copy"], "model ours:"),
        (["--models", "oops", "copy=copy"], "expected NAME=PATH"),
    ]
    for models, message in bad:
        args = ["study", "create", *models, "--scenes", str(scenes_dir), "--questions", "2", "--out", str(out)]
        assert cli_main(args) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, err
    empty = tmp_path / "empty_scenes"
    empty.mkdir()
    assert (
        cli_main(
            [
                "study",
                "create",
                "--models",
                "a=copy",
                "b=copy",
                "--scenes",
                str(empty),
                "--questions",
                "2",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "no readable image" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.glob(".out.partial*")) == []
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert (
        cli_main(
            [
                "study",
                "create",
                "--models",
                "a=copy",
                "b=copy",
                "--scenes",
                str(scenes_dir),
                "--questions",
                "2",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "already exists: choose another folder" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


@pytest.fixture
def client(study_dir, tmp_path):
    import shutil

    copy = tmp_path / "study"
    shutil.copytree(study_dir, copy)
    with TestClient(create_app(Study.open(copy))) as test_client:
        test_client.study = Study.open(copy)
        yield test_client


def answer(client, worker, question, choice="left", **extra):
    return client.post("/api/answers", json={"worker_id": worker, "question_id": question, "choice": choice, **extra})


def test_each_worker_has_an_own_stable_order_and_resumes(client):
    total = len(client.study.questions)
    first = [client.get("/api/workers/alice/next").json()["question"]["id"]]
    order_alice = worker_question_order(client.study.manifest["seed"], "alice", [q.id for q in client.study.questions])
    order_bob = worker_question_order(client.study.manifest["seed"], "bob", [q.id for q in client.study.questions])
    assert order_alice != order_bob and sorted(order_alice) == sorted(q.id for q in client.study.questions)
    assert first == order_alice[:1]
    seen = []
    for i in range(3):
        step = client.get("/api/workers/alice/next").json()
        assert step["answered"] == i and step["total"] == total and not step["done"]
        seen.append(step["question"]["id"])
        assert answer(client, "alice", seen[-1]).json() == {"recorded": True, "answered": i + 1, "total": total}
    assert seen == order_alice[:3]
    # coming back (a new page load) resumes at the first unanswered question of the same order
    step = client.get("/api/workers/alice/next").json()
    assert step["question"]["id"] == order_alice[3] and step["answered"] == 3
    assert client.get("/api/workers/bob/next").json()["question"]["id"] == order_bob[0]
    for qid in order_alice[3:]:
        assert client.get("/api/workers/alice/next").json()["question"]["id"] == qid
        assert answer(client, "alice", qid, "right").status_code == 200
    done = client.get("/api/workers/alice/next").json()
    assert re.fullmatch("[0-9A-F]{12}", done.pop("completion_code"))
    assert done == {"worker_id": "alice", "answered": total, "total": total, "done": True}
    question = step["question"]
    for url in (question["initial"], question["left"], question["right"]):
        response = client.get(url)
        assert response.status_code == 200 and response.headers["content-type"] == "image/png"


def test_repeated_answers_count_once(client):
    qid = client.get("/api/workers/w1/next").json()["question"]["id"]
    assert answer(client, "w1", qid, "left").json()["recorded"] is True
    assert answer(client, "w1", qid, "left").json() == {
        "recorded": False,
        "answered": 1,
        "total": len(client.study.questions),
    }
    conflict = answer(client, "w1", qid, "right")
    assert conflict.status_code == 409 and "first answer counts" in conflict.json()["detail"]
    stored = AnswerStore(client.study.answers_path).answers()
    assert [(a.worker_id, a.question_id, a.choice) for a in stored] == [("w1", qid, "left")]
    assert build_report(client.study)["n_answers"] == 1


def test_bad_requests_get_clear_4xx(client):
    qid = client.get("/api/workers/w1/next").json()["question"]["id"]
    cases = [
        (answer(client, "w1", qid, "up"), 422, "choice"),
        (answer(client, "w1", "q9999"), 404, "unknown question 'q9999'"),
        (answer(client, "no spaces", qid), 422, "worker_id"),
        (answer(client, "w1", qid, response_ms=-5), 422, "response_ms"),
        (answer(client, "w1", qid, surprise=1), 422, "surprise"),
        (client.post("/api/answers", content=b"{not json", headers={"content-type": "application/json"}), 400, "JSON"),
        (client.get("/api/workers/bad%20id/next"), 422, "worker id"),
        (client.get("/api/workers/trailing%0A/next"), 422, "worker id"),
        (client.get("/media/answers.sqlite"), 404, ""),
        (client.get("/media/study.json"), 404, ""),
    ]
    for response, status, text in cases:
        assert response.status_code == status, (response.status_code, response.text)
        assert text in response.text
    assert AnswerStore(client.study.answers_path).answers() == []


def test_pages_load_nothing_from_the_internet(client):
    for page in ("/study", "/app"):
        response = client.get(page)
        assert response.status_code == 200 and "<html" in response.text
    for asset in STATIC.iterdir():
        text = asset.read_text()
        assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}", text, re.IGNORECASE), (
            asset
        )  # no CDN, fonts or trackers
        assert not re.search(r"""(src|href)=["'](?!/static/)""", text), asset


def test_the_app_page_can_be_left_out(study_dir):
    with TestClient(create_app(Study.open(study_dir), with_app=False)) as client:
        assert client.get("/app").status_code == 404
        assert client.post("/api/app/sample", data={"model": "copy", "scene": "s000"}).status_code == 404
        assert client.get("/study").status_code == 200


def grid_cells(png: bytes, count: int, size: int = 32):
    grid = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    assert grid.shape == (size + 4, count * (size + 2) + 2, 3)
    return [grid[2 : 2 + size, 2 + i * (size + 2) : 2 + i * (size + 2) + size] for i in range(count)]


def test_try_the_model_page_samples_seeded_goals(client, scenes_dir):
    models = client.get("/api/app/models").json()
    assert models == [{"name": "ours", "image_size": 32}, {"name": "copy", "image_size": 32}]
    scenes = client.get("/api/app/scenes").json()
    assert [s["origin"] for s in scenes] == ["scene_0.png", "scene_1.png", "scene_2.png"]
    scene = pixels(io.BytesIO(client.get(scenes[1]["url"]).content))

    def sample(**form):
        files = form.pop("files", None)
        return client.post("/api/app/sample", data={k: str(v) for k, v in form.items()}, files=files)

    first = sample(model="ours", scene=scenes[1]["id"], num=3, seed=7)
    assert first.status_code == 200 and first.headers["content-type"] == "image/png"
    cells = grid_cells(first.content, 4)
    assert np.array_equal(cells[0], scene)  # the input first, then the goals
    assert sample(model="ours", scene=scenes[1]["id"], num=3, seed=7).content == first.content
    assert sample(model="ours", scene=scenes[1]["id"], num=3, seed=8).content != first.content
    copies = grid_cells(sample(model="copy", scene=scenes[1]["id"], num=2).content, 3)
    assert all(np.array_equal(c, scene) for c in copies)
    upload = (scenes_dir / "scene_2.png").read_bytes()
    uploaded = sample(model="copy", num=1, files={"image": ("mine.png", upload, "image/png")})
    assert uploaded.status_code == 200
    assert np.array_equal(
        grid_cells(uploaded.content, 2)[1], center_crop_resize(pixels(scenes_dir / "scene_2.png"), 32)
    )

    grey16 = io.BytesIO()
    Image.fromarray(np.full((40, 40), 32768, np.uint16)).save(grey16, format="PNG")  # 16-bit: scaled, not saturated
    uploaded = sample(model="copy", num=1, files={"image": ("grey16.png", grey16.getvalue(), "image/png")})
    assert np.all(grid_cells(uploaded.content, 2)[1] == 128)

    bad = [
        (
            sample(model="ours", num=1, files={"image": ("notes.png", b"hello", "image/png")}),
            400,
            "notes.png: cannot read the image",
        ),
        (sample(model="ours", num=1), 400, "exactly one of"),
        (
            sample(model="ours", num=1, scene=scenes[0]["id"], files={"image": ("a.png", upload, "image/png")}),
            400,
            "exactly one of",
        ),
        (sample(model="nobody", scene=scenes[0]["id"]), 404, "unknown model 'nobody'"),
        (sample(model="ours", scene="s999"), 404, "unknown scene"),
        (sample(model="ours", scene=scenes[0]["id"], num=0), 422, "num"),
        (sample(model="ours", scene=scenes[0]["id"], temperature=-1), 422, "temperature"),
    ]
    for response, status, text in bad:
        assert response.status_code == status and text in response.json()["detail"], response.text


def test_report_statistics_on_known_answers(study_dir, tmp_path):
    import shutil

    from scipy.stats import t

    shutil.copytree(study_dir, tmp_path / "study")
    study = Study.open(tmp_path / "study")
    store = AnswerStore(study.answers_path)
    pairs = [q for q in study.questions if q.kind == "pair"]
    checks = [q for q in study.questions if q.kind == "attention"]
    ours_side = {q.id: "left" if q.left_model == "ours" else "right" for q in pairs}
    other = {"left": "right", "right": "left"}
    # alice prefers ours 5/6, bob 4/6, carol 3/6 and fails one attention check
    for worker, n_ours, checks_passed in (("alice", 5, 2), ("bob", 4, 2), ("carol", 3, 1)):
        choices = {q.id: ours_side[q.id] if i < n_ours else other[ours_side[q.id]] for i, q in enumerate(pairs)}
        choices |= {q.id: q.expected if i < checks_passed else other[q.expected] for i, q in enumerate(checks)}
        answer_in_order(store, study, worker, choices)

    everyone = build_report(study, min_attention=0.0)
    assert everyone["attention"]["excluded_workers"] == []
    ours, copy = everyone["preference"]
    assert (ours["model"], ours["over"], copy["model"], copy["over"]) == ("ours", "copy", "copy", "ours")
    shares = [500 / 6, 400 / 6, 300 / 6]
    mean, std = np.mean(shares), np.std(shares, ddof=1)
    half = t.ppf(0.975, 2) * std / math.sqrt(3)
    assert ours["mean"] == pytest.approx(mean, abs=0.01) and ours["std"] == pytest.approx(std, abs=0.01)
    assert ours["ci95"] == pytest.approx([mean - half, 100.0], abs=0.01)
    assert (ours["chosen"], ours["trials"], ours["n_workers"]) == (12, 18, 3)
    assert ours["per_worker"]["carol"] == {"chosen": 3, "trials": 6}
    assert ours["pooled"] == pytest.approx(66.67, abs=0.01) and ours["pooled_ci95"][0] < 66.67 < ours["pooled_ci95"][1]
    assert copy["mean"] == pytest.approx(100 - mean, abs=0.01) and copy["std"] == pytest.approx(std, abs=0.01)

    filtered = build_report(study)  # default: all attention checks must be passed
    assert filtered["attention"]["excluded_workers"] == ["carol"]
    assert filtered["attention"]["workers"]["carol"] == {"passed": 1, "answered": 2}
    ours = filtered["preference"][0]
    assert ours["mean"] == pytest.approx(75.0) and ours["std"] == pytest.approx(math.sqrt(2) * 100 / 12, abs=0.01)
    assert filtered["preference_all_workers"][0]["n_workers"] == 3
    markdown = render_markdown(filtered)
    assert "| **ours** |  | 75.0 ± 11.8 |" in markdown and "| **copy** | 25.0 ± 11.8 |  |" in markdown
    assert "| carol | 1 / 2 | no |" in markdown


def test_report_cli_writes_markdown_and_json(study_dir, tmp_path, capsys):
    assert cli_main(["study", "report", str(study_dir), "--out", str(tmp_path / "rep")]) == 0
    report = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert report["n_answers"] == 0 and report["preference"] == []
    assert (tmp_path / "rep" / "report.md").read_text().startswith("# Perceptual study")
    assert cli_main(["study", "report", str(tmp_path / "nope")]) == 2
    assert "no such study folder" in capsys.readouterr().err
    assert cli_main(["study", "serve", str(tmp_path / "nope")]) == 2
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(study_dir, broken)
    (broken / "answers.sqlite").write_bytes(b"this is not a database" * 100)
    for command in ("report", "serve"):
        assert cli_main(["study", command, str(broken)]) == 2
        err = capsys.readouterr().err
        assert "answers.sqlite: not a usable answers database" in err and "Traceback" not in err


def resident_mb(pid: int) -> float:
    """The resident memory of process `pid` in MB (Linux)."""
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"^VmRSS:\s+(\d+)", status, re.MULTILINE).group(1)) / 1024


def assert_huge_body_refused_unread(server: ServerProcess) -> None:
    """A 50 MB answer (a huge worker id) is refused with a short 413 from its declared length, before its body is
    sent, and the server's memory does not grow."""
    import socket

    before = resident_mb(server.process.pid)
    for _ in range(3):
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as connection:
            head = (
                "POST /api/answers HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                f"Content-Length: {50 * 2**20}\r\n\r\n"
            )
            connection.sendall(head.encode() + b'{"worker_id": "' + b"w" * 4096)
            reply = b""
            while chunk := connection.recv(65536):
                reply += chunk
        assert reply.startswith(b"HTTP/1.1 413") and len(reply) < 1000, reply[:300]
        assert b"larger than 16 KiB" in reply
    assert resident_mb(server.process.pid) - before < 10


def test_acknowledged_answers_survive_sigkill(study_dir, tmp_path):
    """Four workers answer at once; SIGKILL lands while answers are in flight: every acknowledged one is stored."""
    import shutil
    import threading

    shutil.copytree(study_dir, tmp_path / "study")
    server = ServerProcess(tmp_path / "study", free_port(), tmp_path / "server.log").start()
    assert_huge_body_refused_unread(server)
    acknowledged, lock, stop = set(), threading.Lock(), threading.Event()

    def worker(worker_id):
        with httpx.Client(base_url=server.url, timeout=10) as http:
            while not stop.is_set():
                try:
                    step = http.get(f"/api/workers/{worker_id}/next").json()
                    if step["done"]:
                        return
                    qid = step["question"]["id"]
                    if (
                        http.post(
                            "/api/answers", json={"worker_id": worker_id, "question_id": qid, "choice": "left"}
                        ).status_code
                        == 200
                    ):
                        with lock:
                            acknowledged.add((worker_id, qid))
                except httpx.TransportError:
                    return  # the server is gone

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(4)]
    try:
        for thread in threads:
            thread.start()
        deadline = time.monotonic() + 120
        while len(acknowledged) < 12:
            assert time.monotonic() < deadline and any(t.is_alive() for t in threads), server.log.read_text()[-2000:]
            time.sleep(0.01)
        server.kill()
        stop.set()
        for thread in threads:
            thread.join()
        stored = {(a.worker_id, a.question_id) for a in AnswerStore(tmp_path / "study" / "answers.sqlite").answers()}
        assert acknowledged <= stored and len(acknowledged) >= 12
        assert len(stored) - len(acknowledged) <= len(threads)  # at most the one in flight per worker is extra

        server.start()  # after the restart each worker resumes at its first unanswered question
        questions = [q.id for q in Study.open(tmp_path / "study").questions]
        for worker_id in {w for w, _ in stored}:
            answered = {q for w, q in stored if w == worker_id}
            step = httpx.get(f"{server.url}/api/workers/{worker_id}/next").json()
            assert step["answered"] == len(answered)
            order = worker_question_order(0, worker_id, questions)
            assert step["done"] or step["question"]["id"] == next(q for q in order if q not in answered)
        w, qid = sorted(acknowledged)[0]
        again = httpx.post(f"{server.url}/api/answers", json={"worker_id": w, "question_id": qid, "choice": "left"})
        assert again.json()["recorded"] is False
    finally:
        stop.set()
        server.kill()
    assert build_report(Study.open(tmp_path / "study"))["n_answers"] == len(stored)


def test_create_from_simulator_scenes(tmp_path):
    from affordhub.evaluation.scenes import evaluation_scenes

    out = tmp_path / "sim"
    assert (
        cli_main(
            [
                "study",
                "create",
                "--models",
                "a=copy",
                "b=copy",
                "--sim-scenes",
                "2",
                "--questions",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    study = Study.open(out)
    assert [s["origin"] for s in study.manifest["scenes"]] == ["push goal 0 (seed 0)", "push goal 1 (seed 0)"]
    _, rendered = evaluation_scenes(0, image_size=64)
    expected = (rendered[0].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
    assert np.array_equal(pixels(out / "scenes" / "s000.png"), expected)


def test_questions_are_balanced_over_pairs_scenes_and_sides():
    from collections import Counter

    from affordhub.study.create import StudyPlan, plan_questions
    from affordhub.study.models import ModelSpec

    scenes = [(f"scene {i}", np.zeros((8, 8, 3), np.uint8)) for i in range(4)]
    plan = StudyPlan(
        models=[ModelSpec(n, "copy") for n in ("a", "b", "c")],
        scenes=scenes,
        questions=24,
        image_size=8,
        attention_checks=4,
    )
    planned = plan_questions(plan)
    pairs = [q for q in planned if q["kind"] == "pair"]
    assert Counter(frozenset((q["left"], q["right"])) for q in pairs) == {frozenset(p): 8 for p in ("ab", "ac", "bc")}
    assert Counter(q["left"] for q in pairs) == {"a": 8, "b": 8, "c": 8}  # each model left in half its questions
    for pair in ("ab", "ac", "bc"):
        assert Counter(q["scene"] for q in pairs if {q["left"], q["right"]} == set(pair)) == {0: 2, 1: 2, 2: 2, 3: 2}
    checks = [q for q in planned if q["kind"] == "attention"]
    assert Counter(q["expected"] for q in checks) == {"left": 2, "right": 2}
    assert all(q[q["expected"]] != "noise" and "noise" in (q["left"], q["right"]) for q in checks)
    assert plan_questions(plan) == planned  # seeded


def test_app_without_a_study(scenes_dir, capsys):
    from affordhub.study.models import ModelSpec
    from affordhub.study.scenes import folder_scenes

    scenes = folder_scenes(scenes_dir, 48)
    assert "broken.png" in capsys.readouterr().err
    with TestClient(create_app(app_models=[ModelSpec("same", "copy")], app_scenes=scenes)) as client:
        assert client.get("/", follow_redirects=False).headers["location"] == "/app"
        assert client.get("/study").status_code == 404 and client.get("/api/study").status_code == 404
        assert client.get("/api/app/models").json() == [{"name": "same", "image_size": None}]
        response = client.post("/api/app/sample", data={"model": "same", "scene": "s002", "num": "2"})
        cells = grid_cells(response.content, 3, size=64)  # `copy` takes any size: the page's default 64
        assert all(np.array_equal(c, center_crop_resize(scenes[2][1], 64)) for c in cells)
    assert cli_main(["app", "--models", "x=copy", "--scenes", str(scenes_dir / "nowhere")]) == 2
    assert "nowhere: no such scene folder" in capsys.readouterr().err


def test_malformed_requests_get_a_short_4xx_without_the_input(client):
    """Wrong media types, undecodable text, NaN, lone surrogates, deep nesting and huge or odd fields: each a 4xx
    with a one-line detail that repeats none of the input, and nothing stored."""
    qid = client.get("/api/workers/w1/next").json()["question"]["id"]
    good = {"worker_id": "w1", "question_id": qid, "choice": "left"}
    json_type = {"content-type": "application/json"}
    secret = "SECRET:INPUT:" * 4  # not a valid id, longer than the 40 characters an error may quote
    cases = [
        (dict(content=json.dumps(good), headers={"content-type": "text/plain"}), 415, "Content-Type: application/json"),
        (dict(data=good), 415, "Content-Type"),  # a form
        (dict(content=json.dumps(good)), 415, "Content-Type"),  # no content type at all
        (dict(content=b'{"worker_id": "\xff\xfe"}', headers=json_type), 400, "UTF-8"),
        (
            dict(content='{"worker_id": "\\ud800", "question_id": "q", "choice": "left"}', headers=json_type),
            400,
            "surrogate",
        ),
        (dict(content=json.dumps(good | {"response_ms": float("nan")}), headers=json_type), 400, "NaN is not JSON"),
        (
            dict(content=json.dumps(good | {"response_ms": float("inf")}), headers=json_type),
            400,
            "Infinity is not JSON",
        ),
        (dict(content="[" * 5000 + "]" * 5000, headers=json_type), 400, "nested too deeply"),
        (dict(content="[1, 2]", headers=json_type), 422, "valid dictionary"),
        (dict(json=good | {"response_ms": 1.5}), 422, "response_ms"),
        (dict(json=good | {"response_ms": True}), 422, "response_ms"),
        (dict(json=good | {"worker_id": secret}), 422, "worker_id"),
        (dict(json=good | {"question_id": secret}), 422, "question_id"),
        (dict(json=good | {secret * 20: 1}), 422, "Extra inputs"),
        (dict(json=good | {"worker_id": "x" * 20_000}), 413, "larger than 16 KiB"),
    ]
    for request, status, text in cases:
        response = client.post("/api/answers", **request)
        assert response.status_code == status, (request, response.status_code, response.text[:300])
        detail = response.json()["detail"]
        assert text in detail and "\n" not in detail and len(response.content) < 400, (request, response.text[:300])
        assert secret not in response.text
    for url in (f"/api/workers/{secret}!/next", "/api/workers/%ED%A0%80/next", f"/api/app/scenes/{secret}.png"):
        response = client.get(url)
        assert response.status_code in (404, 422) and secret not in response.text, response.text
    for field in ("model", "scene"):
        form = {"model": "ours", "scene": "s000"} | {field: secret * 30}
        response = client.post("/api/app/sample", data=form)
        assert response.status_code == 404 and secret * 2 not in response.text, response.text
    assert AnswerStore(client.study.answers_path).answers() == []


def test_sample_numbers_are_checked_at_the_http_layer(client):
    """Temperature, goal count and seed: finite and in range, or 422 (no model call, no echo)."""
    for field, value in [
        ("temperature", "1e-45"),
        ("temperature", "0"),
        ("temperature", "nan"),
        ("temperature", "inf"),
        ("temperature", "-inf"),
        ("temperature", "11"),
        ("num", "1e9"),
        ("num", "17"),
        ("num", "nan"),
        ("seed", "-1"),
        ("seed", "9" * 5000),
        ("seed", "1.5"),
    ]:
        response = client.post("/api/app/sample", data={"model": "ours", "scene": "s000", field: value})
        assert response.status_code == 422 and field in response.json()["detail"], (field, value, response.text)
        assert value[:20] not in response.json()["detail"] or value in ("0", "11", "17", "-1"), response.text
    response = client.post(
        "/api/app/sample", data={"model": "ours", "scene": "s000", "temperature": "0.01", "num": "1"}
    )
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"


def _fake_http(body_chunks, headers=()):
    """An ASGI http scope and a receive() that hands out `body_chunks`, counting how many were taken."""
    taken = []

    async def receive():
        if len(taken) < len(body_chunks):
            taken.append(body_chunks[len(taken)])
            return {"type": "http.request", "body": taken[-1], "more_body": len(taken) < len(body_chunks)}
        return {"type": "http.disconnect"}

    scope = {"type": "http", "method": "POST", "path": "/api/answers", "headers": list(headers), "query_string": b""}
    return scope, receive, taken


def test_body_limit_stops_reading_at_the_limit():
    """The middleware answers 413 from the declared length without reading, and stops a streamed body once it
    passes the limit: at most one chunk beyond it is ever taken from the connection."""
    import asyncio

    from affordhub.study.server import BodyLimit

    reached = []

    async def app(scope, receive, send):
        reached.append((await receive())["body"])

    def run(chunks, headers=()):
        scope, receive, taken = _fake_http(chunks, headers)
        sent = []

        async def send(message):
            sent.append(message)

        asyncio.run(BodyLimit(app, {}, default_limit=1000)(scope, receive, send))
        status = next((m["status"] for m in sent if m["type"] == "http.response.start"), None)
        return status, len(taken)

    many = [b"x" * 100] * 10_000  # 1 MB in 100-byte chunks
    assert run(many, [(b"content-length", b"1000000")]) == (413, 0)
    assert run(many, [(b"content-length", b"-1")]) == (413, 0)
    assert run(many) == (413, 11)  # chunked, no length: stops right after passing 1000 bytes
    assert reached == []
    assert run([b"y" * 600, b"z" * 400]) == (None, 2) and reached == [b"y" * 600 + b"z" * 400]


def test_answers_are_bound_to_the_served_question_in_order(client):
    questions = [q.id for q in client.study.questions]
    order = worker_question_order(client.study.manifest["seed"], "w7", questions)
    # not served yet, or not the one served: refused, nothing stored
    refused = answer(client, "w7", order[0])
    assert refused.status_code == 409 and "not served" in refused.json()["detail"]
    assert client.get("/api/workers/w7/next").json()["question"]["id"] == order[0]
    later = answer(client, "w7", order[1])
    assert later.status_code == 409 and "not served" in later.json()["detail"]
    assert answer(client, "w7", order[0]).json()["recorded"] is True
    assert answer(client, "w7", order[1]).status_code == 409  # served is order[0]'s successor only once asked for
    assert client.get("/api/workers/w7/next").json()["question"]["id"] == order[1]
    assert answer(client, "w7", order[1]).status_code == 200
    stored = AnswerStore(client.study.answers_path).answers()
    assert [a.question_id for a in stored] == order[:2]
    assert all(a.elapsed_ms is not None and 0 <= a.elapsed_ms < 60_000 for a in stored)


def test_a_reload_does_not_show_the_goals_again(client):
    first = client.get("/api/workers/w8/next").json()["question"]
    assert first["served_before"] is False and {"left", "right"} <= set(first)
    again = client.get("/api/workers/w8/next").json()["question"]
    assert again["id"] == first["id"] and again["served_before"] is True
    assert "left" not in again and "right" not in again and again["initial"] == first["initial"]
    assert answer(client, "w8", first["id"]).status_code == 200
    assert client.get("/api/workers/w8/next").json()["question"]["served_before"] is False


def test_an_answer_sooner_than_the_display_is_refused(tmp_path):
    out = tmp_path / "slow"
    args = ["study", "create", "--models", "a=copy", "b=copy", "--sim-scenes", "1", "--questions", "1"]
    assert cli_main([*args, "--initial-seconds", "0.2", "--display-seconds", "0.4", "--out", str(out)]) == 0
    with TestClient(create_app(Study.open(out))) as client:
        qid = client.get("/api/workers/fast/next").json()["question"]["id"]
        early = answer(client, "fast", qid)
        assert early.status_code == 409 and "sooner than the 0.55 s" in early.json()["detail"]
        time.sleep(0.6)
        assert answer(client, "fast", qid).json()["recorded"] is True
    (stored,) = AnswerStore(out / "answers.sqlite").answers()
    assert stored.elapsed_ms >= 550


def test_a_question_served_again_may_be_answered_at_once(tmp_path):
    """A reload shows no goals, so the display time is not waited for: the answer is kept with its measured time."""
    out = tmp_path / "reload"
    args = ["study", "create", "--models", "a=copy", "b=copy", "--sim-scenes", "1", "--questions", "1"]
    assert cli_main([*args, "--initial-seconds", "0.2", "--display-seconds", "5", "--out", str(out)]) == 0
    with TestClient(create_app(Study.open(out))) as client:
        qid = client.get("/api/workers/again/next").json()["question"]["id"]
        reloaded = client.get("/api/workers/again/next").json()["question"]
        assert reloaded["id"] == qid and reloaded["served_before"] is True and "left" not in reloaded
        assert answer(client, "again", qid).json()["recorded"] is True
    (stored,) = AnswerStore(out / "answers.sqlite").answers()
    assert stored.elapsed_ms < 5000


def test_completion_code_and_redirect(study_dir, tmp_path):
    import shutil

    shutil.copytree(study_dir, tmp_path / "study")
    study = Study.open(tmp_path / "study")
    url = "https://crowd.example/complete?cc={code}&w={worker}"
    with TestClient(create_app(study, completion_url=url)) as client:
        step = client.get("/api/workers/w.9/next").json()
        assert "completion_code" not in step
        while not step["done"]:
            assert answer(client, "w.9", step["question"]["id"]).status_code == 200
            step = client.get("/api/workers/w.9/next").json()
    code = step["completion_code"]
    assert step["completion_url"] == f"https://crowd.example/complete?cc={code}&w=w.9"
    assert (
        code
        == AnswerStore(study.answers_path).completion_code("w.9")
        != AnswerStore(study.answers_path).completion_code("w10")
    )
    report = build_report(study)
    assert report["completion_codes"] == {"w.9": code} and f"| w.9 | {len(study.questions)} |" in render_markdown(
        report
    )
    for bad in ("ftp://x/y", "/relative", "javascript:alert(1)"):
        assert cli_main(["study", "serve", str(study.root), "--completion-url", bad]) == 2


def test_report_requires_a_minimum_of_answers_per_worker(study_dir, tmp_path, capsys):
    import shutil

    shutil.copytree(study_dir, tmp_path / "study")
    study = Study.open(tmp_path / "study")
    store = AnswerStore(study.answers_path)
    questions = study.questions
    answer_in_order(store, study, "full", {q.id: "left" for q in questions})
    answer_in_order(store, study, "partial", {q.id: "left" for q in questions[:3]})
    default = build_report(study, min_attention=0.0)  # every question
    assert default["min_answers"] == {"min_answers": len(questions), "excluded_workers": ["partial"]}
    assert default["n_workers_kept"] == 1 and default["preference"][0]["n_workers"] == 1
    assert default["preference_all_workers"][0]["n_workers"] == 2
    assert "1 worker(s) with fewer than 8 answers left out" in render_markdown(default)
    lenient = build_report(study, min_attention=0.0, min_answers=3)
    assert lenient["min_answers"]["excluded_workers"] == [] and lenient["preference"][0]["n_workers"] == 2
    assert set(lenient["answer_seconds_median"]) == {"full", "partial"}
    assert (
        cli_main(
            [
                "study",
                "report",
                str(study.root),
                "--min-answers",
                "3",
                "--min-attention",
                "0",
                "--out",
                str(tmp_path / "r"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "r" / "report.json").read_text())["min_answers"]["min_answers"] == 3
    assert cli_main(["study", "report", str(study.root), "--min-answers", "99"]) == 2
    assert "minimum number of answers per worker must be in [0, 8]" in capsys.readouterr().err


def test_create_and_app_options_are_bounded(tmp_path, capsys):
    base = ["study", "create", "--models", "a=copy", "b=copy", "--sim-scenes", "1", "--out", str(tmp_path / "x")]
    for option, value in [
        ("--questions", "1000000000"),
        ("--attention-checks", "-1"),
        ("--display-seconds", "nan"),
        ("--initial-seconds", "inf"),
        ("--image-size", "100000"),
        ("--temperature", "1e-45"),
        ("--temperature", "nan"),
    ]:
        assert cli_main([*base, "--questions", "2", option, value]) == 2, option
        err = capsys.readouterr().err
        assert option in err and "Traceback" not in err, err
    assert cli_main(["app", "--models", "x=copy", "--sim-scenes", "100000000"]) == 2
    assert "--sim-scenes must be a number in" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_an_answers_database_from_before_the_served_table_still_works(study_dir, tmp_path):
    """A study whose answers.sqlite has no `served` / `settings` tables and no `elapsed_ms` column: the report reads
    it as it is, and serving adds what is missing without losing an answer."""
    import shutil
    import sqlite3

    shutil.copytree(study_dir, tmp_path / "study")
    study = Study.open(tmp_path / "study")
    study.answers_path.unlink()
    qid = study.questions[0].id
    with sqlite3.connect(study.answers_path) as connection:
        connection.executescript(
            "CREATE TABLE workers (worker_id TEXT PRIMARY KEY, question_order TEXT NOT NULL, started_at REAL NOT NULL);"
            "CREATE TABLE answers (worker_id TEXT NOT NULL, question_id TEXT NOT NULL, choice TEXT NOT NULL, "
            "chosen_model TEXT NOT NULL, response_ms INTEGER, answered_at REAL NOT NULL, "
            "PRIMARY KEY (worker_id, question_id));"
        )
        connection.execute("INSERT INTO workers VALUES ('old', ?, 1.0)", (json.dumps([q.id for q in study.questions]),))
        connection.execute(
            "INSERT INTO answers VALUES ('old', ?, 'left', ?, 700, 2.0)", (qid, study.questions[0].left_model)
        )
    report = build_report(study, min_attention=0.0, min_answers=1)
    assert report["n_answers"] == 1 and report["completion_codes"] == {} and report["answer_seconds_median"] == {}
    with TestClient(create_app(study)) as client:
        step = client.get("/api/workers/old/next").json()
        assert step["answered"] == 1 and step["question"]["id"] == study.questions[1].id
        assert answer(client, "old", step["question"]["id"]).json()["recorded"] is True
    assert [a.elapsed_ms is None for a in AnswerStore(study.answers_path).answers()] == [True, False]
